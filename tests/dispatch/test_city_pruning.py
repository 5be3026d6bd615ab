"""The city-scale speed-ups are exact: the epoch's ETA table (``ReachTable``) gives the
bounds bit for bit, and the insertion dispatcher's pruning by it (vehicles ranked by bound,
those that cannot beat the best so far or the penalty never tried) chooses exactly what
trying every vehicle chooses, on small fleets checked by brute force."""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from microtransit.config import DispatchParams
from microtransit.dispatch.cg import worth_moving
from microtransit.dispatch.insertion import greedy_insertion
from microtransit.dispatch.places import OVER
from microtransit.dispatch.pricing import (
    InsertionBounds,
    ReachTable,
    cost_bound,
    pools,
    reach_bound,
)
from microtransit.dispatch.routes import Codes, RouteContext, VehicleContext, encode_all
from microtransit.dispatch.types import VehicleState, Visit

from .helpers import grid_times, make_requests
from .test_routes import WEIGHTS, route_cases, weighted

T3 = grid_times(3, 3)


@st.composite
def fleets(draw):  # type: ignore[no-untyped-def]
    """A few vehicles on the 3 x 3 grid, some with an assigned (movable) request, some
    with one on board, some mid-leg; and a few pending requests, all already revealed."""
    w = draw(st.sampled_from(WEIGHTS))
    params = weighted(w, capacity=draw(st.integers(2, 4)),
                      ride_slack_s=draw(st.sampled_from([100.0, 600.0])))
    trips: list[tuple[int, int, int, float]] = []
    specs = []
    for _ in range(draw(st.integers(1, 5))):
        origin = draw(st.integers(0, 8))
        mid_leg = draw(st.booleans())
        t_ready = draw(st.sampled_from([100.0, 140.0, 220.0]))
        onboard, plan, movable = [], [], []
        if draw(st.booleans()):  # one on board
            a, b = draw(st.integers(0, 8)), draw(st.integers(0, 8))
            n = len(trips)
            trips.append((a, b if b != a else (a + 1) % 9, 1, 0.0))
            onboard.append((n, 60.0))
            plan.append(Visit(n, False))
        if draw(st.booleans()):  # one assigned, not yet picked up
            a, b = draw(st.integers(0, 8)), draw(st.integers(0, 8))
            n = len(trips)
            trips.append((a, b if b != a else (a + 1) % 9, 1, 50.0))
            plan = [Visit(n, True), *plan, Visit(n, False)]
            movable.append(n)
        specs.append((origin, mid_leg, t_ready, tuple(onboard), tuple(plan), tuple(movable)))
    pending = []
    for _ in range(draw(st.integers(1, 4))):
        a, b = draw(st.integers(0, 8)), draw(st.integers(0, 8))
        pending.append(len(trips))
        trips.append((a, b if b != a else (a + 1) % 9, draw(st.integers(1, 2)),
                      draw(st.sampled_from([0.0, 80.0]))))
    seed = draw(st.integers(0, 1000))
    rng = np.random.default_rng(seed)
    vehicles = []
    for vid, (origin, mid_leg, t_ready, onboard, plan, movable) in enumerate(specs):
        # a mid-leg position: between the origin and a neighbour, so the grid's times from
        # there obey the triangle inequality as the simulator's do
        otimes = None
        if mid_leg:
            frac = float(rng.uniform(0.1, 0.9))
            otimes = T3[origin] + frac * 40.0
        vehicles.append(VehicleState(vid, -1 if mid_leg else origin, t_ready, onboard=onboard,
                                     plan=plan, origin_times=otimes, movable=movable))
    req = make_requests(T3, trips, params)
    return params, req, vehicles, pending


def _contexts(case) -> list[VehicleContext]:  # type: ignore[no-untyped-def]
    params, req, vehicles, _pending = case
    ctx = RouteContext(req, T3, params, vehicles)
    return [ctx.vehicle(v) for v in vehicles]


