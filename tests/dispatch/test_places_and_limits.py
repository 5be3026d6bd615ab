"""Places per kind (seats, wheelchair places) and a route end limit (shift end, break) in
route feasibility: hand cases, and the fast evaluator against the reference one."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from microtransit.config import DispatchParams
from microtransit.dispatch.places import OVER, pax_code, start_offset, unpack
from microtransit.dispatch.pricing import ReachTable
from microtransit.dispatch.routes import RouteContext, encode_all, evaluate_route
from microtransit.dispatch.types import VehicleState, Visit

from .helpers import check_insertions_against_reference, grid_times, make_requests

TIMES = grid_times(3, 3)
P = DispatchParams()


def with_wheelchair(req, flags):
    return dataclasses.replace(req, wheelchair=np.asarray(flags, dtype=bool))


def test_packed_places_flag_exactly_the_overloads():
    for seats in range(0, 5):
        for wc in range(0, 3):
            off = start_offset(seats, wc)
            for s in range(0, 7):
                for w in range(0, 4):
                    load = off + s * pax_code(1, False) + w * pax_code(1, True)
                    assert bool(load & OVER) == (s > seats or w > wc)
                    assert unpack(load, off) == (s, w)
    assert pax_code(3, True) == 2 + (1 << 20)  # a wheelchair rider and two companions


def test_wheelchair_rider_needs_a_wheelchair_place():
    req = with_wheelchair(make_requests(TIMES, [(1, 2, 1, 0.0)]), [True])
    route = [Visit(0, True), Visit(0, False)]
    shuttle = VehicleState(0, 0, 100.0, seats=6, wheelchair_places=0)
    van = VehicleState(1, 0, 100.0, seats=6, wheelchair_places=1)
    assert "wheelchairs 1 above 0" in evaluate_route(shuttle, route, req, TIMES, P).reason
    assert evaluate_route(van, route, req, TIMES, P).feasible
    ctx = RouteContext(req, TIMES, P, [shuttle, van])
    assert ctx.vehicle(shuttle).run(encode_all(route)) is None
    assert ctx.vehicle(van).run(encode_all(route)) is not None


def test_two_wheelchairs_cannot_share_one_place_but_seats_do():
    # r0 and r1 both need the one wheelchair place of the van: never on board together;
    # r2 (2 persons, seats only) rides beside either
    req = with_wheelchair(make_requests(TIMES, [(1, 2, 1, 0.0), (1, 2, 1, 0.0),
                                                (1, 2, 2, 0.0)]), [True, True, False])
    van = VehicleState(0, 0, 100.0, seats=2, wheelchair_places=1)
    P0, D0, P1, D1, P2, D2 = (Visit(0, True), Visit(0, False), Visit(1, True),
                              Visit(1, False), Visit(2, True), Visit(2, False))
    assert not evaluate_route(van, [P0, P1, D0, D1], req, TIMES, P).feasible
    assert evaluate_route(van, [P0, D0, P1, D1], req, TIMES, P).feasible
    assert evaluate_route(van, [P0, P2, D0, D2], req, TIMES, P).feasible
    # a wheelchair rider's companion takes a seat: with a pair beside them, 1 + 2 seats
    req3 = with_wheelchair(make_requests(TIMES, [(1, 2, 2, 0.0), (1, 2, 2, 0.0)]), [True, False])
    assert not evaluate_route(van, [P0, P1, D0, D1], req3, TIMES, P).feasible
    assert evaluate_route(dataclasses.replace(van, seats=3), [P0, P1, D0, D1], req3, TIMES,
                          P).feasible


def test_end_limit_counts_the_drive_back():
    # from stop 0 at 100 s: pickup at 1 (40 s: 140), drop-off at 2 (140 + 30 + 40 = 210),
    # free at 240; back to end stop 0 is 80 s: home at 320
    req = make_requests(TIMES, [(1, 2, 1, 0.0)])
    route = [Visit(0, True), Visit(0, False)]
    for end_by, ok in ((320.0, True), (319.0, False)):
        v = VehicleState(0, 0, 100.0, end_by=end_by, end_stop=0)
        ev = evaluate_route(v, route, req, TIMES, P)
        assert ev.feasible == ok, ev.reason
        vc = RouteContext(req, TIMES, P, [v]).vehicle(v)
        assert (vc.run(encode_all(route)) is not None) == ok
        assert bool(vc.insertions((), 0)) == ok
    # no end stop: the route ends where it is, at 240
    v = VehicleState(0, 0, 100.0, end_by=240.0)
    assert evaluate_route(v, route, req, TIMES, P).feasible
    assert not evaluate_route(dataclasses.replace(v, end_by=239.0), route, req, TIMES,
                              P).feasible


# ----- the fast evaluator agrees with the reference one ---------------------------------
@st.composite
def cases(draw):
    k = draw(st.integers(1, 4))
    trips, flags = [], []
    for _ in range(k):
        a = draw(st.integers(0, 8))
        b = draw(st.integers(0, 8).filter(lambda s, a=a: s != a))
        trips.append((a, b, draw(st.integers(1, 3)), draw(st.sampled_from([0.0, 50.0, 400.0]))))
        flags.append(draw(st.booleans()))
    n_on = draw(st.integers(0, min(1, k - 1)))
    onboard = tuple((n, 60.0) for n in range(n_on))
    visits = [Visit(n, False) for n in range(n_on)]
    for n in range(n_on, k):
        visits += [Visit(n, True), Visit(n, False)]
    visits = draw(st.permutations(visits))
    seats = draw(st.integers(0, 6))
    wc = draw(st.integers(0, 2))
    end_by = draw(st.sampled_from([math.inf, 300.0, 600.0, 900.0, 1500.0]))
    end_stop = draw(st.integers(-1, 8))
    origin = draw(st.integers(0, 8))
    return trips, flags, onboard, visits, seats, wc, end_by, end_stop, origin


def build(case, extra=()):
    trips, flags, onboard, visits, seats, wc, end_by, end_stop, origin = case
    req = with_wheelchair(make_requests(TIMES, [*trips, *extra]),
                          [*flags, *(False for _ in extra)])
    plan = tuple(Visit(n, False) for n, _ in onboard)
    v = VehicleState(0, origin, 100.0, onboard=onboard, plan=plan, seats=seats,
                     wheelchair_places=wc, end_by=end_by, end_stop=end_stop)
    return req, v, visits


@settings(max_examples=300, deadline=None)
@given(cases())
def test_fast_run_and_orderings_match_reference(case):
    req, v, visits = build(case)
    ref = evaluate_route(v, visits, req, TIMES, P)
    vc = RouteContext(req, TIMES, P, [v]).vehicle(v)
    fast = vc.run(encode_all(visits))
    assert (fast is not None) == ref.feasible, ref.reason
    if fast is not None:
        assert fast == pytest.approx(ref.cost)
    # the enumerated orderings of the mandatory visits are exactly the feasible ones
    found, complete = vc.orderings(100_000)
    assert complete
    for cost, codes in found:
        ev = evaluate_route(v, [Visit(c >> 1, not c & 1) for c in codes], req, TIMES, P)
        assert ev.feasible, ev.reason
        assert cost == pytest.approx(ev.cost)


@settings(max_examples=200, deadline=None)
@given(cases(), st.integers(0, 8), st.integers(0, 8), st.integers(1, 3))
def test_insertions_match_reference(case, a, b, pax):
    if a == b:
        b = (a + 1) % 9
    req, v, visits = build(case, extra=[(a, b, pax, 0.0)])
    check_insertions_against_reference(v, visits, len(req) - 1, req, TIMES, P)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 6), st.integers(0, 2),
                          st.sampled_from([math.inf, 200.0, 300.0, 400.0]),
                          st.integers(-1, 8), st.integers(0, 8)), min_size=1, max_size=4),
       st.integers(0, 8), st.integers(0, 8), st.integers(1, 3), st.booleans())
def test_empty_route_costs_match_insertions(vehicles, a, b, pax, wheel):
    # the closed form over all free vehicles at once equals each vehicle's own insertion
    if a == b:
        b = (a + 1) % 9
    req = with_wheelchair(make_requests(TIMES, [(a, b, pax, 0.0)]), [wheel])
    states = [VehicleState(k, o, 100.0, seats=s, wheelchair_places=w, end_by=e, end_stop=es)
              for k, (s, w, e, es, o) in enumerate(vehicles)]
    ctx = RouteContext(req, TIMES, P, states)
    vcs = [ctx.vehicle(v) for v in states]
    got = ReachTable(vcs).empty_route_costs(0)
    for k, vc in enumerate(vcs):
        ins = vc.insertions((), 0)
        assert (got[k] if np.isfinite(got[k]) else None) == (ins[0][0] if ins else None)
