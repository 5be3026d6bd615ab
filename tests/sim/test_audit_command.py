"""``microtransit audit RUN`` (exit 0 sound, 1 violations, 2 bad input), and a run that
fails its audit: written for inspection, marked failed, never taken as a result."""

from __future__ import annotations

import json
import logging
import shutil
import sys
from pathlib import Path

import pandas as pd
import pytest

from microtransit.audit.run_dir import audit_run_dir
from microtransit.base.outputs import read_marker
from microtransit.config import Scenario
from microtransit.errors import AuditError
from microtransit.experiments.store import ResultStore, run_key
from microtransit.sim import run_scenario

from .conftest import AppendDispatcher

SCENARIO = Scenario(zone="belvedere", fleet=2, sfl="III", dispatcher="insertion", seed=0)


def cli(monkeypatch, capsys, *args: str) -> tuple[int, str, str]:  # type: ignore[no-untyped-def]
    """``microtransit ARGS`` through the console entry point, in this process."""
    from microtransit.cli import main

    monkeypatch.setattr(sys, "argv", ["microtransit", *args])
    with pytest.raises(SystemExit) as exc:
        main()
    out = capsys.readouterr()
    return int(exc.value.code or 0), out.out, out.err


@pytest.fixture(scope="module")
def sound_run(tmp_path_factory) -> Path:  # type: ignore[no-untyped-def]
    out = tmp_path_factory.mktemp("runs") / "sound"
    run_scenario(SCENARIO, out_dir=out)
    return out


def copy_of(run: Path, tmp_path: Path) -> Path:
    dest = tmp_path / "copy"
    shutil.copytree(run, dest)
    return dest


def test_a_sound_run_exits_0(sound_run, monkeypatch, capsys):
    assert audit_run_dir(sound_run) == []
    code, out, err = cli(monkeypatch, capsys, "audit", str(sound_run))
    assert (code, err) == (0, "")
    assert out.strip() == f"{sound_run}: sound"


def test_a_rider_removed_from_the_tables_exits_1(sound_run, tmp_path, monkeypatch, capsys):
    run = copy_of(sound_run, tmp_path)
    trips = pd.read_parquet(run / "trips.parquet")
    legs = pd.read_parquet(run / "legs.parquet")
    gone = trips.iloc[7]
    on = ((legs.vehicle_id == gone.vehicle_id) & (legs.t_depart >= gone.t_pickup)
          & (legs.t_arrive <= gone.t_dropoff))
    legs.loc[on, "onboard_passengers"] -= int(gone.passengers)
    legs.loc[on, "onboard_requests"] -= 1
    trips.drop(index=7).to_parquet(run / "trips.parquet", index=False)
    legs.to_parquet(run / "legs.parquet", index=False)
    code, out, err = cli(monkeypatch, capsys, "audit", str(run))
    assert (code, err) == (1, "")
    assert out.strip().splitlines() == [
        f"request {gone.request_id}: in the day's demand but not in trips",
        f"{run}: 1 violation(s)"]


def test_a_stretched_ride_and_a_falsified_direct_time_exit_1(sound_run, tmp_path, monkeypatch,
                                                             capsys):
    run = copy_of(sound_run, tmp_path)
    trips = pd.read_parquet(run / "trips.parquet")
    rid, direct = trips.request_id.iloc[3], float(trips.direct_time_s.iloc[3])
    trips.loc[3, "direct_time_s"] = direct + 1000.0
    trips.to_parquet(run / "trips.parquet", index=False)
    code, out, _ = cli(monkeypatch, capsys, "audit", str(run))
    assert code == 1
    assert out.splitlines()[0] == (f"request {rid}: direct_time_s {direct + 1000:.3f} s, "
                                   f"the raw graph says {direct:.3f} s")


@pytest.mark.parametrize(("damage", "message"), [
    ("missing", "not a run directory (no such directory)"),
    ("a-file", "not a run directory (not a directory)"),
    ("no-config", "not a run directory (no config.toml)"),
    ("no-legs", "legs.parquet: not a run directory (no such file)"),
    ("garbage-trips", "trips.parquet: not a Parquet table"),
    ("column-missing", "trips.parquet, field 't_pickup': missing column"),
    ("column-text", "legs.parquet, field 't_arrive': expected numbers"),
    ("unknown-stop", "trips.parquet, row 1, field 'pickup_stop': 'nowhere' is not a stop"),
    ("bad-config", "config.toml, field 'fleet'"),
    ("bad-schedule", "summary.json, field 'idle_schedule'"),
])
def test_bad_input_exits_2_with_one_line(sound_run, tmp_path, monkeypatch, capsys, damage,
                                         message):
    run = copy_of(sound_run, tmp_path)
    if damage == "missing":
        run = tmp_path / "nowhere"
    elif damage == "a-file":
        run = run / "summary.json"
    elif damage == "no-config":
        (run / "config.toml").unlink()
    elif damage == "no-legs":
        (run / "legs.parquet").unlink()
    elif damage == "garbage-trips":
        (run / "trips.parquet").write_bytes(b"\x00" * 4096)
    elif damage in ("column-missing", "unknown-stop"):
        trips = pd.read_parquet(run / "trips.parquet")
        if damage == "column-missing":
            trips = trips.drop(columns="t_pickup")
        else:
            trips.loc[0, "pickup_stop"] = "nowhere"
        trips.to_parquet(run / "trips.parquet", index=False)
    elif damage == "column-text":
        legs = pd.read_parquet(run / "legs.parquet")
        legs["t_arrive"] = legs["t_arrive"].astype(str)
        legs.to_parquet(run / "legs.parquet", index=False)
    elif damage == "bad-config":
        text = (run / "config.toml").read_text()
        (run / "config.toml").write_text(text.replace("fleet = 2", 'fleet = "two"'))
    elif damage == "bad-schedule":
        summary = json.loads((run / "summary.json").read_text())
        summary["idle_schedule"] = "everywhere"
        (run / "summary.json").write_text(json.dumps(summary))
    code, out, err = cli(monkeypatch, capsys, "audit", str(run))
    assert code == 2, (out, err)
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


