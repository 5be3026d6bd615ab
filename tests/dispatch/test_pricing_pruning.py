"""Pricing's beam search builds only the children that can matter (docs/dispatch.md "City
scale"): it returns exactly what the unpruned search returns, for any duals, beam width,
depth and position limit, on small fleets with riders on board, assigned requests and
mid-leg vehicles (brute force: the search as it was before the pruning, below)."""

from __future__ import annotations

import dataclasses
import math

from hypothesis import given, settings
from hypothesis import strategies as st

from microtransit.config import PricingParams
from microtransit.dispatch.master import Column
from microtransit.dispatch.pricing import (
    CandidateScores,
    _new_columns,
    _search,
    candidates,
    price_vehicle,
)
from microtransit.dispatch.routes import Codes, VehicleContext, encode_all

from .helpers import make_requests
from .test_city_pruning import T3, _contexts, fleets
from .test_routes import WEIGHTS, route_cases, weighted

Child = tuple[float, Codes, float, tuple[int, ...]]


def unpruned_search(vc: VehicleContext, frontier: list[Child], seen: set[Codes],
                    cands: list[int], pi: dict[int, float], mu: float,
                    opts: PricingParams) -> list[Child]:
    """The beam search without any pruning: every child of every frontier route."""
    found: list[Child] = []
    for _ in range(opts.max_insertions):
        children = []
        for _rc, codes, _cost, reqs in frontier:
            for n in cands:
                if n in reqs:
                    continue
                for c2, i, j in vc.insertions(codes, n)[:opts.positions]:
                    new = (*codes[:i], 2 * n, *codes[i:j], 2 * n + 1, *codes[j:])
                    if new in seen:
                        continue
                    seen.add(new)
                    reqs2 = tuple(sorted((*reqs, n)))
                    rc = c2 - sum(pi[m] for m in reqs2) - mu
                    children.append((rc, new, c2, reqs2))
                    if rc < -opts.eps:
                        found.append((rc, new, c2, reqs2))
        if not children:
            break
        children.sort(key=lambda ch: (ch[0], ch[1]))
        frontier = children[:opts.beam_width]
    found.sort(key=lambda f: (f[0], f[1]))
    return found


def _frontier(vc: VehicleContext, pend: frozenset[int], pi: dict[int, float], mu: float,
              ) -> tuple[list[Child], set[Codes]]:
    """Pricing's bases of a vehicle: its plan and its cheapest mandatory orderings."""
    bases = []
    keep = vc.run(vc.keep)
    if keep is not None:
        bases.append((keep, vc.keep))
    bases += vc.orderings(10_000, 3)[0]
    frontier, seen = [], set()
    for cost, codes in bases:
        if codes in seen:
            continue
        seen.add(codes)
        reqs = tuple(sorted(c >> 1 for c in codes if not c & 1 and c >> 1 in pend))
        frontier.append((cost - sum(pi[n] for n in reqs) - mu, codes, cost, reqs))
    return frontier, seen


def _first_new(routes: list[Child], known: set[Codes], k: int) -> list[Child]:
    """Pricing's output: the first ``k`` routes not in the master already."""
    return [r for r in routes if r[1] not in known][:k]


@settings(max_examples=200, deadline=None)
@given(fleets(), st.integers(1, 3), st.integers(1, 4), st.integers(1, 3), st.integers(1, 4),
       st.lists(st.floats(0.0, 900.0), min_size=6, max_size=6), st.floats(-300.0, 300.0),
       st.sampled_from([1e-6, 0.0, 0.5]), st.randoms(use_true_random=False))