def _cheapest_everywhere(vcs, plans, costs, n, skip=-1, only=None):  # type: ignore[no-untyped-def]
    """Brute force: every vehicle's cheapest insertion (of those in ``only``, if given), no
    bound, no cutoff."""
    best = None
    for k, vc in enumerate(vcs):
        if k == skip or costs[k] is None or (only is not None and k not in only):
            continue
        ins = vc.insertions(plans[k], n)
        if ins:
            cand = (ins[0][0] - costs[k], k, ins[0][1], ins[0][2])
            if best is None or cand < best:
                best = cand
    return best


def _insert(codes: Codes, n: int, i: int, j: int) -> Codes:
    return (*codes[:i], 2 * n, *codes[i:j], 2 * n + 1, *codes[j:])


def _brute_greedy(vcs, pend, penalties, movable, sooner=False):  # type: ignore[no-untyped-def]
    """greedy_insertion without any pruning: every vehicle tried for every request (with
    ``sooner``, a movable request only on the vehicles that can reach its pickup before
    its current route picks it up)."""
    plans = [vc.keep for vc in vcs]
    costs = [vc.run(vc.keep) for vc in vcs]
    assigned = {}
    treq = vcs[0].ctx.treq
    for n in sorted(pend, key=lambda m: (treq[m], m)):
        best = _cheapest_everywhere(vcs, plans, costs, n)
        if best is None or (penalties is not None and best[0] >= penalties[n]):
            continue
        _, k, i, j = best
        plans[k] = _insert(plans[k], n, i, j)
        costs[k] = vcs[k].run(plans[k])
        assigned[n] = k
    if movable:
        owner = {n: k for k, vc in enumerate(vcs) for n in vc.movable}
        for n in sorted(owner, key=lambda m: (treq[m], m)):
            k = owner[n]
            if costs[k] is None or 2 * n not in plans[k]:
                continue
            rest = tuple(c for c in plans[k] if c >> 1 != n)
            cost_rest = vcs[k].run(rest)
            if cost_rest is None:
                continue
            only = None
            if sooner:
                route = plans[k]
                pick = vcs[k].prefix_states(route)[route.index(2 * n) + 1][1]
                only = {k2 for k2, vc in enumerate(vcs)
                        if reach_bound(vc, n) < pick - treq[n] - 1e-6}
            best = _cheapest_everywhere(vcs, plans, costs, n, skip=k, only=only)
            if best is None or best[0] >= costs[k] - cost_rest - 1e-6:
                continue
            _, k2, i, j = best
            plans[k2] = _insert(plans[k2], n, i, j)
            costs[k2] = vcs[k2].run(plans[k2])
            plans[k], costs[k] = rest, cost_rest
            owner[n] = k2
            assigned[n] = k2
    return plans, costs, assigned


@settings(max_examples=120, deadline=None)
@given(fleets())
def test_reach_table_is_the_bounds_bit_for_bit(case):  # type: ignore[no-untyped-def]
    vcs = _contexts(case)
    table = ReachTable(vcs)
    for n in range(len(case[1])):
        reach, cost = table.reach(n).tolist(), table.cost(n).tolist()
        empty = table.empty_route_costs(n).tolist()
        for k, vc in enumerate(vcs):
            assert reach[k] == reach_bound(vc, n)
            assert cost[k] == cost_bound(vc, n)
            if table.free[k]:  # the closed form is the scan's cheapest insertion, exactly
                ins = vc.insertions((), n)
                assert empty[k] == (ins[0][0] if ins else float("inf"))


