"""Prebooked rides, cancellations and no-shows over whole simulated days, by hand.

``grid_zone(1, 9)``: stops 0..8 in a row, 40 s (400 m) apart, idle stop 0; one shuttle
starts there. Epochs are 30 s from 06:00 (T0); the paper preset's plans take effect one
epoch after the decision; dwell 30 s.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from microtransit.config import DispatchParams, EngineParams, Scenario
from microtransit.demand import load_demand
from microtransit.demand.model import Demand
from microtransit.sim import audit_run, simulate
from microtransit.zone import grid_zone, load_zone

T0 = 6 * 3600.0
NAN = math.nan


@pytest.fixture
def street():
    return grid_zone(1, 9, idle_stops=(0,))


def day(rows, *, booked=(), cancel=(), no_show=()):
    """Requests from (pickup, dropoff, t_request) rows, with the rule columns."""
    n = len(rows)
    return Demand("grid", tuple(f"r{k}" for k in range(n)), tuple(f"u{k}" for k in range(n)),
                  np.ones(n, dtype=np.int64), np.array([r[0] for r in rows]),
                  np.array([r[1] for r in rows]), np.array([r[2] for r in rows], dtype=float),
                  ("",) * n, t_booked=np.array(booked or [NAN] * n, dtype=float),
                  t_cancel=np.array(cancel or [NAN] * n, dtype=float),
                  no_show=np.array(no_show or [False] * n, dtype=bool))


def scenario(preset="paper", dispatcher="cg", sfl="II", **dispatch):
    return Scenario(zone="grid", fleet=1, sfl=sfl, seed=0, dispatcher=dispatcher,
                    dispatch=DispatchParams.from_preset(preset, **dispatch),
                    engine=EngineParams.from_preset(preset))


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_prebooked_pickup_not_before_its_request_time(street, dispatcher):
    # r0 booked at 06:00 for 06:20 (2 -> 5): seen at the 06:00:30 epoch, planned from
    # 06:01:00; the shuttle is at stop 2 at 06:02:20 and waits there to 06:20:00; a 30 s
    # dwell, three blocks: at stop 5 at 06:22:30
    demand = day([(2, 5, T0 + 1200)], booked=[T0])
    res = simulate(street, demand, scenario(dispatcher=dispatcher))
    trip = res.trips.iloc[0]
    assert trip.status == "served"
    assert trip.t_assigned == T0 + 60
    assert trip.t_pickup == T0 + 1200
    assert trip.t_dropoff == T0 + 1200 + 30 + 120
    assert trip.t_booked == T0
    first = res.legs.iloc[0]
    assert (first.to_stop, first.t_arrive) == ("s2", T0 + 140)
    assert res.legs.iloc[1].t_depart == T0 + 1230  # it stood at stop 2 until the dwell ended


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_prebooked_rides_get_the_window_promise(street, dispatcher):
    # a promise of 60 s after t_request for the prebooked ride: kept (pickup at 06:20:00)
    demand = day([(2, 5, T0 + 1200)], booked=[T0])
    res = simulate(street, demand, scenario(dispatcher=dispatcher, prebook_window_s=60.0))
    assert res.trips.iloc[0].promised_pickup_by == T0 + 1260
    assert res.trips.iloc[0].t_pickup == T0 + 1200


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_a_cancellation_frees_the_shuttle_for_another_rider(street, dispatcher):
    # SFL III (re-routable); every promise 400 s. r0 (8 -> 7 at 06:00:10) is planned for
    # 06:06:20. r1 asks at 06:01:40 for 1 -> 2: serving it first makes r0 late, after r0
    # it is far too late, so it is rejected -- unless r0 cancels (at 06:01:50, known at
    # the 06:02:00 decision): then the shuttle, past stop 2, turns back for r1 at 06:02:30
    rows = [(8, 7, T0 + 10), (1, 2, T0 + 100)]
    sc = scenario(dispatcher=dispatcher, sfl="III", max_wait_s=400.0)
    kept = simulate(street, day(rows, cancel=[NAN, NAN]), sc)
    assert list(kept.trips.status) == ["served", "rejected"]
    freed = simulate(street, day(rows, cancel=[T0 + 110, NAN]), sc)
    assert list(freed.trips.status) == ["cancelled", "served"]
    r0, r1 = freed.trips.iloc[0], freed.trips.iloc[1]
    assert math.isnan(r0.t_pickup)
    assert r0.t_cancel == T0 + 110
    assert r1.t_assigned == T0 + 150
    assert r1.t_pickup <= r1.promised_pickup_by
    cut = freed.legs.iloc[0]
    assert (cut.to_stop, cut.t_arrive) == ("", T0 + 150)  # turned on the road
    assert freed.summary["cancelled_rate"] == 0.5


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_a_cancelled_rider_is_never_picked_up(street, dispatcher):
    # r0 (2 -> 5 at 06:00:10) cancels at 06:02:00, when the human-driven shuttle (which
    # keeps the stop it drives to) is on its way: it reaches stop 2 at 06:02:20 and leaves
    # without anyone
    demand = day([(2, 5, T0 + 10)], cancel=[T0 + 120])
    res = simulate(street, demand, scenario(dispatcher=dispatcher))
    trip = res.trips.iloc[0]
    assert trip.status == "cancelled"
    assert math.isnan(trip.t_pickup)
    assert (res.legs.onboard_passengers == 0).all()


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_a_no_show_costs_its_wait(street, dispatcher):
    # r0 (2 -> 5 at 06:00:10) does not show up: the shuttle reaches stop 2 at 06:02:20,
    # waits no_show_wait_s = 90 s, then (idle) goes back to idle stop 0 at 06:03:50
    demand = day([(2, 5, T0 + 10)], no_show=[True])
    res = simulate(street, demand, scenario(dispatcher=dispatcher, no_show_wait_s=90.0))
    trip = res.trips.iloc[0]
    assert trip.status == "no_show"
    assert trip.t_no_show == T0 + 140
    assert math.isnan(trip.t_pickup)
    assert math.isnan(trip.t_dropoff)
    back = res.legs.iloc[1]
    assert (back.from_stop, back.to_stop, back.kind) == ("s2", "s0", "relocate")
    assert back.t_depart >= T0 + 140 + 90
    assert res.summary["no_show_rate"] == 1.0


def test_a_vehicle_waiting_for_a_booked_rider_another_one_picks_up_is_not_idling():
    # belvedere 3x, half the requests booked an hour ahead, insertion with re-assignment
    # (service preset): a vehicle early at a booked rider's stop waits there, then the
    # rider moves to another vehicle. The tables do not say who waited for whom, so the
    # idle rule accepts a wait at a booked rider's stop between booking and request time
    # when requests may be re-assigned (this day failed it three times before)
    zone = load_zone("belvedere")
    demand = load_demand(zone, ridership=3)
    n = len(demand)
    chosen = np.random.default_rng(0).permutation(n)[: n // 2]
    t_booked = np.full(n, np.nan)
    t_booked[chosen] = np.maximum(0.0, demand.t_request[chosen] - 3600.0)
    sc = Scenario(zone="belvedere", ridership=3, dispatcher="insertion",
                  dispatch=DispatchParams.from_preset("service"),
                  engine=EngineParams.from_preset("service"))
    res = simulate(zone, dataclasses.replace(demand, t_booked=t_booked), sc)
    assert res.summary["audit"] == "passed"
    assert res.summary["requests_served"] == n


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
@pytest.mark.parametrize("absent", ["no_show", "cancelled"])
def test_a_vehicle_waiting_for_a_prebooked_rider_leaves_after_the_request_time(
        street, dispatcher, absent):
    # Found by the request-rule property (SFL III, insertion): a vehicle that waited at the
    # stop for a prebooked pickup whose rider then did not show up (or cancelled at the
    # request time), with no_show_wait_s = 0, left from when it had arrived, before the
    # no-show. r0 (2 -> 5 at 06:20:00) and r1 (6 -> 7 at 06:21:40), both booked at 06:00:
    # the shuttle is at stop 2 at 06:02:20, waits there to 06:20:00, nobody boards; it
    # leaves then for stop 6 (four blocks, 160 s), picks r1 up at 06:22:40 and drops off
    # at 7 after the dwell and a block (06:23:50)
    demand = day([(2, 5, T0 + 1200), (6, 7, T0 + 1300)], booked=[T0, T0],
                 no_show=[absent == "no_show", False],
                 cancel=[T0 + 1200 if absent == "cancelled" else NAN, NAN])
    res = simulate(street, demand, scenario(dispatcher=dispatcher, no_show_wait_s=0.0))
    r0, r1 = res.trips.iloc[0], res.trips.iloc[1]
    assert (r0.status, r1.status) == (absent, "served")
    assert math.isnan(r0.t_pickup)
    if absent == "no_show":
        assert r0.t_no_show == T0 + 1200
    assert (r1.t_pickup, r1.t_dropoff) == (T0 + 1360, T0 + 1430)
    legs = res.legs[["from_stop", "to_stop", "t_depart", "t_arrive"]]
    assert legs.iloc[0].tolist() == ["s0", "s2", T0 + 60, T0 + 140]
    assert legs.iloc[1].tolist() == ["s2", "s6", T0 + 1200, T0 + 1360]


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_a_driver_whose_rider_cancels_on_the_way_responds_to_new_work(street, dispatcher):
    # SFL I, every response delay 20 s. r0 (8 -> 7 at 06:00:10) is applied at 06:01:00: the
    # driver leaves at 06:01:20 and keeps the stop it drives to (stop 8 at 06:06:40, eight
    # blocks). r0 cancels at 06:01:40 (known at 06:02:00): the driver, still on its way,
    # is unoccupied, so the instructions it gets then take a response delay (docs/design.md
    # §6): idle stop 0 at 06:02:30, r1 (6 -> 5 at 06:02:10) at 06:03:00. It takes r1 up at
    # stop 8: at 6 at 06:08:00, at 5 after the dwell and a block (06:09:10). The audit
    # accepts these draws on a service leg to a rider who cancelled (found by the
    # request-rule property at SFL I).
    demand = day([(8, 7, T0 + 10), (6, 5, T0 + 130)], cancel=[T0 + 100, NAN])
    res = simulate(street, demand, scenario(dispatcher=dispatcher, sfl="I"),
                   response_times=np.array([20.0]))
    assert res.summary["audit"] == "passed"
    r0, r1 = res.trips.iloc[0], res.trips.iloc[1]
    assert (r0.status, r1.status) == ("cancelled", "served")
    assert (r1.t_assigned, r1.t_pickup, r1.t_dropoff) == (T0 + 180, T0 + 480, T0 + 550)
    legs = res.legs[["from_stop", "to_stop", "t_depart", "t_arrive", "kind"]]
    assert legs.iloc[0].tolist() == ["s0", "s8", T0 + 80, T0 + 400, "service"]
    assert legs.iloc[1].tolist() == ["s8", "s6", T0 + 400, T0 + 480, "service"]
    assert res.responses.t.tolist()[:3] == [T0 + 60, T0 + 150, T0 + 180]
    # the same tables with the cancellation after those draws: the audit names them
    trips = res.trips.copy()
    trips.loc[0, "t_cancel"] = T0 + 300
    demand = dataclasses.replace(demand, t_cancel=np.array([T0 + 300, NAN]))
    problems = audit_run(street, trips, res.legs, scenario=res.scenario, demand=demand,
                         responses=res.responses, response_times=np.array([20.0]))
    assert f"vehicle 0 response delay at {T0 + 150:.1f} while driving in service" in problems


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_a_wheelchair_ride_only_the_van_can_carry_and_its_shift(street, dispatcher):
    # A shuttle all day (no wheelchair place) and a van with one, on shift 06:00-06:30,
    # both at stop 0. r0, a wheelchair rider booked at 06:00 for 8 -> 7, promised its
    # pickup within 300 s of its request time. The van must be back at stop 0 one epoch
    # before its shift ends (06:29:30). For 06:20: seen at 06:00:30, applied at 06:01:00,
    # the van is at 8 at 06:06:20, waits, picks up at 06:20:00, drops off at 7 after the
    # dwell and a block (06:21:10) and is home after a dwell and seven blocks (06:26:20).
    # For 06:25 it would be home at 06:31:20, too late, and the shuttle cannot carry r0:
    # rejected at its first decision, with nothing driven.
    fleet = [{"type": "shuttle", "count": 1, "start_stop": "s0"},
             {"type": "van", "count": 1, "shift": [T0, T0 + 1800], "start_stop": "s0"}]
    sc = Scenario.from_dict({"zone": "grid", "sfl": "II", "fleet": fleet,
                             "dispatcher": dispatcher, "dispatch": {"prebook_window_s": 300}})

    def ride(t_request):
        demand = dataclasses.replace(day([(8, 7, t_request)], booked=[T0]),
                                     wheelchair=np.array([True]))
        return simulate(street, demand, sc)

    served = ride(T0 + 1200)
    r0 = served.trips.iloc[0]
    assert (r0.status, r0.vehicle_id) == ("served", 1)
    assert (r0.t_assigned, r0.t_pickup, r0.t_dropoff) == (T0 + 60, T0 + 1200, T0 + 1270)
    assert r0.promised_pickup_by == T0 + 1500
    legs = served.legs[["vehicle_id", "from_stop", "to_stop", "t_depart", "t_arrive"]]
    assert legs.values.tolist() == [[1, "s0", "s8", T0 + 60, T0 + 380],
                                    [1, "s8", "s7", T0 + 1230, T0 + 1270],
                                    [1, "s7", "s0", T0 + 1300, T0 + 1580]]
    refused = ride(T0 + 1500)
    r0 = refused.trips.iloc[0]
    assert (r0.status, r0.vehicle_id) == ("rejected", -1)
    assert math.isnan(r0.t_assigned)
    assert math.isnan(r0.t_pickup)
    assert refused.legs.empty
    assert refused.summary["rejected_rate"] == 1.0


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_a_ride_only_a_van_past_its_shift_could_carry_is_rejected_without_a_promise(
        street, dispatcher):
    # As above, without a promise: the van is the only vehicle with a wheelchair place, and
    # a ride at 06:25 would bring it home after its shift; the shuttle in service all day
    # cannot carry the rider. The request is rejected once even a ride picked up at the
    # decision would end after the van's last route end (06:29:30), not left pending
    # until the day's overtime limit (the refusal counts only vehicles that fit).
    fleet = [{"type": "shuttle", "count": 1, "start_stop": "s0"},
             {"type": "van", "count": 1, "shift": [T0, T0 + 1800], "start_stop": "s0"}]
    sc = Scenario.from_dict({"zone": "grid", "sfl": "II", "fleet": fleet,
                             "dispatcher": dispatcher})
    demand = dataclasses.replace(day([(8, 7, T0 + 1500)], booked=[T0]),
                                 wheelchair=np.array([True]))
    res = simulate(street, demand, sc)
    r0 = res.trips.iloc[0]
    assert (r0.status, r0.vehicle_id) == ("rejected", -1)
    assert math.isnan(r0.t_pickup)
    assert res.summary["rejected_rate"] == 1.0
    assert audit_run(street, res.trips, res.legs, scenario=res.scenario, demand=demand,
                     responses=res.responses) == []
