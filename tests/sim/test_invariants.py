"""Invariants of simulated days on random small instances, for every SFL."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from microtransit.config import Scenario
from microtransit.sim import simulate
from microtransit.zone import grid_zone

T0 = 6 * 3600.0


def random_rows(rng: np.random.Generator, n_stops: int, n: int, span_s: float):
    rows = []
    for _ in range(n):
        p, d = rng.choice(n_stops, size=2, replace=False)
        rows.append((int(p), int(d), float(T0 + rng.uniform(0, span_s)), int(rng.integers(1, 5))))
    return rows


@pytest.mark.parametrize("sfl", ["I", "II", "III", "IV"])
@pytest.mark.parametrize("seed", [1, 2])
def test_every_request_served_once_and_audit_holds(sfl, seed, demand_of, append_dispatcher,
                                                   check_sound):
    zone = grid_zone(4, 4, idle_stops=(0, 15))
    rng = np.random.default_rng(seed)
    demand = demand_of(random_rows(rng, zone.n_stops, 25, 3 * 3600))
    sc = Scenario(zone="grid", fleet=3, sfl=sfl, seed=seed, service_end_s=T0 + 3 * 3600)
    delays = np.array([5.0, 18.0, 60.0, 290.0])
    res = simulate(zone, demand, sc, dispatcher=append_dispatcher(front=True),
                   response_times=delays)
    trips = res.trips
    assert trips.t_pickup.notna().all()
    assert trips.t_dropoff.notna().all()
    assert (trips.t_pickup >= trips.t_request).all()
    assert (trips.t_dropoff > trips.t_pickup).all()
    check_sound(zone, demand, res, response_times=delays)
    # idle only at idle stops: every vehicle ends the day parked at one
    last = res.legs.sort_values("t_arrive").groupby("vehicle_id").tail(1)
    idle_ids = {zone.stop_id[s] for s in res.summary["idle_schedule"][-1][1]}
    assert set(last.to_stop) <= idle_ids
    if sfl in ("III", "IV"):
        assert res.summary["response_delays"] == 0
    if sfl == "I":
        assert res.summary["response_delays"] > 0


def test_same_seed_same_tables(demand_of, append_dispatcher):
    zone = grid_zone(4, 4, idle_stops=(0, 15))
    rng = np.random.default_rng(7)
    demand = demand_of(random_rows(rng, zone.n_stops, 20, 2 * 3600))
    sc = Scenario(zone="grid", fleet=2, sfl="I", seed=3, service_end_s=T0 + 2 * 3600)
    delays = np.array([1.0, 20.0, 45.0, 300.0])
    a = simulate(zone, demand, sc, dispatcher=append_dispatcher(), response_times=delays)
    b = simulate(zone, demand, sc, dispatcher=append_dispatcher(), response_times=delays)
    pd.testing.assert_frame_equal(a.trips, b.trips)
    pd.testing.assert_frame_equal(a.legs, b.legs)
    c = simulate(zone, demand, sc.replace(seed=4), dispatcher=append_dispatcher(),
                 response_times=delays)
    assert not a.trips.t_pickup.equals(c.trips.t_pickup)
