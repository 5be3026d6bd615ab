"""End to end with the real simulator on a tiny grid (Belvedere, 3 shuttles, base day)."""

from __future__ import annotations

from pathlib import Path

import pytest

from microtransit.config import Scenario
from microtransit.experiments import (
    DaskExecutor,
    ProcessExecutor,
    ResultStore,
    SerialExecutor,
    run_sweep,
)
from microtransit.report import build_report

from .helpers import snapshot

pytestmark = [pytest.mark.data, pytest.mark.slow]

GRID = [Scenario(zone="belvedere", fleet=3, sfl="I", seed=0),
        Scenario(zone="belvedere", fleet=3, sfl="I", seed=1),
        Scenario(zone="belvedere", fleet=3, sfl="III")]


def test_real_runs_identical_on_every_executor_and_report_builds(
    data_dir: Path, tmp_path: Path
) -> None:
    snaps = {}
    for ex in (SerialExecutor(), ProcessExecutor(2), DaskExecutor(2)):
        root = tmp_path / ex.name
        res = run_sweep(GRID, root, executor=ex, data_dir=data_dir)
        assert (res.done, res.failed) == (3, 0), ResultStore(root).failures()
        snaps[ex.name] = snapshot(root)
    assert snaps["process"] == snaps["serial"]
    assert snaps["dask"] == snaps["serial"]
    store = ResultStore(tmp_path / "serial")
    for key in store.finished_keys():
        files = {p.name for p in (store.runs_dir / key).iterdir()}
        assert {"trips.parquet", "legs.parquet", "epochs.parquet", "summary.json",
                "config.toml"} <= files
    s0, s1 = (store.summary(k) for k in store.finished_keys()[:2])
    assert s0["requests"] == s1["requests"] == 39  # the base day, whatever the seed
    # a rerun does nothing
    again = run_sweep(GRID, tmp_path / "serial", data_dir=data_dir)
    assert (again.skipped, again.done) == (3, 0)
    rep = build_report(tmp_path / "serial", out_dir=tmp_path / "report")
    assert rep.map is not None
    assert rep.map.stat().st_size > 10_000
