"""``run --config F``: a scenario TOML with a bad value, key, table or file.

Every field of Scenario, DispatchParams, PricingParams, EngineParams, RebalanceParams and
DriverParams gets the bad values its schema rule must refuse (see ``schema_cases``); the one
line names the file and ``table.key``. Hand-written cases cover what the schema does not generate.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import tomli_w

from microtransit.config import (
    DispatchParams,
    DriverParams,
    EngineParams,
    PricingParams,
    RebalanceParams,
    Scenario,
    unflatten,
)

from .conftest import Refuse
from .schema_cases import field_cases

TABLES: dict[str, type] = {"": Scenario, "dispatch": DispatchParams,
                           "dispatch.pricing": PricingParams, "engine": EngineParams,
                           "rebalance": RebalanceParams, "driver": DriverParams}

GENERATED = [
    pytest.param(table, name, value, id=f"{table or 'scenario'}.{cid}")
    for table, cls in TABLES.items()
    for cid, name, value in field_cases(cls)
]


def _run(refuse: Refuse, text: str | bytes, *, says: tuple[str, ...] | str = ()) -> str:
    path = Path("scenario.toml")
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return refuse("run", "--quiet", "--config", path, "--out", "r", says=says)


@pytest.mark.parametrize(("table", "name", "value"), GENERATED)
def test_every_field_refuses_bad_values(refuse: Refuse, work: Path, table: str, name: str,
                                        value: Any) -> None:
    key = f"{table}.{name}" if table else name
    doc = unflatten({key: value})
    _run(refuse, tomli_w.dumps(doc), says=("scenario.toml", f"field '{key}'", "expected"))


HAND: dict[str, tuple[str, tuple[str, ...]]] = {
    "fleet-float": ("fleet = 2.5\n", ("field 'fleet'", "got 2.5")),
    "fleet-true": ("fleet = true\n", ("field 'fleet'", "got true")),
    "fleet-word": ('fleet = "four"\n', ("field 'fleet'", 'got "four"')),
    "seed-word": ('seed = "abc"\n', ("field 'seed'",)),
    "seed-negative": ("seed = -1\n", ("field 'seed'", "got -1")),
    "dispatch-word": ('dispatch = "fast"\n', ("field 'dispatch'", "expected a table")),
    "capacity-float": ("[dispatch]\ncapacity = 2.5\n", ("field 'dispatch.capacity'",)),
    "enabled-no": ('[rebalance]\nenabled = "no"\n', ("field 'rebalance.enabled'",)),
    "dwell-nan": ("[dispatch]\ndwell_s = nan\n", ("field 'dispatch.dwell_s'", "got nan")),
    "dwell-inf": ("[dispatch]\ndwell_s = inf\n", ("field 'dispatch.dwell_s'", "got inf")),
    "epoch-tiny": ("[dispatch]\nepoch_s = 0.001\n", ("field 'dispatch.epoch_s'",)),
    "epoch-zero": ("[dispatch]\nepoch_s = 0\n", ("field 'dispatch.epoch_s'",)),
    "congestion-top": ("congestion_b = 1.2\n", ("field 'congestion_b'", "unknown key")),
    "congestion-table": ("[congestion]\nb = 1.2\n", ("field 'congestion'", "unknown key")),
    "unknown-top": ("fleets = 4\n", ("field 'fleets'", "unknown key")),
    "unknown-dispatch": ("[dispatch]\nepoch = 30\n", ("field 'dispatch.epoch'", "unknown key")),
    "unknown-rebalance": ("[rebalance]\nwindow = 60\n",
                          ("field 'rebalance.window'", "unknown key")),
    "unknown-driver": ("[driver]\nthreshold = 1\n", ("field 'driver.threshold'", "unknown key")),
    "unknown-subtable": ("[dispatch.extra]\n", ("field 'dispatch.extra'", "unknown key")),
    "empty-table-for-int": ("[fleet]\n", ("field 'fleet'", "got a table")),
    "empty-table-for-str": ("[zone]\n", ("field 'zone'", "got a table")),
    "empty-array-for-table": ("rebalance = []\n", ("field 'rebalance'", "expected a table")),
    "number-for-table": ("driver = 3\n", ("field 'driver'", "expected a table")),
    "table-inside-table": ("[rebalance.enabled]\n", ("field 'rebalance.enabled'",)),
    "service-reversed": ("service_start_s = 50000\nservice_end_s = 40000\n",
                         ("service_start_s", "must be before service_end_s")),
    "service-empty": ("service_start_s = 40000\nservice_end_s = 40000\n",
                      ("service_start_s", "must be before service_end_s")),
    "park-anywhere-enabled": ('[rebalance]\npark = "anywhere"\n', ("[rebalance]", "park")),
    "all-weights-zero": ("[dispatch]\nwait_weight = 0\n", ("[dispatch]", "wait_weight")),
    "preset-unknown": ('[dispatch]\npreset = "best"\n', ("field 'dispatch.preset'",)),
    "preset-then-bad-key": ('[dispatch]\npreset = "service"\ncapacity = 0\n',
                            ("field 'dispatch.capacity'",)),
    "syntax-double-equals": ("fleet = = 3\n", ("invalid TOML",)),
    "syntax-unclosed-table": ("[dispatch\nepoch_s = 30\n", ("invalid TOML",)),
    "syntax-duplicate-key": ("fleet = 3\nfleet = 4\n", ("invalid TOML",)),
    "syntax-json": ('{"fleet": 3}\n', ("invalid TOML",)),
    "zone-unknown": ('zone = "nowhere"\n', ("field 'zone'", "unknown zone")),
    "zone-spec-missing": ('zone = "nowhere.toml"\n', ("nowhere.toml", "not found")),
    "requests-file-missing": ('requests_file = "nope.csv"\n', ("nope.csv", "not found")),
    "day-not-in-history": ('day = "1999-01-01"\n', ("field 'day'",)),
    "response-times-missing": ('[driver]\nresponse_times_file = "nope.csv"\n', ("nope.csv",)),
    # issue 16 item 10: in range, but the day can never finish: refused before it
    "epoch-an-hour": ("[dispatch]\nepoch_s = 3600\n",
                      ("field 'dispatch.epoch_s'", "ever worth serving")),
    "capacity-below-the-groups": ("[dispatch]\ncapacity = 1\n",
                                  ("field 'dispatch.capacity'", "up to 2 riders")),
    "capacity-below-the-3x-groups": ("ridership = 3\n[dispatch]\ncapacity = 2\n",
                                     ("field 'dispatch.capacity'", "riders")),
    # issue 16 item 9: a request file is the whole day, in a TOML too
    "requests-and-ridership": ('requests_file = "day.csv"\nridership = 3\n',
                               ("field 'ridership'", "requests_file is the whole day")),
    "requests-and-day": ('requests_file = "day.csv"\nday = "2022-08-31"\n',
                         ("field 'day'", "requests_file is the whole day")),
    "requests-ridership-and-day": ('requests_file = "day.csv"\nridership = 2\n'
                                   'day = "2022-08-31"\n', ("field 'ridership'",)),
}


@pytest.mark.parametrize("case", list(HAND))
def test_hand_written(refuse: Refuse, work: Path, data_dir: Path, case: str) -> None:
    text, says = HAND[case]
    Path("scenario.toml").write_text(text)
    refuse("run", "--quiet", "--config", "scenario.toml", "--out", "r", "--data", data_dir,
           says=says)


@pytest.mark.parametrize(("content", "says"), [
    pytest.param(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe", "not a text file", id="binary"),
    pytest.param(b"fleet = 3\n\xff\xfe\n", "not a text file", id="bad-utf8-tail"),
    pytest.param(b"\x00" * 64, "invalid TOML", id="nul-bytes"),
])
def test_binary_config(refuse: Refuse, work: Path, content: bytes, says: str) -> None:
    _run(refuse, content, says=("scenario.toml", says))


def test_config_is_a_directory(refuse: Refuse, work: Path) -> None:
    Path("scenario.toml").mkdir()
    refuse("run", "--quiet", "--config", "scenario.toml", "--out", "r",
           says="is a directory")


def test_config_missing(refuse: Refuse, work: Path) -> None:
    refuse("run", "--quiet", "--config", "nothere.toml", "--out", "r", says="file not found")


def test_config_empty_path(refuse: Refuse, work: Path) -> None:
    refuse("run", "--quiet", "--config", "", "--out", "r")


#: issue 16 item 9: the request file and the ridership or day from two places
#: (file, then flags): the one line names where each came from.
WHOLE_DAY: dict[str, tuple[str, tuple[str, ...], tuple[str, ...]]] = {
    "run-config-requests-flag-ridership": (
        'requests_file = "day.csv"\n', ("run", "--ridership", "2"),
        ("field '--ridership'", "requests_file is the whole day")),
    "run-config-requests-flag-day": (
        'requests_file = "day.csv"\n', ("run", "--day", "2022-08-31"), ("field '--day'",)),
    "run-config-ridership-flag-requests": (
        "ridership = 3\n", ("run", "--requests", "day.csv"),
        ("scenario.toml", "field 'ridership'", "--requests")),
    "run-config-day-flag-requests": (
        'day = "2022-08-31"\n', ("run", "--requests", "day.csv"),
        ("scenario.toml", "field 'day'", "--requests")),
    "plan-config-ridership-flag-requests": (
        "ridership = 2\n", ("plan", "--requests", "day.csv"),
        ("scenario.toml", "field 'ridership'", "--requests")),
    "plan-config-day-flag-requests": (
        'day = "2022-08-31"\n', ("plan", "--requests", "day.csv"),
        ("scenario.toml", "field 'day'")),
    "plan-config-requests-flag-ridership": (
        'requests_file = "day.csv"\n', ("plan", "--ridership", "2"),
        ("field '--ridership'", "requests_file is the whole day")),
    "plan-config-requests-and-day": (
        'requests_file = "day.csv"\nday = "2022-08-31"\n', ("plan",),
        ("scenario.toml", "field 'day'")),
}


@pytest.mark.parametrize("case", list(WHOLE_DAY))
def test_a_request_file_is_the_whole_day(refuse: Refuse, work: Path, data_dir: Path,
                                         stops: tuple[str, str, str], case: str) -> None:
    text, (command, *flags), says = WHOLE_DAY[case]
    a, b, _ = stops
    Path("day.csv").write_text("request_id,user_id,passengers,pickup_stop,dropoff_stop,"
                               f"t_request\nq1,u1,1,{a},{b},25200\n")
    Path("scenario.toml").write_text(text)
    extra = ("--executor", "serial") if command == "plan" else ("--quiet",)
    refuse(command, "--config", "scenario.toml", *flags, "--out", "r", "--data", data_dir,
           *extra, says=says)
