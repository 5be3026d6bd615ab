"""The run directory: every file present, readable, and the config reruns the scenario."""

from __future__ import annotations

import json
import socket

import pandas as pd
import pytest

from microtransit.base.outputs import file_entry, read_marker, sign
from microtransit.config import Scenario
from microtransit.errors import InputError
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
        ".microtransit", "config.toml", "epochs.parquet", "legs.parquet", "summary.json",
        "trips.parquet"]
    marker = json.loads((out / ".microtransit").read_text())
    assert marker["kind"] == "run"
    assert sorted(marker["files"]) == ["config.toml", "epochs.parquet", "legs.parquet",
                                      "summary.json", "trips.parquet"]
    for name, entry in marker["files"].items():  # each file's size and hash, signed
        assert entry == file_entry(out / name)
    assert read_marker(out) is not None
    pd.testing.assert_frame_equal(pd.read_parquet(out / "trips.parquet"), result.trips)
    pd.testing.assert_frame_equal(pd.read_parquet(out / "legs.parquet"), result.legs)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["requests"] == 2
    assert summary["users"] == 3
    assert Scenario.from_toml(out / "config.toml") == result.scenario
    # no temporary directories left beside it
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_rewrite_needs_force_and_keeps_foreign_files(tmp_path, result):
    out = tmp_path / "run"
    write_run(result, out)
    with pytest.raises(InputError, match="pass --force"):
        write_run(result, out)
    write_run(result, out, force=True)  # the tool's own files, unchanged: replaced
    pd.testing.assert_frame_equal(pd.read_parquet(out / "trips.parquet"), result.trips)
    (out / "trips.parquet").write_bytes(b"edited")  # changed since the tool wrote it: kept
    with pytest.raises(InputError, match=r"changed since \(trips.parquet\)"):
        write_run(result, out, force=True)
    assert (out / "trips.parquet").read_bytes() == b"edited"
    (out / "trips.parquet").unlink()
    result.trips.to_parquet(out / "trips.parquet", index=False)  # as written: replaceable
    write_run(result, out, force=True)
    (out / "notes.txt").write_text("someone's notes")
    with pytest.raises(InputError, match="did not write"):
        write_run(result, out, force=True)
    assert (out / "notes.txt").read_text() == "someone's notes"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


@pytest.mark.parametrize("make", ["file", "foreign dir"])
def test_refuses_what_the_tool_did_not_write(tmp_path, result, make):
    out = tmp_path / "out"
    if make == "file":
        out.write_text("ch1")
    else:
        out.mkdir()
        (out / "ch1.tex").write_text("ch1")
    with pytest.raises(InputError):
        write_run(result, out, force=True)
    assert (out.read_text() if make == "file" else (out / "ch1.tex").read_text()) == "ch1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_stale_temp_of_a_dead_writer_is_removed(tmp_path, result):
    stale = tmp_path / ".run.abcd1234"
    stale.mkdir()
    (stale / "trips.parquet").write_bytes(b"partial")
    tag = {"host": socket.gethostname(), "pid": 999999999, "target": "run"}
    (stale / ".microtransit-tmp").write_text(json.dumps({**tag, "mac": sign(tag)}))
    stale.rename(tmp_path / ".run.mt-new-abcd1234")  # signed, its writer gone: removed
    foreign = tmp_path / ".run.mt-new-keepme"  # no tag: not the tool's, left alone
    foreign.mkdir()
    (foreign / "x").write_text("x")
    write_run(result, tmp_path / "run")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".run.mt-new-keepme", "run"]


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


def test_unknown_solver_is_an_input_error():
    from microtransit.config import DispatchParams

    # refused when the settings are made, before any simulation
    with pytest.raises(ValueError, match=r'dispatch\.solver = "cplex": expected one of'):
        DispatchParams(solver="cplex")
    with pytest.raises(InputError, match=r"field 'dispatch\.solver'"):
        Scenario.from_dict({"dispatch": {"solver": "cplex"}})


def test_run_scenario_reruns_with_force_and_speaks_python(tmp_path, monkeypatch):
    """The Python API names its own argument, not the CLI's flags (issue 20 item 6)."""
    from microtransit.sim.run import run_scenario

    monkeypatch.chdir(tmp_path)
    sc = Scenario(zone="belvedere", fleet=3, sfl="II")
    first = run_scenario(sc, out_dir="runs/py")
    with pytest.raises(InputError) as info:
        run_scenario(sc, out_dir="runs/py")
    assert info.value.field == "out_dir"
    assert "pass force=True" in str(info.value)
    assert "--" not in str(info.value)
    again = run_scenario(sc, out_dir="runs/py", force=True)
    pd.testing.assert_frame_equal(first.trips, again.trips)
