"""Route evaluation by hand on grid_zone(3, 3): 40 s per block, dwell 30 s.

Stops: 0 1 2 / 3 4 5 / 6 7 8 (row by row).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from microtransit.config import DispatchParams
from microtransit.dispatch.routes import RouteContext, decode_all, encode_all, evaluate_route
from microtransit.dispatch.types import VehicleState, Visit

from .helpers import check_insertions_against_reference, grid_times, make_requests

P0, D0, P1, D1 = Visit(0, True), Visit(0, False), Visit(1, True), Visit(1, False)


def test_single_trip_schedule(times3, params):
    req = make_requests(times3, [(1, 5, 1, 50.0)])
    ev = evaluate_route(VehicleState(0, 0, 100.0), [P0, D0], req, times3, params)
    # 0 -> 1 is one block: arrive 140 (pickup); dwell to 170; 1 -> 5 two blocks: 250
    assert ev.feasible
    assert ev.times == (140.0, 250.0)
    assert ev.end_s == 280.0
    assert ev.cost == 90.0  # 140 - 50


def test_consecutive_visits_share_one_dwell(times3, params):
    req = make_requests(times3, [(1, 5, 1, 0.0), (1, 2, 1, 0.0)])
    ev = evaluate_route(VehicleState(0, 0, 100.0), [P0, P1, D1, D0], req, times3, params)
    # both pickups at 140, leave 170, stop 2 at 210, leave 240, stop 5 at 280
    assert ev.times == (140.0, 140.0, 210.0, 280.0)
    assert ev.cost == 280.0
    assert ev.end_s == 310.0


def test_visit_at_origin_costs_dwell_not_travel(times3, params):
    req = make_requests(times3, [(0, 4, 1, 0.0)])
    ev = evaluate_route(VehicleState(0, 0, 100.0), [P0, D0], req, times3, params)
    assert ev.times == (100.0, 210.0)  # pickup at once, leave 130, two blocks
    assert ev.cost == 100.0


def test_mid_leg_origin_uses_origin_times(times3, params):
    req = make_requests(times3, [(1, 5, 1, 0.0)])
    otimes = np.full(9, 25.0)
    v = VehicleState(0, -1, 100.0, origin_times=otimes)
    ev = evaluate_route(v, [P0, D0], req, times3, params)
    assert ev.times == (125.0, 235.0)


def test_pickup_waits_for_request_time(times3, params):
    req = make_requests(times3, [(1, 5, 1, 500.0)])
    ev = evaluate_route(VehicleState(0, 0, 100.0), [P0, D0], req, times3, params)
    assert ev.times == (500.0, 610.0)
    assert ev.cost == 0.0


def test_capacity_in_persons(times3):
    params = DispatchParams(capacity=3)
    req = make_requests(times3, [(1, 5, 2, 0.0), (1, 2, 2, 0.0)])
    v = VehicleState(0, 0, 100.0)
    bad = evaluate_route(v, [P0, P1, D1, D0], req, times3, params)
    assert not bad.feasible
    assert "capacity" in bad.reason
    assert bad.max_load == 4
    ok = evaluate_route(v, [P0, D0, P1, D1], req, times3, params)
    assert ok.feasible
    assert ok.max_load == 2


def test_onboard_load_counts(times3):
    params = DispatchParams(capacity=3)
    req = make_requests(times3, [(1, 5, 2, 0.0), (1, 2, 2, 0.0)])
    v = VehicleState(0, 0, 100.0, onboard=((0, 40.0),), plan=(D0,))
    assert not evaluate_route(v, [P1, D1, D0], req, times3, params).feasible
    ev = evaluate_route(v, [D0, P1, D1], req, times3, params)
    # on-board rider's drop-off at 5 (three blocks) at 220: ride 180, no wait counted
    assert ev.feasible
    assert ev.times[0] == 220.0
    # leave 5 at 250, 5 -> 1 two blocks: pickup at 330, the only wait counted
    assert ev.times[1] == 330.0
    assert ev.cost == 330.0


def test_ride_time_limit_and_allowance(times3):
    params = DispatchParams(ride_factor=1.5, ride_slack_s=40.0)
    req = make_requests(times3, [(0, 2, 1, 0.0), (1, 2, 1, 0.0)], params)
    assert list(req.max_ride_s) == [120.0, 80.0]
    v = VehicleState(0, 0, 100.0)
    # P0 at 100, P1 at 170 (stop 1), D0 = D1 at 240 (stop 2): rides 140 > 120 and 70
    bad = evaluate_route(v, [P0, P1, D0, D1], req, times3, params)
    assert bad.times == (100.0, 170.0, 240.0, 240.0)
    assert not bad.feasible
    assert "ride time 140.0 s of request 0" in bad.reason
    ok = evaluate_route(v, [P0, D0, P1, D1], req, times3, params)  # rides 110 and 70
    assert ok.feasible
    assert ok.times == (100.0, 210.0, 280.0, 350.0)
    allowed = VehicleState(0, 0, 100.0, plan=(P0, D0), ride_allow={0: 140.0})
    assert evaluate_route(allowed, [P0, P1, D0, D1], req, times3, params).feasible


def test_precedence_and_mandatory_visits(times3, params):
    req = make_requests(times3, [(1, 5, 1, 0.0), (1, 2, 1, 0.0)])
    v = VehicleState(0, 0, 100.0)
    assert "before its pickup" in evaluate_route(v, [D0, P0], req, times3, params).reason
    assert "not dropped off" in evaluate_route(v, [P0], req, times3, params).reason
    assigned = VehicleState(0, 0, 100.0, plan=(P1, D1))
    assert "missing" in evaluate_route(assigned, [P0, D0], req, times3, params).reason
    onboard = VehicleState(0, 0, 100.0, onboard=((0, 50.0),), plan=(D0,))
    assert "missing" in evaluate_route(onboard, [], req, times3, params).reason
    assert "on-board" in evaluate_route(onboard, [P0, D0], req, times3, params).reason
    assert evaluate_route(v, [], req, times3, params).feasible


# ----- the fast evaluator agrees with the reference one ---------------------------------

TIMES = grid_times(3, 3)

#: route-cost weights (waiting, in-vehicle, driving): the paper's, and others
WEIGHTS = [(1.0, 0.0, 0.0), (1.0, 1.0, 1.0), (0.5, 2.0, 0.3), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)]


def weighted(w: tuple[float, float, float], **kw) -> DispatchParams:
    return DispatchParams(wait_weight=w[0], ride_weight=w[1], drive_weight=w[2], **kw)


@st.composite
def route_cases(draw):
    k = draw(st.integers(1, 4))
    trips = []
    for _ in range(k):
        a = draw(st.integers(0, 8))
        b = draw(st.integers(0, 8).filter(lambda s, a=a: s != a))
        trips.append((a, b, draw(st.integers(1, 3)), draw(st.sampled_from([0.0, 50.0, 400.0]))))
    n_on = draw(st.integers(0, min(1, k - 1)))
    onboard = tuple((n, 60.0) for n in range(n_on))
    visits = [Visit(n, False) for n in range(n_on)]
    for n in range(n_on, k):
        visits += [Visit(n, True), Visit(n, False)]
    visits = draw(st.permutations(visits))
    cap = draw(st.integers(2, 6))
    slack = draw(st.sampled_from([0.0, 100.0, 600.0]))
    origin = draw(st.integers(0, 8))
    return trips, onboard, visits, cap, slack, origin


@settings(max_examples=200, deadline=None)
@given(route_cases(), st.sampled_from(WEIGHTS))
def test_fast_evaluator_matches_reference(case, w):
    trips, onboard, visits, cap, slack, origin = case
    params = weighted(w, capacity=cap, ride_slack_s=slack)
    req = make_requests(TIMES, trips, params)
    plan = tuple(Visit(n, False) for n, _ in onboard)
    v = VehicleState(0, origin, 100.0, onboard=onboard, plan=plan)
    ref = evaluate_route(v, visits, req, TIMES, params)
    vc = RouteContext(req, TIMES, params, [v]).vehicle(v)
    fast = vc.run(encode_all(visits))
    assert (fast is not None) == ref.feasible
    if fast is not None:
        assert fast == pytest.approx(ref.cost)
        # a feasible plan never exceeds the capacity, and rides stay within their limits
        load = sum(int(req.passengers[n]) for n, _ in onboard)
        picked = dict(onboard)
        for vis, t in zip(visits, ref.times, strict=True):
            load += int(req.passengers[vis.request]) * (1 if vis.pickup else -1)
            assert load <= cap
            if vis.pickup:
                picked[vis.request] = t
            else:
                assert t - picked[vis.request] <= req.max_ride_s[vis.request] + 1e-6


@settings(max_examples=150, deadline=None)
@given(route_cases(), st.integers(0, 8), st.integers(0, 8), st.integers(1, 3),
       st.sampled_from(WEIGHTS))
def test_insertions_are_exactly_the_feasible_positions(case, a, b, pax, w):
    trips, onboard, visits, cap, slack, origin = case
    if a == b:
        b = (a + 1) % 9
    params = weighted(w, capacity=cap, ride_slack_s=slack)
    new = len(trips)
    req = make_requests(TIMES, [*trips, (a, b, pax, 0.0)], params)
    plan = tuple(Visit(n, False) for n, _ in onboard)
    v = VehicleState(0, origin, 100.0, onboard=onboard, plan=plan)
    check_insertions_against_reference(v, visits, new, req, TIMES, params)


def test_mandatory_orderings_enumerated(times3, params):
    req = make_requests(times3, [(1, 5, 1, 0.0), (2, 3, 1, 0.0)])
    v = VehicleState(0, 0, 100.0, plan=(P0, D0, P1, D1))
    vc = RouteContext(req, times3, params, [v]).vehicle(v)
    found, complete = vc.orderings(10_000)
    assert complete
    assert len(found) == 6  # 4! / 2^2 precedence-respecting orderings, all feasible here
    costs = [c for c, _ in found]
    assert costs == sorted(costs)
    best = min(evaluate_route(v, decode_all(s), req, times3, params).cost for _, s in found)
    assert found[0][0] == best
