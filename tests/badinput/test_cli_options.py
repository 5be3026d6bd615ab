"""Command-line options that conflict, are out of range, unknown, or missing their value.

All are refused before any work: the one line names the flag (typer's own checks say
"Invalid value for '--fleet'", the package's say "field '--preset'").
"""

from __future__ import annotations

from pathlib import Path

import pytest

from .conftest import Refuse

RUN = ("run", "--quiet", "--out", "r")

RUN_CASES: dict[str, tuple[tuple[str, ...], str]] = {
    "requests-and-ridership": (("--requests", "day.csv", "--ridership", "3"),
                               "--ridership cannot be given with it"),
    "requests-and-day": (("--requests", "day.csv", "--day", "2022-08-31"),
                         "--day cannot be given with it"),
    "requests-ridership-and-day": (("--requests", "day.csv", "--ridership", "2", "--day",
                                    "2022-08-31"), "--ridership and --day"),
    "rebalance-unknown": (("--rebalance", "sometimes"), "field '--rebalance'"),
    "rebalance-empty": (("--rebalance", ""), "field '--rebalance'"),
    "preset-unknown": (("--preset", "best"), "field '--preset'"),
    "ride-weight-negative": (("--ride-weight", "-1"), "field '--ride-weight'"),
    "wait-weight-nan": (("--wait-weight", "nan"), "field '--wait-weight'"),
    "drive-weight-inf": (("--drive-weight", "inf"), "field '--drive-weight'"),
    "wait-weight-huge": (("--wait-weight", "1e9"), "field '--wait-weight'"),
    "weights-all-zero": (("--wait-weight", "0"), "field '--wait-weight'"),
    # issue 16 item 10: in range, but no request is ever worth serving (was: 24 s, then
    # "fleet too small")
    "wait-weight-priced-out": (("--wait-weight", "1000"), "field 'dispatch.wait_weight'"),
    "wait-weight-word": (("--wait-weight", "much"), "'--wait-weight'"),
    "fleet-zero": (("--fleet", "0"), "'--fleet'"),
    "fleet-negative": (("--fleet", "-3"), "'--fleet'"),
    "fleet-word": (("--fleet", "four"), "'--fleet'"),
    "fleet-fraction": (("--fleet", "2.5"), "'--fleet'"),
    "fleet-huge": (("--fleet", "100000"), "field '--fleet'"),
    "ridership-zero": (("--ridership", "0"), "'--ridership'"),
    "ridership-four": (("--ridership", "4"), "'--ridership'"),
    "seed-negative": (("--seed", "-1"), "field '--seed'"),
    "seed-too-big": (("--seed", str(2**32)), "field '--seed'"),
    "seed-word": (("--seed", "abc"), "'--seed'"),
    "sfl-unknown": (("--sfl", "V"), "field '--sfl'"),
    "dispatcher-unknown": (("--dispatcher", "greedy"), "field '--dispatcher'"),
    "latency-unknown": (("--latency", "later"), "field '--latency'"),
    "reassign-unknown": (("--reassign", "often"), "field '--reassign'"),
    "start-unknown": (("--start", "depot"), "field '--start'"),
    "zone-unknown": (("--zone", "atlantis"), "unknown zone"),
    "zone-spec-missing": (("--zone", "atlantis.toml"), "atlantis.toml"),
    "day-not-in-history": (("--day", "1999-01-01"), "field 'day'"),
    "day-not-a-date": (("--day", "yesterday"), "field 'day'"),
    "data-missing": (("--data", "no-such-data"), "data directory not found"),
    "unknown-flag": (("--fleets", "4"), "No such option"),
    "unknown-switch": (("--verbose",), "No such option"),
    "stray-argument": (("belvedere",), "unexpected extra argument"),
    "missing-value-last": (("--fleet",), "requires an argument"),
}


@pytest.mark.parametrize("case", list(RUN_CASES))
def test_run_options(refuse: Refuse, work: Path, data_dir: Path, case: str) -> None:
    flags, says = RUN_CASES[case]
    data = () if "--data" in flags else ("--data", str(data_dir))
    refuse(*RUN, *data, *flags, says=says)