@settings(max_examples=120, deadline=None)
@given(fleets())
def test_insertion_bounds_are_the_scans_position_bounds_bit_for_bit(case):  # type: ignore[no-untyped-def]
    """Every vehicle's row of ``InsertionBounds`` is what the scan's ``_pickup_bounds``
    gives for each request the route does not visit, on the current plans and on routes
    lengthened by the greedy insertion (rows rebuilt after ``update``), padded with inf."""
    _params, _req, _vehicles, pending = case
    vcs = _contexts(case)
    table = ReachTable(vcs)
    plans = [vc.keep for vc in vcs]
    bounds = InsertionBounds(vcs, plans, table)
    longer, _costs, _assigned = greedy_insertion(vcs, pending, table=table)
    everyone = np.arange(len(vcs))
    for stage in (plans, longer):
        for k, codes in enumerate(stage):
            bounds.update(k, codes)
        for n in range(len(case[1])):
            rows = bounds.bounds(n, everyone)
            for k, (vc, codes) in enumerate(zip(vcs, stage, strict=True)):
                states = vc.prefix_states(codes)
                feasible = len(states) == len(codes) + 1
                if not feasible or 2 * n in codes or 2 * n + 1 in codes:
                    if not feasible:
                        assert np.isinf(rows[k]).all()
                    continue
                want = vc._pickup_bounds(states, n, codes, vc._tail(codes, states))
                assert rows[k, :len(want)].tolist() == want
                assert np.isinf(rows[k, len(want):]).all()


@settings(max_examples=120, deadline=None)
@given(fleets(), st.booleans())
def test_vehicle_bounds_per_pickup_stop_are_the_scans(case, later):  # type: ignore[no-untyped-def]
    """``vehicle_bounds`` and ``row`` (the part kept per pickup stop, recomputed after
    ``update``) are the scan's position bounds to within float rounding, and a vehicle's
    bound is its row's smallest exactly; asked in an order that reuses and refreshes the
    kept parts. With ``later``, every request is dated after the vehicles are ready, so
    the exact ``bounds`` are used: then bit for bit."""
    params, req, vehicles, pending = case
    if later:
        req = dataclasses.replace(req, t_request=np.asarray(req.t_request) + 1000.0)
    vcs = [RouteContext(req, T3, params, vehicles).vehicle(v) for v in vehicles]
    table = ReachTable(vcs)
    plans = [vc.keep for vc in vcs]
    bounds = InsertionBounds(vcs, plans, table)
    longer, _costs, _assigned = greedy_insertion(vcs, pending, table=table)
    everyone = np.arange(len(vcs))
    for stage in (plans, longer, plans):
        for k, codes in enumerate(stage):
            if k % 2 == 0 or stage is not plans:  # some routes change, some do not
                bounds.update(k, codes)
        for n in [*range(len(req)), *reversed(range(len(req)))]:
            least = bounds.vehicle_bounds(n, everyone)
            for k, (vc, codes) in enumerate(zip(vcs, bounds.plans, strict=True)):
                states = vc.prefix_states(codes)
                feasible = len(states) == len(codes) + 1
                row = bounds.row(n, k, len(codes) + 1)
                assert least[k] == min(row)
                if not feasible:
                    assert np.isinf(row).all()
                    continue
                if 2 * n in codes or 2 * n + 1 in codes:
                    continue
                want = vc._pickup_bounds(states, n, codes, vc._tail(codes, states))
                if later:
                    assert row == want
                    continue
                # +inf where the rider does not fit: exactly where the scan's pickup fails
                fits = [not (state[3] + vc.ctx.pax[n]) & OVER for state in states]
                assert [math.isinf(b) for b in row] == [not f for f in fits]
                assert [b for b, f in zip(row, fits, strict=True) if f] == pytest.approx(
                    [b for b, f in zip(want, fits, strict=True) if f], rel=1e-12, abs=1e-9)


#: 9 stops at random points, seconds = metres at 10 m/s: detours of every size (on the grid
#: many are free), so the bounds are often tight
_XY = np.random.default_rng(7).uniform(0.0, 2000.0, size=(9, 2))
PLANE = np.linalg.norm(_XY[:, None, :] - _XY[None, :, :], axis=2) / 10.0


#: weights whose wait weight is at least the ride weight (the paper's, the service preset's)
WAIT_FIRST = [w for w in WEIGHTS if w[0] >= w[1]] + [(1.25, 1.15, 0.5)]


