"""The speed-ups of pricing are exact: the reach bound, the shifted-suffix insertions, the
memoized searches and the cached mandatory orderings never change what is found."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from microtransit.config import DispatchParams, PricingParams
from microtransit.dispatch import ColumnGenerationDispatcher
from microtransit.dispatch.master import penalty
from microtransit.dispatch.pricing import (
    candidates,
    cost_bound,
    pools,
    price_vehicle,
    reach_bound,
)
from microtransit.dispatch.routes import RouteContext, encode_all
from microtransit.dispatch.types import DayContext, VehicleState, Visit

from .bruteforce import all_routes
from .helpers import (
    check_insertions_against_reference,
    dispatch_once,
    grid_times,
    make_requests,
)
from .test_routes import WEIGHTS, route_cases, weighted

T3 = grid_times(3, 3)


def _matrix(seed: int) -> np.ndarray:
    """A random matrix that breaks the triangle inequality (and is not symmetric)."""
    rng = np.random.default_rng(seed)
    m = rng.integers(5, 200, size=(9, 9)).astype(np.float64)
    np.fill_diagonal(m, 0.0)
    return m


@settings(max_examples=150, deadline=None)
@given(route_cases(), st.integers(0, 8), st.integers(0, 8), st.integers(1, 3),
       st.integers(0, 50), st.booleans(), st.sampled_from(WEIGHTS))
def test_insertions_exact_on_any_matrix(case, a, b, pax, seed, mid_leg, w):
    """Without the triangle inequality (delta < 0) and with waits for request times, the
    shifted-suffix shortcut still returns exactly the feasible positions and their costs."""
    trips, onboard, visits, cap, slack, origin = case
    if a == b:
        b = (a + 1) % 9
    times = _matrix(seed)
    params = weighted(w, capacity=cap, ride_slack_s=slack)
    new = len(trips)
    req = make_requests(times, [*trips, (a, b, pax, 0.0)], params)
    plan = tuple(Visit(n, False) for n, _ in onboard)
    otimes = np.random.default_rng(seed + 1).uniform(1, 150, 9) if mid_leg else None
    v = VehicleState(0, -1 if mid_leg else origin, 100.0, onboard=onboard, plan=plan,
                     origin_times=otimes)
    check_insertions_against_reference(v, visits, new, req, times, params)


@settings(max_examples=200, deadline=None)
@given(route_cases(), st.integers(0, 8), st.integers(0, 8), st.integers(1, 3),
       st.sampled_from([0.0, 80.0, 300.0]), st.integers(0, 8), st.sampled_from(WEIGHTS))
def test_cost_bound_bounds_every_insertion(case, a, b, pax, t_req, origin, w):
    """Whatever the route and the position, picking up ``n`` adds at least
    ``cost_bound(v, n)`` to the route cost (triangle inequality on the grid); under the
    paper's cost that is ``reach_bound(v, n)``. With in-vehicle weight the bound needs what
    the simulator guarantees: no pickup waits for its request time (every request the
    dispatcher sees has arrived)."""
    trips, onboard, visits, cap, slack, _ = case
    if a == b:
        b = (a + 1) % 9
    if w[1] > 0:
        trips = [(p, d, k, min(t, 100.0)) for p, d, k, t in trips]
        t_req = min(t_req, 100.0)
    params = weighted(w, capacity=cap, ride_slack_s=slack)
    new = len(trips)
    req = make_requests(T3, [*trips, (a, b, pax, t_req)], params)
    plan = tuple(Visit(n, False) for n, _ in onboard)
    v = VehicleState(0, origin, 100.0, onboard=onboard, plan=plan)
    vc = RouteContext(req, T3, params, [v]).vehicle(v)
    codes = encode_all(visits)
    base = vc.run(codes)
    if base is None:
        return
    lb = cost_bound(vc, new)
    if w == (1.0, 0.0, 0.0):
        assert lb == reach_bound(vc, new)
    for c, _i, _j in vc.insertions(codes, new):
        assert c - base >= lb - 1e-9


@pytest.mark.parametrize("seed", range(4))
def test_pruning_keeps_every_pair_cheaper_than_the_penalty(seed):
    """Every (vehicle, request) pair with a feasible route serving the request for less
    than its penalty ``g_n`` (with ``pi_n = g_n``, its largest LP value) stays a candidate;
    the pruned pairs exist (the rule does prune) and are never such pairs."""
    rng = np.random.default_rng(seed)
    # delta_s small so that far requests are not worth their wait: pruning has work to do
    params = DispatchParams(delta_s=60.0)
    trips = []
    for _ in range(3):
        a, b = rng.choice(9, size=2, replace=False)
        trips.append((int(a), int(b), 1, float(rng.integers(0, 400))))
    req = make_requests(T3, trips, params)
    t_epoch = 420.0
    pending = list(range(3))
    g = {n: penalty(t_epoch, float(req.t_request[n]), params)[0] for n in pending}
    pruned = 0
    for origin in range(9):
        v = VehicleState(0, origin, t_epoch + 30.0 + 40.0 * int(rng.integers(0, 4)))
        vc = RouteContext(req, T3, params, [v]).vehicle(v)
        # the penalties themselves, then duals anywhere in [0, 500]
        for pi in (g, {n: float(rng.uniform(0.0, 500.0)) for n in pending}):
            pruned += _check_pruning(v, vc, req, pending, pi, params)
    assert pruned > 0


def _check_pruning(v, vc, req, pending, pi, params) -> int:
    """Check the pruning of one vehicle under duals ``pi``; returns how many it pruned."""
    kept = set(candidates(vc, vc.keep, pending, pi, 100, 1e-6))
    routes = all_routes(v, pending, req, T3, params)
    for n in pending:
        cheapest = min((c for c, served, _ in routes if served == (n,)), default=None)
        if cheapest is not None and cheapest < pi[n] - 1e-6:
            assert n in kept, (v.origin_stop, n)
        if n not in kept:  # every route serving n is dominated by the one without it
            for c, served, _ in routes:
                if n in served:
                    rest = tuple(m for m in served if m != n)
                    without = min(c2 for c2, s2, _ in routes if s2 == rest)
                    assert c - pi[n] >= without - 1e-6
    return len(set(pending) - kept)


def test_memo_returns_what_a_new_search_returns():
    """Pricing twice with the same duals: the memoized answer equals a fresh search's,
    once the first answer's columns are known to the master."""
    rng = np.random.default_rng(3)
    params = DispatchParams(pricing=PricingParams(columns_per_vehicle=2))
    trips = [(int(a), int(b), 1, 0.0) for a, b in
             (rng.choice(9, size=2, replace=False) for _ in range(6))]
    req = make_requests(T3, trips, params)
    v = VehicleState(0, 4, 100.0)
    vc = RouteContext(req, T3, params, [v]).vehicle(v)
    pending = list(range(6))
    pi = {n: 400.0 + 10.0 * n for n in pending}
    opts = params.pricing
    memo: dict = {}
    known: set = {()}
    rounds = []
    for _ in range(4):
        fresh = price_vehicle(vc, [(0.0, ())], pending, pi, 0.0, params, opts, set(known))
        cached = price_vehicle(vc, [(0.0, ())], pending, pi, 0.0, params, opts, set(known), memo)
        assert cached == fresh
        rounds.append(fresh)
        known |= {c.codes for c in fresh}
    assert rounds[0]
    assert rounds[1]
    assert rounds[0] != rounds[1]  # the memo served new columns


