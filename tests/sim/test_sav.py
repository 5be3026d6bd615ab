"""RTDARS-SAV against human drivers with the real dispatchers, SFL IV idle stops, positions."""

from __future__ import annotations

import numpy as np
import pytest

from microtransit.config import Scenario
from microtransit.sim import simulate
from microtransit.zone import grid_zone

T0 = 6 * 3600.0


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_sav_turns_back_for_a_request_behind_it(dispatcher, demand_of):
    # Straight street of 9 stops, 40 s apart, idle stop 0. r0 (0 -> 8) is on board and the
    # vehicle is 60 s out of stop 0 when the plan for r1 (1 -> 2) takes effect at 06:02:30.
    z = grid_zone(1, 9, idle_stops=(0,))
    rows = [(0, 8, T0), (1, 2, T0 + 100)]
    human = simulate(z, demand_of(rows), Scenario(zone="grid", fleet=1, sfl="II",
                                                  dispatcher=dispatcher))
    sav = simulate(z, demand_of(rows), Scenario(zone="grid", fleet=1, sfl="III",
                                                dispatcher=dispatcher))
    # The human driver must reach stop 8 first: drop-off 06:06:50, dwell, 7 blocks back.
    assert human.trips.iloc[1].t_pickup == T0 + 720
    # The SAV reaches the next road node (stop 2) at +20 s and turns back to stop 1 (+40 s).
    assert sav.trips.iloc[1].t_pickup == T0 + 210
    assert (sav.legs.to_stop == "").sum() == 1


def test_sfl_iv_idle_stops_follow_each_shift(demand_of):
    z = grid_zone(4, 4, idle_stops=(0, 15))
    morning = [(5, 0, T0 + 60 * k) for k in range(5)] + [(6, 1, T0 + 400 + 60 * k)
                                                           for k in range(3)]
    afternoon = [(10, 3, 13 * 3600 + 60 * k) for k in range(4)] + [(9, 2, 13 * 3600 + 900)]
    demand = demand_of(morning + afternoon)
    res = simulate(z, demand, Scenario(zone="grid", fleet=2, sfl="IV"))
    schedule = res.summary["idle_schedule"]
    assert [t for t, _ in schedule] == [T0, 13 * 3600]
    assert schedule[0][1] == [5, 6]  # the shift's two most frequent pickup stops
    assert schedule[1][1] == [10, 9]
    # Every vehicle ends the day at one of the afternoon idle stops.
    last = res.legs.sort_values("t_arrive").groupby("vehicle_id").tail(1)
    assert set(last.to_stop) <= {"s10", "s9"}


def test_positions_lie_on_the_polyline():
    z = grid_zone(3, 3)
    leg = z.leg(0, 8)
    for e in np.linspace(0, leg.duration_s, 17):
        p = leg.position(float(e))
        m = p.ahead if p.ahead < len(leg.lat) else len(leg.lat) - 1
        a = max(m - 1, 0)
        # the point is on the segment between points a and m
        lat_ok = min(leg.lat[a], leg.lat[m]) - 1e-12 <= p.lat <= max(leg.lat[a], leg.lat[m]) + 1e-12
        lon_ok = min(leg.lon[a], leg.lon[m]) - 1e-12 <= p.lon <= max(leg.lon[a], leg.lon[m]) + 1e-12
        assert lat_ok
        assert lon_ok
        # grid edges are axis-aligned: one coordinate equals a vertex's
        assert p.lat in (leg.lat[a], leg.lat[m]) or p.lon in (leg.lon[a], leg.lon[m])
    start, end = leg.position(0.0), leg.position(leg.duration_s)
    assert (start.lat, start.lon) == (leg.lat[0], leg.lon[0])
    assert (end.lat, end.lon) == (leg.lat[-1], leg.lon[-1])
    # Re-routing from mid-leg: the new path starts at the position and ends at the stop.
    mid = leg.position(50.0)
    back = z.leg_from(mid, 0)
    assert (back.lat[0], back.lon[0]) == (mid.lat, mid.lon)
    assert back.end_stop == 0
    assert back.duration_s == pytest.approx(z.times_from(mid)[0])
    assert back.distance_m == pytest.approx(z.dists_from(mid)[0])