@pytest.mark.parametrize(("metric", "waits"), [("grid", False), ("plane", False),
                                               ("grid", True), ("plane", True)])
def test_insertion_bounds_hold_on_long_routes(metric: str, waits: bool) -> None:
    """On 1,500 seeded random routes of up to four requests: at each pickup position the
    bound is the scan's own, bit for bit, and at most what every feasible insertion there
    adds (all of them, by brute force), and attained more than 50 times (an overstated
    term would break that inequality somewhere). Under every weighting
    when no pickup waits for its request time; with prebooked pickups that wait, under the
    weights whose wait weight is at least the ride weight (docs/dispatch.md
    "Approximations")."""
    attained = 0
    for drawn in _long_routes(metric, waits, seed=18)[1]:
        *_, codes, k, vc, base = drawn
        row = InsertionBounds([vc], [codes], ReachTable([vc])).bounds(k, np.arange(1))[0]
        states = vc.prefix_states(codes)
        assert row.tolist() == vc._pickup_bounds(states, k, codes, vc._tail(codes, states))
        for c, i, _j in vc.insertions(codes, k):
            assert c - base >= row[i] - 1e-6
            attained += abs(c - base - row[i]) < 1e-6
    assert attained > 50


@settings(max_examples=150, deadline=None)
@given(fleets(), st.booleans(), st.booleans())
def test_pruned_greedy_insertion_is_trying_every_vehicle(case, with_penalty, movable):  # type: ignore[no-untyped-def]
    params, req, _vehicles, pending = case
    penalties = None
    if with_penalty:  # the service rule's g_n at t = 100, so some requests stay pending
        svc = DispatchParams.from_preset("service", wait_weight=params.wait_weight,
                                         ride_weight=params.ride_weight,
                                         drive_weight=params.drive_weight, unserved_s=60.0)
        from microtransit.dispatch.master import penalty

        penalties = {n: penalty(100.0, float(req.t_request[n]), svc,
                                direct_s=float(req.direct_s[n]))[0] for n in pending}
    got = greedy_insertion(_contexts(case), pending, penalties, movable=movable)
    want = _brute_greedy(_contexts(case), pending, penalties, movable)
    assert got == want


@settings(max_examples=100, deadline=None)
@given(fleets(), st.integers(1, 3))
def test_pools_and_movers_from_the_table(case, k):  # type: ignore[no-untyped-def]
    vcs = _contexts(case)
    pending = case[3]
    # pools: each request to the k vehicles of smallest reach bound, ties by position
    want: list[list[int]] = [[] for _ in vcs]
    for n in pending:
        for _lb, pos in sorted((reach_bound(vc, n), pos) for pos, vc in enumerate(vcs))[:k]:
            want[pos].append(n)
    assert pools(vcs, pending, k) == (want if k < len(vcs) else [list(pending)] * len(vcs))
    # worth_moving: the other vehicles whose reach bound beats the planned wait
    movers = worth_moving(_contexts(case))
    for pos, vc in enumerate(vcs):
        states = vc.prefix_states(vc.keep)
        for n in vc.movable:
            wait = -1.0
            for i, c in enumerate(vc.keep[:len(states) - 1]):
                if c == 2 * n:
                    wait = states[i + 1][1] - vc.ctx.treq[n]
            sooner = [k2 for k2, other in enumerate(vcs)
                      if k2 != pos and reach_bound(other, n) < wait - 1e-6]
            assert movers.get(n, []) == sooner


@settings(max_examples=200, deadline=None)
@given(route_cases(), st.integers(0, 8), st.integers(0, 8), st.integers(1, 3),
       st.sampled_from(WEIGHTS), st.sampled_from([0.0, 5.0, 40.0, 150.0]))