def test_pruned_beam_search_is_the_unpruned_one(case, depth, width, positions, ncols,  # type: ignore[no-untyped-def]
                                                duals, mu, eps, rnd):
    """Without ``known``: every negative route of the unpruned search, in its order. With
    ``known`` (some of those routes already in the master): the same first
    ``columns_per_vehicle`` new routes, also when the list is reused after more of them
    entered the master (pricing's memo), or it says to search again."""
    _params, req, _vehicles, pending = case
    pend = frozenset(pending)
    # duals on every request (the movable ones too), some of them zero
    pi = {n: duals[n % len(duals)] * (n % 3 != 2) for n in range(len(req))}
    opts = dataclasses.replace(PricingParams(), max_insertions=depth, beam_width=width,
                               positions=positions, eps=eps, columns_per_vehicle=ncols)
    cands = sorted(pend | {n for vc in _contexts(case) for n in vc.movable})
    for k in range(len(case[2])):
        vc_ref = _contexts(case)[k]
        frontier, seen = _frontier(vc_ref, pend, pi, mu)
        want = unpruned_search(vc_ref, list(frontier), set(seen), cands, pi, mu, opts)
        vc = _contexts(case)[k]  # a fresh memo: the pruned search fills its own
        got, complete_to = _search(vc, list(frontier), set(seen), cands, pi, mu, case[0],
                                   opts)
        assert (got, complete_to) == (want, math.inf)
        known = {r[1] for r in want if rnd.random() < 0.3}
        vc = _contexts(case)[k]
        got, complete_to = _search(vc, list(frontier), set(seen), cands, pi, mu, case[0],
                                   opts, known)
        assert _new_columns(k, got, complete_to, known, ncols) == [
            Column(k, r[1], r[2], r[3]) for r in _first_new(want, known, ncols)]
        more = known | {r[1] for r in want if rnd.random() < 0.5}  # the next round's master
        reused = _new_columns(k, got, complete_to, more, ncols)
        assert reused is None or reused == [
            Column(k, r[1], r[2], r[3]) for r in _first_new(want, more, ncols)]


@settings(max_examples=200, deadline=None)
@given(route_cases(), st.integers(0, 8), st.integers(0, 8), st.integers(1, 5),
       st.sampled_from([-1.0, 0.0, 30.0, 120.0, 400.0, math.inf]))
def test_insertions_within_a_beat(case, a, b, keep, beat):  # type: ignore[no-untyped-def]
    """``cheapest_insertions_within(codes, n, keep, beat)`` holds every one of the ``keep``
    cheapest insertions that adds at most ``beat``, and only true insertions; a second call
    with a smaller beat reuses the scan, with a larger one scans again (from the position
    bounds it kept): then, as on the first call, exactly what a fresh scan returns (also
    when no pickup position can meet the beat, answered without a scan)."""
    from microtransit.dispatch.routes import RouteContext
    from microtransit.dispatch.types import VehicleState, Visit

    trips, onboard, visits, cap, slack, origin = case
    if a == b:
        b = (a + 1) % 9
    trips = [(p, d, k, min(t, 100.0)) for p, d, k, t in trips]
    params = weighted((1.0, 1.0, 0.5), capacity=cap, ride_slack_s=slack)
    new = len(trips)
    req = make_requests(T3, [*trips, (a, b, 1, 100.0)], params)
    v = VehicleState(0, origin, 100.0, onboard=onboard,
                     plan=tuple(Visit(n, False) for n, _ in onboard))
    codes = encode_all(visits)
    ref = RouteContext(req, T3, params, [v]).vehicle(v)
    base = ref.run(codes)
    full = ref.insertions(codes, new) if base is not None else []
    vc = RouteContext(req, T3, params, [v]).vehicle(v)
    largest = -math.inf
    for b2 in (beat, beat - 50.0, beat + 50.0, beat + 10.0, beat + 300.0):
        got = vc.cheapest_insertions_within(codes, new, keep, b2)
        assert set(got) <= set(full)
        want = [x for x in full[:keep] if base is not None and x[0] - base <= b2]
        assert [x for x in got if x in want] == want
        if b2 > largest:  # scanned (again): what a fresh memo's scan gives
            fresh = RouteContext(req, T3, params, [v]).vehicle(v)
            assert got == fresh.cheapest_insertions_within(codes, new, keep, b2)
            largest = b2


