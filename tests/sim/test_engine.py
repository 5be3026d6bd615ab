"""The epoch engine on tiny grids, checked by hand.

``grid_zone(3, 3)``: stops 0..8 on a 3x3 grid, 40 s per block, no congestion; stop
``r * 3 + c``. Epochs are 30 s from 06:00 (21600 s); decisions take effect one epoch later.
"""

from __future__ import annotations

import numpy as np
import pytest

from microtransit.config import Scenario
from microtransit.sim import simulate
from microtransit.zone import grid_zone

T0 = 6 * 3600.0


@pytest.fixture
def zone():
    return grid_zone(3, 3, idle_stops=(0,))


def scenario(**kw):
    base = dict(zone="grid", fleet=1, sfl="II", seed=0)
    base.update(kw)
    return Scenario(**base)


def test_single_request_timeline(zone, demand_of, append_dispatcher, check_sound):
    # Request at 06:10:00 from stop 4 to stop 8. Seen at the first epoch starting after it
    # (06:10:30), applied at 06:11:00; 0 -> 4 is two blocks (80 s): pickup 06:12:20; dwell
    # 30 s; 4 -> 8 two blocks: drop-off at 06:13:30.
    t_req = T0 + 600
    demand = demand_of([(4, 8, t_req)])
    res = simulate(zone, demand, scenario(), dispatcher=append_dispatcher())
    trip = res.trips.iloc[0]
    assert trip.t_assigned == t_req + 60
    assert trip.t_pickup == t_req + 60 + 80
    assert trip.t_dropoff == t_req + 60 + 80 + 30 + 80
    assert res.summary["wait_mean_s"] == 140
    assert res.summary["travel_mean_s"] == 110
    # Legs: to the pickup (empty), to the drop-off (loaded), back to idle stop 0 (relocate).
    legs = res.legs
    assert list(legs.from_stop) == ["s0", "s4", "s8"]
    assert list(legs.to_stop) == ["s4", "s8", "s0"]
    assert list(legs.kind) == ["service", "service", "relocate"]
    assert list(legs.onboard_passengers) == [0, 1, 0]
    assert res.summary["km_total"] == pytest.approx(0.8 + 0.8 + 1.6)
    assert res.summary["empty_km"] == pytest.approx(0.8 + 1.6)
    check_sound(zone, demand, res)


def test_response_delay_only_for_idle_vehicles(zone, demand_of, append_dispatcher):
    # SFL I with a single response time of 100 s: the idle vehicle leaves 100 s late for
    # the first request; a second request given while it is in service adds no delay.
    rows = [(4, 8, T0 + 600), (8, 2, T0 + 650)]
    res = simulate(zone, demand_of(rows), scenario(sfl="I"), dispatcher=append_dispatcher(),
                   response_times=np.array([100.0]))
    first, second = res.trips.iloc[0], res.trips.iloc[1]
    assert first.t_pickup == T0 + 660 + 100 + 80
    # The second request joins the plan while the vehicle drives: no new delay.
    assert second.t_pickup == first.t_dropoff
    # Delays were drawn for the trip assignment and for the relocation home, both idle moments.
    assert res.summary["response_delays"] == 2


def test_human_driver_keeps_next_stop_sav_turns(demand_of, append_dispatcher):
    # A straight street of 9 stops, 40 s (400 m) apart; idle stop 0. r0 at 06:00 goes
    # 0 -> 8: picked up at 06:01:00, the vehicle leaves at 06:01:30 and reaches 8 at
    # 06:06:50. r1 asks at 06:01:40 for 1 -> 2; the plan (pickup first) applies at
    # 06:02:30, when the vehicle is 60 s out, between stops 1 and 2.
    z = grid_zone(1, 9, idle_stops=(0,))
    rows = [(0, 8, T0), (1, 2, T0 + 100)]
    human = simulate(z, demand_of(rows), scenario(sfl="II"),
                     dispatcher=append_dispatcher(front=True))
    sav = simulate(z, demand_of(rows), scenario(sfl="III"),
                   dispatcher=append_dispatcher(front=True))
    # Human: on to stop 8 (drop r0, dwell to 06:07:20), then 7 blocks back: 06:12:00.
    assert human.trips.iloc[1].t_pickup == T0 + 720
    # SAV: on to the next node (stop 2, 20 s), back to stop 1 (40 s): 06:03:30.
    assert sav.trips.iloc[1].t_pickup == T0 + 210
    cut = sav.legs[sav.legs.to_stop == ""]
    assert len(cut) == 1
    assert cut.iloc[0].distance_m == pytest.approx(600.0)
    assert human.legs[human.legs.to_stop == ""].empty


class FlipFlopRebalancer:
    """Sends every idle vehicle to a different idle stop each epoch."""

    def __init__(self) -> None:
        self.calls = 0

    def rebalance(self, *, t_now, idle_stops, moving, parked, t_request, pickup_idle):
        self.calls += 1
        return {v.vid: int(idle_stops[self.calls % len(idle_stops)]) for v in moving}


def test_pending_response_takes_up_changes_without_second_delay(demand_of,
                                                                append_dispatcher):
    # After its drop-off at stop 4 the human driver (SFL I, response 200 s) is told a new
    # idle stop every epoch; only the first instruction starts a response delay, and the
    # vehicle leaves 200 s after it.
    z = grid_zone(3, 3, idle_stops=(0, 8))
    res = simulate(z, demand_of([(1, 4, T0 + 600)]), scenario(sfl="I"),
                   dispatcher=append_dispatcher(), rebalancer=FlipFlopRebalancer(),
                   response_times=np.array([200.0]))
    legs = res.legs
    drop = res.trips.iloc[0].t_dropoff
    leave = legs[legs.t_depart > drop].iloc[0]
    assert leave.from_stop == "s4"
    # the instruction applies at the first epoch boundary after the drop-off (the driver
    # may be told while passengers alight), then 200 s; a second delay would be later
    assert drop + 200 <= leave.t_depart <= drop + 30 + 200
    # one delay for the trip, one for the relocation, none for the changes meanwhile; on
    # its way to an idle stop the unoccupied driver responds to each new instruction again
    # (paper Section 3.2.1), never while a response is pending
    t = res.responses["t"].to_numpy()
    assert len(t) >= 2
    assert (np.diff(t) >= 200.0).all()