def test_cheapest_insertion_skips_only_hopeless_positions(case, a, b, pax, w, margin):  # type: ignore[no-untyped-def]
    """``cheapest_insertion(codes, n, beat)`` is the first of all insertions whenever that
    adds at most ``beat``, whatever the route; otherwise one of them or None; and
    ``cheapest_insertions(codes, n, k)`` is exactly the ``k`` first. As for the bound
    itself, no pickup waits for its request time (the simulator's guarantee)."""
    trips, onboard, visits, cap, slack, origin = case
    if a == b:
        b = (a + 1) % 9
    trips = [(p, d, k, min(t, 100.0)) for p, d, k, t in trips]
    params = weighted(w, capacity=cap, ride_slack_s=slack)
    new = len(trips)
    req = make_requests(T3, [*trips, (a, b, pax, 100.0)], params)
    plan = tuple(Visit(n, False) for n, _ in onboard)
    v = VehicleState(0, origin, 100.0, onboard=onboard, plan=plan)
    codes = encode_all(visits)
    full_vc = RouteContext(req, T3, params, [v]).vehicle(v)
    base = full_vc.run(codes)
    full = full_vc.insertions(codes, new) if base is not None else []
    for beat in ([-1.0, 0.0, 1e9] + ([full[0][0] - base + d for d in (-margin, 0.0, margin)]
                                    if full else [])):
        vc = RouteContext(req, T3, params, [v]).vehicle(v)  # a fresh memo
        got = vc.cheapest_insertion(codes, new, beat)
        if full and full[0][0] - base <= beat:
            assert got == full[0]
        else:
            assert got is None or got in full
    for keep in (1, 2, 3, 5):  # pricing's "the keep cheapest positions"
        vc = RouteContext(req, T3, params, [v]).vehicle(v)
        assert vc.cheapest_insertions(codes, new, keep) == full[:keep]


@settings(max_examples=80, deadline=None)
@given(fleets(), st.booleans())
def test_insertion_vehicles_per_request(case, movable):  # type: ignore[no-untyped-def]
    """The heuristic ``insertion_vehicles_per_request``: a limit covering the fleet is the
    exact greedy; a limit of 1 puts each request on the vehicle of smallest cost bound
    (ties by position), or leaves it pending."""
    pending = case[3]
    exact = _brute_greedy(_contexts(case), pending, None, movable)
    vcs = _contexts(case)
    assert greedy_insertion(vcs, pending, movable=movable,
                            vehicles_per_request=len(vcs)) == exact
    vcs = _contexts(case)
    table = ReachTable(vcs)
    first = {n: int(ReachTable.order(table.cost(n))[0]) for n in pending}
    _plans, _costs, assigned = greedy_insertion(vcs, pending, vehicles_per_request=1)
    assert all(assigned[n] == first[n] for n in assigned)


@settings(max_examples=120, deadline=None)
@given(fleets(), st.booleans())
def test_relocate_to_sooner_tries_only_the_vehicles_that_come_sooner(case, with_penalty):  # type: ignore[no-untyped-def]
    """The heuristic ``relocate_to = "sooner"``: the relocate pass is the brute-force greedy
    restricted, per movable request, to the vehicles whose reach bound is below its
    planned wait; the insertion of pending requests is unchanged."""
    _params, req, _vehicles, pending = case
    penalties = None
    if with_penalty:
        from microtransit.dispatch.master import penalty

        svc = DispatchParams.from_preset("service", unserved_s=60.0)
        penalties = {n: penalty(100.0, float(req.t_request[n]), svc,
                                direct_s=float(req.direct_s[n]))[0] for n in pending}
    got = greedy_insertion(_contexts(case), pending, penalties, movable=True,
                           relocate_sooner=True)
    want = _brute_greedy(_contexts(case), pending, penalties, True, sooner=True)
    assert got == want


def test_relocate_to_reaches_both_dispatchers():
    from microtransit.config import Scenario
    from microtransit.sim.run import make_dispatcher

    assert DispatchParams().relocate_to == "any"  # off: the exact greedy
    params = DispatchParams(relocate_to="sooner")
    for name in ("insertion", "cg"):
        d = make_dispatcher(Scenario(dispatcher=name, dispatch=params))  # type: ignore[arg-type]
        assert d.params.relocate_to == "sooner"  # type: ignore[attr-defined]