def test_dispatcher_state_cache_changes_nothing():
    """The orderings cached across epochs give the same answer as a fresh dispatcher."""
    params = DispatchParams()
    trips = [(1, 5, 1, 0.0), (2, 3, 1, 10.0), (7, 0, 2, 20.0), (6, 2, 1, 200.0),
             (3, 8, 1, 250.0)]
    req = make_requests(T3, trips, params)
    vehicles = [VehicleState(0, 0, 300.0, onboard=((0, 120.0),),
                             plan=(Visit(1, True), Visit(0, False), Visit(1, False))),
                VehicleState(1, 8, 300.0, plan=(Visit(2, True), Visit(2, False)))]
    d = ColumnGenerationDispatcher(params)
    d.prepare(DayContext(req, T3, params))  # one day, two epochs: the cache is reused
    first = d.dispatch(t_epoch=270.0, vehicles=vehicles, pending=[3, 4])
    again = d.dispatch(t_epoch=270.0, vehicles=vehicles, pending=[3, 4])
    fresh = dispatch_once(
        ColumnGenerationDispatcher(params),
        t_epoch=270.0, vehicles=vehicles, pending=[3, 4], requests=req, times=T3)
    for res in (again, fresh):
        assert res.plans == first.plans
        assert res.assigned == first.assigned
        assert res.stats.objective == first.stats.objective


def test_vehicles_per_request_pools():
    """Each request goes to its ``k`` nearest vehicles by reach bound; no limit when ``k``
    is None or covers the fleet (the small cases stay exact)."""
    params = DispatchParams()
    req = make_requests(T3, [(0, 8, 1, 0.0), (8, 0, 1, 0.0), (4, 2, 1, 0.0)], params)
    vs = [VehicleState(k, s, 100.0) for k, s in enumerate((0, 8, 5))]
    ctx = RouteContext(req, T3, params, vs)
    vcs = [ctx.vehicle(v) for v in vs]
    pending = [0, 1, 2]
    assert pools(vcs, pending, None) == [pending] * 3
    assert pools(vcs, pending, 3) == [pending] * 3
    # request 0 at stop 0: vehicle 0 is there; request 1 at 8: vehicle 1; request 2 at
    # stop 4: vehicles 0 and 1 are two blocks away, vehicle 2 (stop 5) one block
    assert pools(vcs, pending, 1) == [[0], [1], [2]]
    # k = 2: request 2 is a tie (two blocks) between vehicles 0 and 1: the first wins
    assert pools(vcs, pending, 2) == [[0, 2], [1], [0, 1, 2]]
    with pytest.raises(ValueError, match="vehicles_per_request"):
        PricingParams(vehicles_per_request=-1)
