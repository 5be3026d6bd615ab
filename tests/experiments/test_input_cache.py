"""A sweep's workers load each zone and day of requests once: same results as loading
them for every run, and never an input of another sweep."""

from __future__ import annotations

import dataclasses
import functools
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pytest

from microtransit.config import Scenario
from microtransit.experiments import SerialExecutor, run_sweep
from microtransit.experiments.sweep import (
    DEMAND_BLIND_FIELDS,
    RunInputs,
    _put,
    simulate_into,
    simulator,
)
from microtransit.sim.run import scenario_demand
from microtransit.zone import load_zone

from .helpers import snapshot

# Belvedere at 2x (sampled from the synthetic history: the seed matters), fleets and SFLs
# that differ, and SFL I over two seeds on one fixed demand seed, as in the paper grid
GRID = [Scenario(zone="belvedere", fleet=f, sfl=sfl, ridership=2, seed=seed, demand_seed=0)
        for f, sfl, seed in ((3, "I", 0), (3, "I", 1), (4, "III", 0))]


def _same_demand(a: object, b: object) -> bool:
    fa, fb = dataclasses.asdict(a), dataclasses.asdict(b)  # type: ignore[call-overload]
    return fa.keys() == fb.keys() and all(
        # the rule columns (t_booked, t_cancel) are NaN where a request has none
        np.array_equal(fa[k], fb[k], equal_nan=fa[k].dtype.kind == "f")
        if isinstance(fa[k], np.ndarray) else fa[k] == fb[k]
        for k in fa)


def test_demand_does_not_depend_on_the_fields_the_cache_ignores(data_dir: Path) -> None:
    # the cache's key leaves these fields out: if scenario_demand ever read one of them,
    # runs would share a wrong day of requests; this test would then fail
    assert set(DEMAND_BLIND_FIELDS) == {"fleet", "sfl", "seed", "demand_seed"}
    zone = load_zone("belvedere", data_dir=data_dir)
    base = Scenario(zone="belvedere", fleet=3, sfl="I", ridership=2, seed=5, demand_seed=1)
    ref = scenario_demand(base, zone, data_dir=data_dir)
    for other in (base.replace(fleet=5), base.replace(sfl="IV"), base.replace(seed=9),
                  base.replace(seed=1, demand_seed=None)):
        assert _same_demand(scenario_demand(other, zone, data_dir=data_dir), ref)
    # and the demand seed itself does matter, so it is in the key
    assert not _same_demand(
        scenario_demand(base.replace(demand_seed=2), zone, data_dir=data_dir), ref)


def test_cached_inputs_give_the_results_of_loading_them_per_run(
        data_dir: Path, tmp_path: Path) -> None:
    uncached = functools.partial(simulate_into, data_dir=str(data_dir))
    ref = run_sweep(GRID, tmp_path / "ref", run_fn=uncached, executor=SerialExecutor())
    got = run_sweep(GRID, tmp_path / "cached", run_fn=simulator(data_dir),
                    executor=SerialExecutor())
    assert ref.done == got.done == len(GRID)
    assert snapshot(tmp_path / "cached") == snapshot(tmp_path / "ref")


def test_inputs_are_loaded_once_per_sweep_and_never_shared_across_sweeps(
        data_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import microtransit.sim.run as run_module
    import microtransit.zone as zone_module

    loads: list[str] = []
    real_zone, real_demand = zone_module.load_zone, run_module.scenario_demand
    monkeypatch.setattr(zone_module, "load_zone",
                        lambda name, **kw: loads.append("zone") or real_zone(name, **kw))
    monkeypatch.setattr(run_module, "scenario_demand",
                        lambda sc, z, **kw: loads.append("demand") or real_demand(sc, z, **kw))
    inputs = RunInputs()
    root = str(data_dir)
    for token in ("sweep-1", "sweep-2"):
        for sc in GRID:
            demand = inputs.demand(token, sc, inputs.zone(token, sc, root), root)
            assert not demand.t_request.flags.writeable  # a run cannot change the shared copy
    # GRID shares one zone and one day of requests: loaded once per sweep
    assert loads == ["zone", "demand"] * 2
    other = GRID[0].replace(ridership=1)
    inputs.demand("sweep-2", other, inputs.zone("sweep-2", other, root), root)
    assert loads[-1] == "demand"


def test_the_process_cache_keeps_the_most_recently_used() -> None:
    cache: OrderedDict[int, int] = OrderedDict()
    for k in range(10):
        _put(cache, k, k, 4)
        if k == 7:
            _put(cache, 5, 5, 4)  # used again: kept over 6 and 7
    assert list(cache) == [7, 5, 8, 9]


def test_a_history_drawn_once_gives_every_ridership_level_its_own_day(data_dir: Path) -> None:
    # the worker draws a zone's synthetic history once per demand seed and hands a copy to
    # each ridership level: each day is the one scenario_demand draws on its own
    inputs = RunInputs()
    zone = load_zone("belvedere", data_dir=data_dir)
    root = str(data_dir)
    for rid in (1, 2, 3, 1):
        sc = Scenario(zone="belvedere", fleet=3, sfl="II", ridership=rid, demand_seed=0)
        inputs._demands.clear()  # only the history is shared: each day drawn again
        assert _same_demand(inputs.demand("t", sc, zone, root),
                            scenario_demand(sc, zone, data_dir=data_dir))
    assert len(inputs._histories) == 1
    other = Scenario(zone="belvedere", fleet=3, sfl="II", ridership=2, demand_seed=1)
    assert _same_demand(inputs.demand("t", other, zone, root),
                        scenario_demand(other, zone, data_dir=data_dir))
    assert len(inputs._histories) == 2