def test_insertion_vehicles_per_request_reaches_both_dispatchers():
    from microtransit.config import Scenario
    from microtransit.sim.run import make_dispatcher

    params = DispatchParams(insertion_vehicles_per_request=8)
    for name in ("insertion", "cg"):
        d = make_dispatcher(Scenario(dispatcher=name, dispatch=params))  # type: ignore[arg-type]
        assert d.params.insertion_vehicles_per_request == 8  # type: ignore[attr-defined]
    assert DispatchParams().insertion_vehicles_per_request == 0  # off: exact


def _long_routes(metric: str, waits: bool, seed: int):  # type: ignore[no-untyped-def]
    """The long-route tests' matrix and the feasible ones of 1,500 seeded random routes
    (:func:`_random_route`): on the grid or the plane, with pickups that wait for their
    request times or not."""
    T = T3 if metric == "grid" else PLANE
    weights = WAIT_FIRST if waits else WEIGHTS
    times = [0.0, 50.0, 100.0, 300.0, 500.0] if waits else [0.0, 50.0, 100.0]
    rng = random.Random(seed)
    drawn = [_random_route(rng, T, weights, times) for _ in range(1500)]
    return T, [d for d in drawn if d is not None]


def _random_route(rng: random.Random, T, weights, times):  # type: ignore[no-untyped-def]
    """A random feasible route of one to four requests and one request more to insert
    (the last), with its vehicle's context and the route's cost, or None when the route
    drawn is infeasible."""
    k = rng.randint(1, 4)
    trips = []
    for _n in range(k + 1):
        a = rng.randrange(9)
        b = rng.choice([s for s in range(9) if s != a])
        trips.append((a, b, rng.randint(1, 2), float(rng.choice(times))))
    visits = [Visit(n, pickup) for n in range(k) for pickup in (True, False)]
    rng.shuffle(visits)
    for n in range(k):  # each pickup before its drop-off
        at = [i for i, v in enumerate(visits) if v.request == n]
        visits[at[0]], visits[at[1]] = Visit(n, True), Visit(n, False)
    params = weighted(rng.choice(weights), capacity=rng.randint(2, 6),
                      ride_slack_s=rng.choice([100.0, 600.0]))
    req = make_requests(T, trips, params)
    v = VehicleState(0, rng.randrange(9), 100.0)
    codes = encode_all(visits)
    vc = RouteContext(req, T, params, [v]).vehicle(v)
    base = vc.run(codes)
    if base is None:
        return None
    return req, params, v, codes, k, vc, base


@pytest.mark.parametrize(("metric", "waits"), [("grid", False), ("plane", False),
                                               ("grid", True), ("plane", True)])
def test_dropoff_bound_holds_and_is_attained(metric: str, waits: bool) -> None:
    """The drop-off bound of ``_scan_from`` (docs/dispatch.md, "Sixth round: the insertion
    dispatcher"), computed here from its definition by stepping the new route: with the
    pickup at ``i`` and no pickup from ``i`` on waiting, every feasible insertion whose
    drop-off comes at ``j`` or later adds at least it (brute force over all insertions of
    1,500 seeded routes), and some attain it (an overstated term would break the
    inequality somewhere)."""
    T = T3 if metric == "grid" else PLANE
    weights = WAIT_FIRST if waits else WEIGHTS
    times = [0.0, 50.0, 100.0, 300.0, 500.0] if waits else [0.0, 50.0, 100.0]
    rng = random.Random(6)
    checked = attained = 0
    for _ in range(1500):
        drawn = _random_route(rng, T, weights, times)
        if drawn is None:
            continue
        *_, codes, n, vc, base = drawn
        states = vc.prefix_states(codes)
        tail = vc._tail(codes, states)
        everything = vc.insertions(codes, n)
        ww, wr = vc.ctx.ww, vc.ctx.wr
        for i in range(len(codes) + 1):
            st_ = vc.step(states[i], 2 * n)
            if st_ is None or not tail[0][i]:
                continue
            t_pick = st_[1]
            for j in range(i + 1, len(codes) + 1):
                st_ = vc.step(st_, codes[j - 1])
                if st_ is None:
                    break
                late = max(st_[1] - states[j][1], 0.0)
                npick = sum(1 for c in codes[j:] if not c & 1)
                bound = (st_[4] - states[j][4] + wr * (st_[1] - t_pick)
                         + late * ww * npick)
                later = [c - base for c, i2, j2 in everything if i2 == i and j2 >= j]
                for added in later:
                    assert added >= bound - 1e-6
                checked += bool(later)
                attained += any(abs(a - bound) < 1e-6 for a in later)
    assert checked > 300
    assert attained > 20


