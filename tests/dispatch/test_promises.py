"""Promised latest pickups (``RequestTable.pickup_by``, ``DispatchParams.max_wait_s``) in
route evaluation, the fast evaluator's insertions and orderings, and both dispatchers.

grid_zone(3, 3): 40 s per block, dwell 30 s; stops 0 1 2 / 3 4 5 / 6 7 8.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from microtransit.config import DispatchParams
from microtransit.dispatch import ColumnGenerationDispatcher, InsertionDispatcher
from microtransit.dispatch.pricing import ReachTable
from microtransit.dispatch.routes import RouteContext, decode_all, encode_all, evaluate_route
from microtransit.dispatch.types import RequestTable, VehicleState, Visit

from .helpers import check_insertions_against_reference, dispatch_once, grid_times, make_requests
from .test_routes import TIMES, WEIGHTS, route_cases, weighted

P0, D0, P1, D1 = Visit(0, True), Visit(0, False), Visit(1, True), Visit(1, False)


def promised(req: RequestTable, by: list[float]) -> RequestTable:
    return dataclasses.replace(req, pickup_by=np.asarray(by, dtype=np.float64))


def test_promise_makes_a_late_pickup_infeasible():
    # from stop 0 at t = 100: 0 -> 8 is four blocks, pickup at 260 s
    times = grid_times()
    params = DispatchParams()
    req = make_requests(times, [(8, 0, 1, 0.0)])
    v = VehicleState(0, 0, 100.0)
    assert evaluate_route(v, [P0, D0], promised(req, [260.0]), times, params).feasible
    late = evaluate_route(v, [P0, D0], promised(req, [259.0]), times, params)
    assert not late.feasible
    assert "promise" in late.reason
    # the vehicle's own latest pickup overrides the table's (the engine's allowance)
    allowed = VehicleState(0, 0, 100.0, pickup_by={0: 300.0})
    assert evaluate_route(allowed, [P0, D0], promised(req, [259.0]), times, params).feasible
    for by, ok in ((260.0, True), (259.0, False)):
        ctx = RouteContext(promised(req, [by]), times, params, [v])
        vc = ctx.vehicle(v)
        assert (vc.run(encode_all([P0, D0])) is not None) == ok
        assert bool(vc.insertions((), 0)) == ok
        assert math.isfinite(ReachTable([vc]).empty_route_costs(0)[0]) == ok


def test_promise_of_a_planned_request_rules_out_a_detour():
    # r0 (planned: 0 -> 2, promised by 100 + 80 = 180 s, picked up at 180 s going straight);
    # r1 at stop 6 (two blocks the other way): serving r1 first makes r0's pickup late,
    # so the only insertions put r1's pickup after r0's
    times = grid_times()
    params = DispatchParams()
    req = promised(make_requests(times, [(2, 5, 1, 0.0), (6, 7, 1, 0.0)]), [180.0, math.inf])
    v = VehicleState(0, 0, 100.0, plan=(P0, D0))
    vc = RouteContext(req, times, params, [v]).vehicle(v)
    ins = vc.insertions(encode_all([P0, D0]), 1)
    assert ins
    assert all(i >= 1 for _c, i, _j in ins)
    unpromised = RouteContext(dataclasses.replace(req, pickup_by=None), times, params,
                              [v]).vehicle(v)
    assert any(i == 0 for _c, i, _j in unpromised.insertions(encode_all([P0, D0]), 1))
    found, complete = vc.orderings(10_000)
    assert complete
    assert found
    for _cost, seq in found:  # no ordering picks r0 up late
        ev = evaluate_route(v, decode_all(seq), req, times, params)
        assert ev.feasible


@st.composite
def promise_cases(draw):
    case = draw(route_cases())
    k = len(case[0]) + 1
    by = [draw(st.sampled_from([math.inf, 150.0, 250.0, 400.0, 600.0])) for _ in range(k)]
    return case, by


@settings(max_examples=200, deadline=None)
@given(promise_cases(), st.integers(0, 8), st.integers(0, 8), st.sampled_from(WEIGHTS))
def test_insertions_with_promises_are_exactly_the_feasible_positions(pc, a, b, w):
    (trips, onboard, visits, cap, slack, origin), by = pc
    if a == b:
        b = (a + 1) % 9
    params = weighted(w, capacity=cap, ride_slack_s=slack)
    new = len(trips)
    req = promised(make_requests(TIMES, [*trips, (a, b, 1, 0.0)], params), by)
    plan = tuple(Visit(n, False) for n, _ in onboard)
    v = VehicleState(0, origin, 100.0, onboard=onboard, plan=plan)
    check_insertions_against_reference(v, visits, new, req, TIMES, params)
    # and the fast run agrees with the reference on the base route itself
    vc = RouteContext(req, TIMES, params, [v]).vehicle(v)
    ref = evaluate_route(v, visits, req, TIMES, params)
    assert (vc.run(encode_all(visits)) is not None) == ref.feasible


@settings(max_examples=100, deadline=None)
@given(promise_cases(), st.sampled_from(WEIGHTS))
def test_orderings_with_promises_are_the_feasible_permutations(pc, w):
    (trips, onboard, visits, cap, slack, origin), by = pc
    params = weighted(w, capacity=cap, ride_slack_s=slack)
    req = promised(make_requests(TIMES, trips, params), by[:len(trips)])
    n_on = len(onboard)
    plan = tuple(visits)
    v = VehicleState(0, origin, 100.0, onboard=onboard, plan=plan)
    vc = RouteContext(req, TIMES, params, [v]).vehicle(v)
    found, complete = vc.orderings(100_000)
    assert complete
    from itertools import permutations

    feasible = set()
    for perm in permutations(plan):
        ev = evaluate_route(v, list(perm), req, TIMES, params)
        if ev.feasible:
            feasible.add(encode_all(perm))
    assert {seq for _c, seq in found} == feasible, n_on


@pytest.mark.parametrize("make", [InsertionDispatcher, ColumnGenerationDispatcher])
def test_dispatchers_keep_promises(make):
    # two idle vehicles, at stops 0 and 8, ready at 100 s. r0 at stop 6 is promised by
    # 140 s: both are two blocks (80 s) away, so no plan keeps its promise. r1 at stop 7
    # is promised by 150 s: the vehicle at 8 is one block away (pickup at 140 s), the
    # one at 0 three (220 s)
    times = grid_times()
    params = DispatchParams(penalty_rule="service")
    req = promised(make_requests(times, [(6, 3, 1, 90.0), (7, 4, 1, 90.0)], params),
                   [140.0, 150.0])
    vs = [VehicleState(0, 0, 100.0), VehicleState(1, 8, 100.0)]
    res = dispatch_once(make(params), requests=req, times=times, t_epoch=90.0, vehicles=vs,
                        pending=[0, 1])
    assert res.assigned == {1: 1}
    ev = evaluate_route(vs[1], res.plans[1], req, times, params)
    assert ev.feasible
    assert ev.times[0] == 140.0
