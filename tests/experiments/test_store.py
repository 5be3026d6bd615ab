from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from microtransit.base.outputs import write_marker
from microtransit.config import Scenario
from microtransit.errors import MicrotransitError
from microtransit.experiments import ResultStore, run_sweep
from microtransit.experiments.store import Task, _make_run_tmp, execute, run_key, scenario_hash

from .standin import fake_run


def test_hash_is_stable_and_sensitive() -> None:
    a = Scenario(zone="belvedere", fleet=3)
    assert scenario_hash(a) == scenario_hash(Scenario.from_dict(a.to_dict()))
    assert scenario_hash(a) == scenario_hash(a.to_dict())
    # key order must not matter
    assert scenario_hash(dict(reversed(list(a.to_dict().items())))) == scenario_hash(a)
    others = [a.replace(fleet=4), a.replace(seed=1), a.replace(sfl="II"),
              a.replace(rebalance=a.rebalance.__class__(mode="parked-aware"))]
    assert len({scenario_hash(s) for s in [a, *others]}) == 5
    assert run_key(a).startswith("belvedere-f3-I-r1-s0-")


def test_execute_writes_a_complete_run_atomically(tmp_path: Path) -> None:
    sc = Scenario(zone="belvedere", fleet=3)
    key = run_key(sc)
    out = execute(Task(key, sc.to_dict(), str(tmp_path), fake_run))
    assert out.ok
    run = tmp_path / "runs" / key
    assert sorted(p.name for p in run.iterdir()) == [
        "config.toml", "legs.parquet", "summary.json", "trips.parquet"]
    assert Scenario.from_toml(run / "config.toml") == sc
    assert json.loads((run / "summary.json").read_text())["requests"] == 39
    assert list((tmp_path / ".tmp").iterdir()) == []  # temp dir cleaned up
    # a second execute skips the finished run
    assert execute(Task(key, sc.to_dict(), str(tmp_path), fake_run)).skipped


def _crash_midway(scenario: Scenario, out_dir: Path) -> dict[str, object]:
    out_dir.mkdir(parents=True)
    (out_dir / "trips.parquet").write_bytes(b"half")
    raise KeyboardInterrupt  # not an Exception: simulates the process dying mid-write


def test_a_run_dying_midway_leaves_nothing_in_runs(tmp_path: Path) -> None:
    sc = Scenario(fleet=3)
    with pytest.raises(KeyboardInterrupt):
        execute(Task(run_key(sc), sc.to_dict(), str(tmp_path), _crash_midway))
    store = ResultStore(tmp_path)
    assert store.finished_keys() == []
    assert not store.is_done(sc)


def test_stale_temp_dirs_are_removed_and_runs_redone(tmp_path: Path) -> None:
    write_marker(tmp_path, "sweep", files=())  # as the killed sweep left it
    stale = _make_run_tmp(tmp_path, "belvedere-f3-I-r1-s0-xxxx") / "run"
    stale.mkdir(parents=True)
    (stale / "summary.json").write_text("{}")
    drafts = tmp_path / ".tmp" / "my_drafts"  # someone else's, in .tmp/: never removed
    drafts.mkdir()
    (drafts / "chapter2.tex").write_text("\\chapter{Two}\n")
    res = run_sweep([Scenario(fleet=3)], tmp_path, run_fn=fake_run)
    assert res.done == 1
    assert list((tmp_path / ".tmp").iterdir()) == [drafts]
    assert (drafts / "chapter2.tex").read_text() == "\\chapter{Two}\n"


def test_failures_are_recorded_and_do_not_stop_the_sweep(tmp_path: Path) -> None:
    grid = [Scenario(zone="fail", fleet=3), Scenario(fleet=3), Scenario(fleet=4)]
    res = run_sweep(grid, tmp_path, run_fn=fake_run)
    assert (res.done, res.failed, res.skipped) == (2, 1, 0)
    store = ResultStore(tmp_path)
    (fail,) = store.failures()
    assert fail["error"] == "RuntimeError: this zone always fails"
    assert fail["scenario"]["zone"] == "fail"
    assert "Traceback" in fail["traceback"]
    assert len(store.finished_keys()) == 2
    # rerun: finished runs are skipped, the failed one is retried (and fails again)
    res2 = run_sweep(grid, tmp_path, run_fn=fake_run)
    assert (res2.done, res2.failed, res2.skipped) == (0, 1, 2)
    assert [s.zone for s in store.read_grid()] == ["fail", "belvedere", "belvedere"]


def test_load_summaries_flattens_the_scenario(tmp_path: Path) -> None:
    run_sweep([Scenario(fleet=3, sfl="III"), Scenario(fleet=4)], tmp_path, run_fn=fake_run)
    df = ResultStore(tmp_path).load_summaries()
    assert sorted(df["fleet"]) == [3, 4]
    assert set(df["rebalance_mode"]) == {"paper"}
    assert {"wait_mean_s", "km_per_vehicle", "users", "key"} <= set(df.columns)


def test_one_sweep_at_a_time(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    with store.lock(), pytest.raises(MicrotransitError, match="another sweep"):
        run_sweep([Scenario(fleet=3)], tmp_path, run_fn=fake_run)
    assert os.path.exists(tmp_path / ".lock")