def reference_pickup_bounds(vc: VehicleContext, states: list, n: int, codes: Codes,
                            tail: object) -> list[float]:
    """The scan's pickup-position bounds as first written, term by term from the states
    and the tail tables (the per-route rows must give the same floats)."""
    ctx = vc.ctx
    T, orow, stop_of = ctx.T, vc.origin_row, ctx.stop_of
    sp, sd, tr = stop_of[2 * n], stop_of[2 * n + 1], ctx.treq[n]
    ride_lb = ctx.wr * (0.0 if sp == sd else T[sp][sd] + ctx.dwell)
    ww, wd, dwell = ctx.ww, ctx.wd, ctx.dwell
    L = len(codes) if tail is not None else -1
    out = []
    for i, (s_i, a_i, f_i, *_) in enumerate(states):
        h_p = 0.0 if s_i == sp else (T[s_i][sp] if s_i >= 0 else orow[sp])
        t_p = a_i if s_i == sp else f_i + h_p
        t_p = t_p if t_p > tr else tr
        bound = ww * (t_p - tr) + ride_lb
        if i < L and tail is not None:
            s_b = stop_of[codes[i]]
            h_b = 0.0 if s_b == sp else T[sp][s_b]
            detour = h_p + h_b - tail[3][i]  # type: ignore[index]
            if detour > 0.0:
                bound += wd * detour
            if tail[0][i]:  # type: ignore[index]
                delta = (t_p if s_b == sp else t_p + dwell + h_b) - states[i + 1][1]
                if delta > 0.0:
                    bound += delta * tail[2][i]  # type: ignore[index]
        out.append(bound)
    return out


@settings(max_examples=300, deadline=None)
@given(route_cases(), st.integers(0, 8), st.integers(0, 8), st.sampled_from(WEIGHTS),
       st.booleans())
def test_position_bounds_from_route_rows_bit_for_bit(case, a, b, w, mid_leg):  # type: ignore[no-untyped-def]
    """``_pickup_bounds`` read from the route's memoized rows equals the term-by-term
    formula bit for bit, for a new request (with the tail tables) and for a request the
    route already visits (without), from a stop or mid-leg, under every weight triple."""
    from microtransit.dispatch.routes import RouteContext
    from microtransit.dispatch.types import VehicleState, Visit

    trips, onboard, visits, cap, slack, origin = case
    if a == b:
        b = (a + 1) % 9
    params = weighted(w, capacity=cap, ride_slack_s=slack)
    new = len(trips)
    req = make_requests(T3, [*trips, (a, b, 1, 0.0)], params)
    row = [float(t) + 7.0 for t in T3[origin]] if mid_leg else None
    v = VehicleState(0, -1 if mid_leg else origin, 100.0, onboard=onboard,
                     plan=tuple(Visit(n, False) for n, _ in onboard), origin_times=row)
    codes = encode_all(visits)
    vc = RouteContext(req, T3, params, [v]).vehicle(v)
    states = vc.prefix_states(codes)
    if len(states) < len(codes) + 1:
        return
    tail = vc._tail(codes, states)
    for _ in range(2):  # the second time from the memoized rows
        assert vc._pickup_bounds(states, new, codes, tail) == reference_pickup_bounds(
            vc, states, new, codes, tail)
    for n in {c >> 1 for c in codes}:
        assert vc._pickup_bounds(states, n, codes, None) == reference_pickup_bounds(
            vc, states, n, codes, None)


@settings(max_examples=100, deadline=None)
@given(fleets(), st.lists(st.lists(st.floats(-50.0, 900.0), min_size=6, max_size=6),
                          min_size=1, max_size=4),
       st.integers(1, 6), st.sampled_from([1e-6, 0.0, 0.5]))
def test_candidate_scores_kept_across_rounds(case, rounds, k, eps):  # type: ignore[no-untyped-def]
    """A vehicle's :class:`CandidateScores`, kept over several pricing rounds (other duals
    each round), give every round the candidates and the columns that fresh scores give:
    the same requests in the same order, the same routes (also for another route than
    the one the scores were made for)."""
    _params, req, _vehicles, pending = case
    opts = dataclasses.replace(PricingParams(), candidates=k, eps=eps)
    pool = sorted(frozenset(pending) | {n for vc in _contexts(case) for n in vc.movable})
    for pos, (vc, vc_ref) in enumerate(zip(_contexts(case), _contexts(case), strict=True)):
        kept = CandidateScores(vc, vc.keep)
        keep_cost = vc_ref.run(vc_ref.keep)
        bases = [] if keep_cost is None else [(keep_cost, vc.keep)]
        for duals in rounds:
            pi = {n: duals[n % len(duals)] for n in range(len(req))}
            for route in (vc.keep, ()):
                assert candidates(vc, route, pool, pi, k, eps, kept) == candidates(
                    vc_ref, route, pool, pi, k, eps)
            got = price_vehicle(vc, bases, pool, pi, 0.0, case[0], opts, set(), None, None,
                                kept)
            assert got == price_vehicle(vc_ref, bases, pool, pi, 0.0, case[0], opts, set())
            assert all(c.vid == pos for c in got)