# ----- a run that fails its audit ------------------------------------------------------------
@pytest.fixture
def broken_dispatcher(monkeypatch):  # type: ignore[no-untyped-def]
    """Every run dispatched by a plug-in that puts each new pickup first and ignores ride
    limits and capacity: a run the audit must fail."""
    monkeypatch.setattr("microtransit.sim.run.make_dispatcher",
                        lambda scenario: AppendDispatcher(front=True))


def test_a_run_that_fails_its_audit_is_written_marked_failed(broken_dispatcher, tmp_path,
                                                             monkeypatch, capsys):
    out = tmp_path / "failed"
    code, _, err = cli(monkeypatch, capsys, "run", "--zone", "belvedere", "--fleet", "1",
                       "--sfl", "II", "--out", str(out), "--quiet")
    assert code == 1
    assert "run audit failed with" in err
    assert f"the failed run is written to {out}" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["audit"] == "failed"
    violations = summary["audit_violations"]
    assert any("above its ride limit" in v for v in violations)
    marker = read_marker(out)
    assert marker is not None
    assert marker["audit"] == "failed"
    # the failed run's tables are there to inspect, and the audit command agrees
    assert audit_run_dir(out) == violations
    code, printed, _ = cli(monkeypatch, capsys, "audit", str(out))
    assert code == 1
    assert printed.splitlines()[:-1] == violations
    # a sound run written over it with --force is marked passed
    monkeypatch.undo()
    code, _, err = cli(monkeypatch, capsys, "run", "--zone", "belvedere", "--fleet", "2",
                       "--sfl", "II", "--dispatcher", "insertion", "--out", str(out),
                       "--force", "--quiet")
    assert code == 0, err
    assert json.loads((out / "summary.json").read_text())["audit"] == "passed"
    assert read_marker(out)["audit"] == "passed"  # type: ignore[index]


def test_run_scenario_raises_after_writing(broken_dispatcher, tmp_path):
    out = tmp_path / "failed"
    with pytest.raises(AuditError) as err:
        run_scenario(SCENARIO.replace(fleet=1), out_dir=out)
    assert err.value.violations
    assert json.loads((out / "summary.json").read_text())["audit_violations"] == \
        err.value.violations


def test_results_leave_out_a_failed_run_with_a_warning(broken_dispatcher, sound_run, tmp_path,
                                                      caplog):
    # a sweep directory holding a sound run and one that failed its audit (written for
    # inspection): only the sound one is a result, the other is named in a warning
    store = ResultStore(tmp_path)
    good = store.runs_dir / run_key(SCENARIO)
    shutil.copytree(sound_run, good)
    failed = SCENARIO.replace(fleet=1)
    with pytest.raises(AuditError) as err:
        run_scenario(failed, out_dir=store.runs_dir / run_key(failed))
    with caplog.at_level(logging.WARNING):
        table = store.load_summaries()
    assert table.key.tolist() == [good.name]
    first = err.value.violations[0]
    more = len(err.value.violations) - 1
    assert [r.getMessage() for r in caplog.records if "left out" in r.getMessage()] == [
        f"run {run_key(failed)} left out of the results: it failed its audit ({first}, and "
        f"{more} more)"]


def test_a_sweep_records_a_run_that_fails_its_audit_as_failed(tmp_path, monkeypatch):
    # the one-shuttle run is dispatched by the broken plug-in, the other soundly
    from microtransit.experiments.sweep import run_sweep
    from microtransit.sim.run import make_dispatcher

    monkeypatch.setattr("microtransit.sim.run.make_dispatcher",
                        lambda sc: AppendDispatcher(front=True) if sc.fleet == 1
                        else make_dispatcher(sc))
    bad = SCENARIO.replace(fleet=1)
    result = run_sweep([SCENARIO, bad], tmp_path / "sweep")
    assert (result.done, result.failed) == (1, 1)
    store = ResultStore(tmp_path / "sweep")
    assert store.finished_keys() == [run_key(SCENARIO)]
    (record,) = store.failures()
    assert record["key"] == run_key(bad)
    assert record["error"].startswith("AuditError: run audit failed with")
    assert store.load_summaries().key.tolist() == [run_key(SCENARIO)]