OTHER_CASES: dict[str, tuple[tuple[str, ...], str]] = {
    "no-command": ((), "missing command"),
    "unknown-command": (("simulate",), "No such command"),
    "zone-no-subcommand": (("zone",), "missing command"),
    "zone-unknown-subcommand": (("zone", "draw", "belvedere"), "No such command"),
    "zone-build-missing-zone": (("zone", "build"), "Missing argument"),
    "zone-build-unknown-zone": (("zone", "build", "atlantis"), "unknown zone"),
    "zone-show-unknown-zone": (("zone", "show", "atlantis"), "unknown zone"),
    "sweep-missing-grid": (("sweep", "--out", "sw"), "Missing argument"),
    "sweep-missing-out": (("sweep", "paper"), "Missing option '--out'"),
    "sweep-out-missing-value": (("sweep", "paper", "--out"), "requires an argument"),
    "demand-missing-out": (("demand", "belvedere"), "Missing option '--out'"),
    "demand-missing-zone": (("demand", "--out", "d.csv"), "Missing argument"),
    "demand-ridership-four": (("demand", "belvedere", "--ridership", "4", "--out", "d.csv"),
                              "'--ridership'"),
    "demand-unknown-zone": (("demand", "atlantis", "--out", "d.csv"), "unknown zone"),
    "demand-history-missing": (("demand", "belvedere", "--history", "h.csv", "--out",
                                "d.csv"), "h.csv"),
    "report-missing-dir": (("report",), "Missing argument"),
    "plan-metric": (("plan", "--metric", "wait_p99"), "field '--metric'"),
    "plan-over": (("plan", "--over", "most"), "field '--over'"),
    "plan-sfl-unknown": (("plan", "--sfl", "I,V"), "field '--sfl'"),
    "plan-sfl-repeated": (("plan", "--sfl", "II,II"), "field '--sfl'"),
    "plan-sfl-empty": (("plan", "--sfl", ","), "field '--sfl'"),
    "plan-hourly-word": (("plan", "--hourly", "cheap"), "field '--hourly'"),
    "plan-hourly-zero": (("plan", "--hourly", "35,0"), "field '--hourly'"),
    "plan-seeds-zero": (("plan", "--seeds", "0"), "field '--seeds'"),
    "plan-max-fleet-zero": (("plan", "--max-fleet", "0"), "field '--max-fleet'"),
    "plan-start-zero": (("plan", "--start", "0"), "field '--start'"),
    "plan-target-negative": (("plan", "--target-min", "-1"), "field '--target-min'"),
    "plan-target-nan": (("plan", "--target-min", "nan"), "field '--target-min'"),
    "plan-requests-and-ridership": (("plan", "--requests", "day.csv", "--ridership", "2"),
                                    "--ridership cannot be given with it"),
    "plan-executor": (("plan", "--executor", "threads"), "field 'executor'"),
    "plan-workers-zero": (("plan", "--workers", "0"), "'--workers'"),
    "plan-scheduler-without-dask": (("plan", "--scheduler", "tcp://127.0.0.1:8786"),
                                    "--scheduler needs --executor dask"),
    "plan-scheduler-bad": (("plan", "--executor", "dask", "--scheduler", "tcp://h:0"),
                           "not a Dask scheduler address"),
    "plan-zone-unknown": (("plan", "--zone", "atlantis"), "unknown zone"),
    # issue 16 item 11: a numpy traceback, a silent hang, a traceback
    "demand-seed-negative": (("demand", "belvedere", "--seed", "-1", "--out", "d.csv"),
                             "field '--seed'"),
    "demand-seed-too-big": (("demand", "belvedere", "--seed", str(2**32), "--out", "d.csv"),
                            "field '--seed'"),
    "demand-scale-huge": (("demand", "nyc-midtown", "--scale", "100000000", "--out",
                           "d.csv"), "field '--scale'"),  # was a 2.3 TiB MemoryError
    "plan-seeds-huge": (("plan", "--seeds", "5000000000"), "field '--seeds'"),
    "plan-seeds-too-many": (("plan", "--seeds", "1001"), "field '--seeds'"),
    "plan-max-fleet-and-start-huge": (("plan", "--max-fleet", "20000", "--start", "20000"),
                                      "field '--max-fleet'"),
    "plan-start-huge": (("plan", "--start", "20000"), "field '--start'"),
    # issue 21: refused before the service's store is made
    "serve-acknowledge-sav": (("serve", "--sfl", "III", "--acknowledge", "required", "--dir",
                               "state", "--port", "0"), "field '--acknowledge'"),
    "serve-acknowledge-ahead": (("serve", "--sfl", "I", "--acknowledge", "required",
                                 "--lookahead", "epoch", "--dir", "state", "--port", "0"),
                                "field '--lookahead'"),
    "serve-lookahead-unknown": (("serve", "--lookahead", "later", "--dir", "state", "--port",
                                 "0"), "field '--lookahead'"),
    "serve-commit-unknown": (("serve", "--commit", "later", "--dir", "state", "--port", "0"),
                             "field '--commit'"),
    "serve-decisions-nice-too-high": (("serve", "--decisions", "process", "--decisions-nice",
                                       "20", "--dir", "state", "--port", "0"),
                                      "--decisions-nice"),
    "serve-switch-interval-zero": (("serve", "--switch-interval-ms", "0", "--dir", "state",
                                    "--port", "0"), "--switch-interval-ms"),
}


@pytest.mark.parametrize("case", list(OTHER_CASES))
def test_other_commands(refuse: Refuse, work: Path, data_dir: Path, case: str) -> None:
    args, says = OTHER_CASES[case]
    if args and args[0] in ("plan", "demand", "serve") and "--data" not in args:
        args = (*args, "--data", str(data_dir))
    if args and args[0] == "plan":
        args = (*args, "--out", "p", "--executor" if "--executor" not in args else "",
                "serial" if "--executor" not in args else "")
        args = tuple(a for a in args if a)
    refuse(*args, says=says)
