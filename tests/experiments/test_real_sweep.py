"""End to end with the real simulator on a tiny grid (Belvedere, 3 shuttles, base day)."""

from __future__ import annotations

from pathlib import Path

import pytest

from microtransit.base.offline import linked_resources
from microtransit.config import Scenario
from microtransit.experiments import (
    DaskExecutor,
    ResultStore,
    SerialExecutor,
    run_sweep,
)
from microtransit.report import write_tracks_map

from .helpers import snapshot

pytestmark = pytest.mark.slow

GRID = [Scenario(zone="belvedere", fleet=3, sfl="I", seed=1),
        Scenario(zone="belvedere", fleet=3, sfl="III")]


def test_real_runs_identical_on_serial_and_dask_and_map(
    data_dir: Path, tmp_path: Path
) -> None:
    # the process pool is compared with the stand-in (test_executors.py); here the serial
    # executor and Dask's default LocalCluster run the real simulator
    snaps = {}
    for ex in (SerialExecutor(), DaskExecutor(2)):
        root = tmp_path / ex.name
        res = run_sweep(GRID, root, executor=ex, data_dir=data_dir)
        assert (res.done, res.failed) == (2, 0), ResultStore(root).failures()
        snaps[ex.name] = snapshot(root)
    assert snaps["dask"] == snaps["serial"]
    store = ResultStore(tmp_path / "serial")
    for key in store.finished_keys():
        files = {p.name for p in (store.runs_dir / key).iterdir()}
        assert {"trips.parquet", "legs.parquet", "epochs.parquet", "summary.json",
                "config.toml"} <= files
    for _, s in store.summaries():
        assert s["requests"] == 39  # the base day
        assert len(s["km_per_vehicle"]) == 3
    # a rerun does nothing
    again = run_sweep(GRID, tmp_path / "serial", data_dir=data_dir)
    assert (again.skipped, again.done) == (2, 0)
    # the real legs table maps (the full report is tested on a fake sweep in tests/report)
    key = store.finished_keys()[0]
    out = write_tracks_map(store.runs_dir / key, tmp_path / "map.html")
    page = out.read_text()
    assert 'id="mt-slider"' in page
    assert linked_resources(page) == []
