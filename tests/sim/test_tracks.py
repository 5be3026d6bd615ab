"""Driven road paths rebuilt from a legs table, cut legs included."""

from __future__ import annotations

import numpy as np
import pytest

from microtransit.config import Scenario
from microtransit.sim import simulate
from microtransit.sim.tracks import driven_paths
from microtransit.zone import grid_zone

T0 = 6 * 3600.0


def test_paths_follow_roads_and_join_up(demand_of):
    z = grid_zone(3, 9, idle_stops=(0,))
    rows = [(0, 8, T0), (1, 2, T0 + 100), (20, 5, T0 + 400), (13, 26, T0 + 900)]
    res = simulate(z, demand_of(rows), Scenario(zone="grid", fleet=2, sfl="III"))
    legs = res.legs
    assert (legs.to_stop == "").any()  # there is a re-route to rebuild
    paths = driven_paths(z, legs)
    assert len(paths) == len(legs)
    for (lat, lon, t), row in zip(paths, legs.itertuples(index=False), strict=True):
        assert (lat[0], lon[0]) == pytest.approx((row.from_lat, row.from_lon))
        assert (lat[-1], lon[-1]) == pytest.approx((row.to_lat, row.to_lon))
        assert t[0] == pytest.approx(row.t_depart)
        assert t[-1] == pytest.approx(row.t_arrive)
        assert np.all(np.diff(t) >= -1e-9)
        # grid roads are axis-aligned: every segment keeps one coordinate
        assert np.all((np.diff(lat) == 0) | (np.diff(lon) == 0))


def test_unknown_stops_fall_back_to_straight_segments(demand_of):
    z = grid_zone(3, 3, idle_stops=(0,))
    res = simulate(z, demand_of([(4, 8, T0 + 60)]), Scenario(zone="grid", fleet=1, sfl="II"))
    legs = res.legs.assign(target_stop="elsewhere")
    (lat, lon, _times), *_ = driven_paths(z, legs)
    assert len(lat) == 2
    assert (lat[-1], lon[-1]) == (legs.iloc[0].to_lat, legs.iloc[0].to_lon)