@pytest.mark.parametrize(("metric", "waits"), [("grid", False), ("plane", True)])
def test_cheapest_insertion_with_the_dropoff_bound_on_long_routes(metric: str,
                                                                   waits: bool) -> None:
    """``cheapest_insertion(codes, n, beat)`` (which stops drop-off positions by the bound
    above) is the first of all insertions whenever that adds at most ``beat``, else None
    or another of them, for beats below, at and above the cheapest, on 1,500 seeded
    routes."""
    T, routes = _long_routes(metric, waits, seed=9)
    for req, params, v, codes, n, full_vc, base in routes:
        full = full_vc.insertions(codes, n)
        if not full:
            continue
        for beat in (full[0][0] - base + d for d in (-30.0, -1e-7, 0.0, 1e-7, 30.0, 1e9)):
            vc = RouteContext(req, T, params, [v]).vehicle(v)  # a fresh memo
            got = vc.cheapest_insertion(codes, n, beat)
            if full[0][0] - base <= beat:
                assert got == full[0]
            else:
                assert got is None or got in full


@pytest.mark.parametrize(("metric", "waits"), [("grid", False), ("plane", True)])
def test_pricing_scans_with_the_dropoff_bound_on_long_routes(metric: str,
                                                             waits: bool) -> None:
    """Pricing's scans stop drop-off positions by the bound above too (docs/dispatch.md
    "Eighth round"). ``cheapest_insertions(codes, n, keep)`` is exactly the first ``keep``
    of all insertions; ``cheapest_insertions_within(codes, n, keep, beat)``, asked with
    beats below, at and above the cheapest few in turn on one memo, holds exactly those
    of the first ``keep`` that add at most the beat (the others only true insertions),
    and equals a fresh memo's answer whenever it scans again (also after pairs that no
    position could meet kept only their least bound), on 1,500 seeded routes."""
    T, routes = _long_routes(metric, waits, seed=11)
    checked = 0
    for req, params, v, codes, n, full_vc, base in routes:
        full = full_vc.insertions(codes, n)
        for keep in (1, 2, 3):
            vc = RouteContext(req, T, params, [v]).vehicle(v)
            assert vc.cheapest_insertions(codes, n, keep) == full[:keep]
        if not full:
            continue
        added = sorted({c - base for c, _i, _j in full[:4]})
        beats = [added[0] - 30.0, added[0] - 1e-7, *added, added[-1] + 30.0, added[0] + 1e-7]
        for keep in (1, 3):
            vc = RouteContext(req, T, params, [v]).vehicle(v)  # one memo for all beats
            largest = -math.inf
            for beat in beats:
                got = vc.cheapest_insertions_within(codes, n, keep, beat)
                want = [x for x in full[:keep] if x[0] - base <= beat]
                assert [x for x in got if x[0] - base <= beat] == want
                assert set(got) <= set(full)
                if beat > largest:  # scanned again: what a fresh memo's scan gives
                    fresh = RouteContext(req, T, params, [v]).vehicle(v)
                    assert got == fresh.cheapest_insertions_within(codes, n, keep, beat)
                    largest = beat
                checked += 1
    assert checked > 2000
