"""The run directory: every file present, readable, and the config reruns the scenario."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from microtransit.config import Scenario
from microtransit.sim import simulate, write_run
from microtransit.zone import grid_zone

T0 = 6 * 3600.0


@pytest.fixture
def result(demand_of):
    zone = grid_zone(3, 3, idle_stops=(0,))
    rows = [(4, 8, T0 + 600, 2), (2, 6, T0 + 700, 1)]
    return simulate(zone, demand_of(rows), Scenario(zone="grid", fleet=1, sfl="II"))


def test_run_directory_round_trip(tmp_path, result):
    out = write_run(result, tmp_path / "run")
    assert sorted(p.name for p in out.iterdir()) == [
        "config.toml", "epochs.parquet", "legs.parquet", "summary.json", "trips.parquet"]
    pd.testing.assert_frame_equal(pd.read_parquet(out / "trips.parquet"), result.trips)
    pd.testing.assert_frame_equal(pd.read_parquet(out / "legs.parquet"), result.legs)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["requests"] == 2
    assert summary["users"] == 3
    assert Scenario.from_toml(out / "config.toml") == result.scenario
    # no temporary directories left beside it
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_rewrite_replaces_whole_directory(tmp_path, result):
    out = tmp_path / "run"
    write_run(result, out)
    (out / "stale.txt").write_text("from an older run")
    write_run(result, out)
    assert not (out / "stale.txt").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_failed_write_leaves_nothing(tmp_path, result, monkeypatch):
    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(pd.DataFrame, "to_parquet", boom)
    with pytest.raises(OSError, match="disk full"):
        write_run(result, tmp_path / "run")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("solver", ["highs", "ortools"])
def test_scenario_picks_the_solver_backend(solver, demand_of):
    if solver == "ortools":
        pytest.importorskip("ortools")
    from microtransit.config import DispatchParams

    zone = grid_zone(3, 3, idle_stops=(0,))
    rows = [(4, 8, T0 + 600, 2), (2, 6, T0 + 700, 1)]
    sc = Scenario(zone="grid", fleet=1, sfl="II", dispatch=DispatchParams(solver=solver))
    res = simulate(zone, demand_of(rows), sc)
    assert res.summary["fallbacks"] == 0
    assert res.trips.t_dropoff.notna().all()


def test_unknown_solver_is_an_input_error(demand_of):
    from microtransit.config import DispatchParams
    from microtransit.errors import InputError

    zone = grid_zone(3, 3, idle_stops=(0,))
    sc = Scenario(zone="grid", fleet=1, sfl="II", dispatch=DispatchParams(solver="cplex"))
    with pytest.raises(InputError, match="unknown solver"):
        simulate(zone, demand_of([(4, 8, T0 + 600)]), sc)
