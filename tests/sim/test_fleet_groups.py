"""Fleet groups in whole runs: places per kind, start stops, both dispatchers; by hand.

``grid_zone(3, 3)``: stops 0..8 (``s0``..``s8``) on a 3x3 grid, 40 s per block; epochs of
30 s from 06:00, decisions applied one epoch later (SFL II, the paper's latency).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from microtransit.config import Scenario
from microtransit.errors import InputError
from microtransit.sim import simulate
from microtransit.zone import grid_zone

T0 = 6 * 3600.0


@pytest.fixture
def zone():
    return grid_zone(3, 3, idle_stops=(0,))


def grouped(fleet, **kw):
    data = {"zone": "grid", "sfl": "II", "fleet": fleet,
            "rebalance": {"enabled": False, "park": "anywhere"}}
    data.update(kw)
    return Scenario.from_dict(data)


def wheelchair_day(demand_of, rows, flags):
    return dataclasses.replace(demand_of(rows), wheelchair=np.asarray(flags, dtype=bool))


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_wheelchair_request_goes_to_the_one_vehicle_with_a_place(zone, demand_of, dispatcher):
    # a shuttle parked at s1 (next to the pickup) and a van at s8; r0 needs a wheelchair
    # place: only the van carries it. Seen at 06:10:30, applied 06:11:00; s8 -> s1 is 3
    # blocks (120 s): pickup 06:13:00. r1, the same trip without the wheelchair, takes the
    # shuttle at s1 from 06:11:00 (no travel)
    fleet = [{"type": "shuttle", "count": 1, "start_stop": "s1"},
             {"type": "van", "count": 1, "start_stop": "s8"}]
    sc = grouped(fleet, dispatcher=dispatcher)
    day = wheelchair_day(demand_of, [(1, 2, T0 + 600), (1, 2, T0 + 600)], [True, False])
    res = simulate(zone, day, sc)
    trips = res.trips.set_index("request_id")
    assert trips.loc["r0", "vehicle_id"] == 1
    assert trips.loc["r0", "t_pickup"] == T0 + 660 + 120
    assert trips.loc["r1", "vehicle_id"] == 0
    assert trips.loc["r1", "t_pickup"] == T0 + 660


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_one_wheelchair_place_serves_two_wheelchair_riders_one_after_the_other(
        zone, demand_of, dispatcher):
    # one van (6 seats, 1 wheelchair place) at s0; r0 and r1 both need the place, s0 -> s2
    # (80 s). Without the wheelchair both would ride together (pickups at 06:11:00, one
    # dwell); with it, r1 waits for r0's drop-off at 06:12:50 (+ dwell) and the drive back
    fleet = [{"type": "van", "count": 1, "start_stop": "s0"}]
    rows = [(0, 2, T0 + 600), (0, 2, T0 + 600)]
    together = simulate(zone, demand_of(rows), grouped(fleet, dispatcher=dispatcher))
    assert list(together.trips.t_pickup) == [T0 + 660, T0 + 660]
    res = simulate(zone, wheelchair_day(demand_of, rows, [True, True]),
                   grouped(fleet, dispatcher=dispatcher))
    first, second = sorted(res.trips.t_pickup)
    assert first == T0 + 660
    # r0 dropped at 06:12:50, dwell to 06:13:20, 80 s back to s0: 06:14:40
    assert second == T0 + 660 + 30 + 80 + 30 + 80
    legs = res.legs
    assert legs.onboard_passengers.max() == 1


def test_seats_per_group_beyond_dispatch_capacity(zone, demand_of):
    # a group of 9 fits the minibus (12 seats) though dispatch.capacity is 6
    fleet = [{"type": "minibus", "count": 1, "start_stop": "s0"}]
    res = simulate(zone, demand_of([(0, 2, T0 + 600, 9)]), grouped(fleet))
    assert res.trips.t_pickup.iloc[0] == T0 + 660
    with pytest.raises(InputError, match="request r0 needs 9 seat"):
        simulate(zone, demand_of([(0, 2, T0 + 600, 9)]),
                 grouped([{"type": "van", "count": 2}]))


def test_request_no_vehicle_can_carry_is_refused_before_the_day(zone, demand_of):
    day = wheelchair_day(demand_of, [(0, 2, T0 + 600), (1, 2, T0 + 700)], [False, True])
    with pytest.raises(InputError, match="request r1 needs a wheelchair place"):
        simulate(zone, day, grouped([{"type": "shuttle", "count": 3}]))
    with pytest.raises(InputError, match="request r1 needs a wheelchair place"):
        simulate(zone, day, Scenario(zone="grid", fleet=2, sfl="II"))


def test_groups_of_paper_shuttles_run_as_fleet_n(zone, demand_of):
    # [[fleet]] of plain shuttles is fleet = N, bit for bit
    rows = [(1, 5, T0 + 600), (3, 8, T0 + 640), (7, 2, T0 + 650), (0, 4, T0 + 900)]
    plain = simulate(zone, demand_of(rows), Scenario(zone="grid", fleet=2, sfl="II"))
    groups = simulate(zone, demand_of(rows), Scenario.from_dict(
        {"zone": "grid", "sfl": "II", "fleet": [{"type": "shuttle", "count": 2}]}))
    assert plain.trips.equals(groups.trips)
    assert plain.legs.equals(groups.legs)
