"""The audit's fastest paths are shared by every audit of one zone object (a sweep worker
audits hundreds of runs of one zone): a warm cache finds exactly what a cold one does."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from microtransit.audit import audit_run
from microtransit.audit.roads import Roads
from microtransit.config import Scenario
from microtransit.sim.run import scenario_demand, simulate
from microtransit.zone import Zone, load_zone


def test_a_warm_path_cache_finds_what_a_cold_one_finds(data_dir: Path) -> None:
    sc = Scenario(zone="belvedere", fleet=3, sfl="III")
    warm = load_zone("belvedere", data_dir=data_dir)
    demand = scenario_demand(sc, warm, data_dir=data_dir)
    run = simulate(warm, demand, sc, audit=False)

    def audit(zone: Zone, legs: pd.DataFrame) -> list[str]:
        return audit_run(zone, run.trips, legs, scenario=sc, demand=demand,
                         responses=run.responses)

    assert audit(warm, run.legs) == []  # fills the zone's path cache
    bad = run.legs.copy()
    drive = int(np.flatnonzero(bad["distance_m"].to_numpy() > 100)[0])
    bad.loc[drive, "distance_m"] *= 1.5  # a leg longer than any fastest path
    bad.loc[drive + 1 if drive + 1 < len(bad) else drive, "t_arrive"] += 600.0
    found_warm = audit(warm, bad)
    cold = load_zone("belvedere", data_dir=data_dir)  # a new zone object: empty cache
    assert cold is not warm
    found_cold = audit(cold, bad)
    assert found_warm  # the corrupted leg is found
    assert found_warm == found_cold


def test_shared_path_arrays_are_read_only(data_dir: Path) -> None:
    zone = load_zone("belvedere", data_dir=data_dir)
    first = Roads(zone)
    d, lmin = first.from_node(int(first.node[0]))
    second = Roads(zone)
    assert second.from_node(int(second.node[0]))[0] is d  # the same cached array
    with pytest.raises(ValueError, match="read-only"):
        d[0] = 1.0
    assert not lmin.flags.writeable
