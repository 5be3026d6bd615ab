"""Pickup promises and rejection (``dispatch.max_wait_s``) over whole simulated days,
checked by hand on a straight street.

``grid_zone(1, 9)``: stops 0..8 in a row, 40 s (400 m) apart, idle stop 0; one shuttle
starts there. Epochs are 30 s from 06:00 (T0).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from microtransit.config import DispatchParams, EngineParams, Scenario
from microtransit.sim import simulate
from microtransit.zone import grid_zone

T0 = 6 * 3600.0
DISPATCHERS = ("cg", "insertion")


@pytest.fixture
def street():
    return grid_zone(1, 9, idle_stops=(0,))


def scenario(preset: str = "paper", dispatcher: str = "cg", sfl: str = "II", **dispatch):
    return Scenario(zone="grid", fleet=1, sfl=sfl, seed=0, dispatcher=dispatcher,
                    dispatch=DispatchParams.from_preset(preset, **dispatch),
                    engine=EngineParams.from_preset(preset))


@pytest.mark.parametrize("dispatcher", DISPATCHERS)
@pytest.mark.parametrize(("preset", "wait"), [("paper", 370.0), ("service", 340.0)])
def test_a_promise_that_forces_a_rejection(street, demand_of, dispatcher, preset, wait):
    # r0 asks at 06:00:10 to go 8 -> 7. Paper preset: decided at the 06:00:30 epoch,
    # applied at 06:01:00, eight blocks (320 s): picked up after 370 s. Service preset (no
    # plan latency): the shuttle leaves at 06:00:30, a 340 s wait.
    demand = demand_of([(8, 7, T0 + 10)])
    kept = simulate(street, demand, scenario(preset, dispatcher, max_wait_s=wait))
    trip = kept.trips.iloc[0]
    assert trip.status == "served"
    assert trip.t_pickup - trip.t_request == wait
    assert trip.promised_pickup_by == T0 + 10 + wait
    refused = simulate(street, demand, scenario(preset, dispatcher, max_wait_s=wait - 1))
    trip = refused.trips.iloc[0]
    assert trip.status == "rejected"
    assert math.isnan(trip.t_pickup)
    assert math.isnan(trip.t_dropoff)
    assert trip.vehicle_id == -1
    assert refused.summary["rejected_rate"] == 1.0
    assert refused.summary["requests_served"] == 0
    # nothing is driven for a rejected request
    assert (refused.legs.kind != "service").all()


@pytest.mark.parametrize("dispatcher", DISPATCHERS)
def test_one_of_two_riders_fits_the_promise(street, demand_of, dispatcher):
    # r0 0 -> 8 and r1 8 -> 0, both at 06:00:10, promised within 380 s. r0 first (picked
    # up at 06:01:00) brings the shuttle to stop 8 at 06:06:50: r1 would wait 400 s; r1
    # first (picked up after 370 s) leaves r0 waiting over 700 s. So one is rejected;
    # the cheaper plan (the paper's cost: waits) serves r0. Without a promise both ride.
    demand = demand_of([(0, 8, T0 + 10), (8, 0, T0 + 10)])
    res = simulate(street, demand, scenario("paper", dispatcher, max_wait_s=380.0))
    assert list(res.trips.status) == ["served", "rejected"]
    assert res.trips.t_pickup.iloc[0] == T0 + 60
    assert res.summary["requests_served"] == 1
    assert res.summary["rejected_rate"] == 0.5
    # KPIs are over served riders only
    assert res.summary["wait_mean_s"] == 50.0
    free = simulate(street, demand, scenario("paper", dispatcher))
    assert list(free.trips.status) == ["served", "served"]
    assert np.isnan(free.trips.promised_pickup_by).all()


@pytest.mark.parametrize("dispatcher", DISPATCHERS)
def test_a_late_driver_response_keeps_the_plan(street, demand_of, dispatcher):
    # SFL I: the driver responds 100 s after being told. r0 (8 -> 7 at 06:00:10, promised
    # within 400 s) is planned for pickup after 370 s and picked up 100 s later than the
    # promise allowed for; the plan stays (a late driver does not unassign a rider)
    demand = demand_of([(8, 7, T0 + 10)])
    res = simulate(street, demand, scenario("paper", dispatcher, sfl="I", max_wait_s=400.0),
                   response_times=np.array([100.0]))
    trip = res.trips.iloc[0]
    assert trip.status == "served"
    assert trip.t_pickup == T0 + 10 + 370 + 100
    assert res.summary["promises_late"] == 1
