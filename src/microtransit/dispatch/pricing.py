"""Pricing: routes with negative reduced cost ``c_r - sum_{n in r} pi_n - mu_v`` per vehicle.

An insertion-based beam search (docs/design.md §5): from each *base* route of the vehicle (its
current plan, its cheapest orderings of the mandatory visits, and its routes used by the
current LP solution) insert candidate pending requests, ranked by dual value and
proximity, one at a time at every feasible (pickup, drop-off) position pair, up to
``max_insertions`` new requests deep, keeping the ``beam_width`` best partial routes per
depth (the limits: :class:`~microtransit.config.PricingParams`, ``[dispatch.pricing]``).
With unbounded options the search enumerates every route reachable by insertions, which
on tiny instances is every feasible route (the tests rely on that).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Mapping, Sequence

import numpy as np

from microtransit.config import DispatchParams, PricingParams
from microtransit.dispatch.master import Column
from microtransit.dispatch.places import OVER
from microtransit.dispatch.routes import RIDE_TOL_S, Codes, Insertions, VehicleContext


def reach_bound(vc: VehicleContext, n: int) -> float:
    """A lower bound on the wait cost of request ``n`` in any route of the vehicle:
    it cannot be picked up before ``t_ready`` plus the direct hop from the origin (the
    triangle inequality), nor before its request time."""
    p = vc.ctx.stop_of[2 * n]
    hop = 0.0 if p == vc.origin else vc.hop(vc.origin, p)
    return max(0.0, vc.t_ready + hop - vc.ctx.treq[n])


def cost_bound(vc: VehicleContext, n: int) -> float:
    """A lower bound on what picking up request ``n`` adds to the cost of any route of the
    vehicle, under the route cost's weights: its wait is at least :func:`reach_bound`, its
    ride at least the dwell plus the direct time (the triangle inequality), and removing
    it from a route delays no one and shortens the drive (so the other terms only grow)."""
    ctx = vc.ctx
    p, d = ctx.stop_of[2 * n], ctx.stop_of[2 * n + 1]
    ride = 0.0 if p == d else ctx.T[p][d] + ctx.dwell
    return ctx.ww * reach_bound(vc, n) + ctx.wr * ride


class ReachTable:
    """The epoch's ETA table: when each vehicle can be at each stop at the earliest.

    ``eta[k, s] = t_ready + hop(origin, s)`` of vehicle ``vcs[k]`` (0 s at its own origin
    stop), built once per epoch in numpy. :meth:`reach` and :meth:`cost` return
    :func:`reach_bound` and :func:`cost_bound` of one request for every vehicle at once,
    bit for bit the same floats (the same operations in the same order), so ranking the
    vehicles by them (:meth:`order`: a stable sort, ties by position) gives what sorting
    ``(bound, position)`` pairs gives.
    """

    def __init__(self, vcs: Sequence[VehicleContext]) -> None:
        self.n = len(vcs)
        if not vcs:
            self.eta = np.zeros((0, 0))
            return
        ctx = vcs[0].ctx
        times = ctx.T_array
        hops = np.empty((len(vcs), times.shape[1]), dtype=np.float64)
        for k, vc in enumerate(vcs):
            if vc.origin >= 0:
                hops[k] = times[vc.origin]
                hops[k, vc.origin] = 0.0
            else:
                hops[k] = vc.origin_row
        t_ready = np.asarray([vc.t_ready for vc in vcs], dtype=np.float64)
        self.hops = hops
        self.eta = t_ready[:, None] + hops
        self._ctx = ctx
        # vehicles that start with nothing to do (no plan, nobody on board): an insertion
        # into their empty route has a closed form (:meth:`empty_route_costs`)
        self.free = np.asarray([not vc.keep and not vc.onboard and not vc.overloaded
                                for vc in vcs], dtype=bool)
        # per vehicle: its packed start load (places.py), and its route end limit
        self.start_load = np.asarray([vc.load0 for vc in vcs], dtype=np.int64)
        self.timed = any(vc.timed for vc in vcs)
        if self.timed:
            self.end_by = np.asarray([vc.end_by for vc in vcs], dtype=np.float64)
            self.end_stop = np.asarray([vc.end_stop for vc in vcs], dtype=np.int64)

    def reach(self, n: int) -> np.ndarray:
        """:func:`reach_bound` of request ``n`` for every vehicle."""
        ctx = self._ctx
        return np.maximum(0.0, self.eta[:, ctx.stop_of[2 * n]] - ctx.treq[n])

    def cost(self, n: int) -> np.ndarray:
        """:func:`cost_bound` of request ``n`` for every vehicle."""
        ctx = self._ctx
        p, d = ctx.stop_of[2 * n], ctx.stop_of[2 * n + 1]
        ride = 0.0 if p == d else ctx.T[p][d] + ctx.dwell
        return ctx.ww * self.reach(n) + ctx.wr * ride

    def empty_route_costs(self, n: int) -> np.ndarray:
        """Per vehicle, the cost of the route ``(pickup n, drop-off n)`` from its start
        state, ``inf`` when infeasible: what ``VehicleContext.insertions((), n)[0][0]``
        returns for a vehicle with nothing on board, computed for all vehicles at once with
        the same float operations in the same order (so bit for bit the same value)."""
        ctx = self._ctx
        p, d = ctx.stop_of[2 * n], ctx.stop_of[2 * n + 1]
        tr = ctx.treq[n]
        fits = ((self.start_load + ctx.pax[n]) & OVER) == 0  # places of every kind
        if not fits.any():
            return np.full(self.n, np.inf)
        hop = self.hops[:, p]
        cost = 0.0 + ctx.wd * hop  # the hop to the pickup (0 at the origin itself)
        arr = self.eta[:, p]
        arr = np.where(tr > arr, tr, arr)  # a pickup never happens before its request
        cost = cost + ctx.ww * (arr - tr)
        if d == p:
            h_d, a_d = 0.0, arr
        else:
            h_d = ctx.T[p][d]
            a_d = (arr + ctx.dwell) + h_d
        ride = a_d - arr
        out = (cost + ctx.wd * h_d) + ctx.wr * ride
        ok = fits & (ride <= ctx.limit[n])
        if self.timed:  # back at the end stop by the end limit (VehicleContext.in_time)
            back = np.where(self.end_stop >= 0,
                            ctx.T_array[d, np.maximum(self.end_stop, 0)], 0.0)
            back = np.where(self.end_stop == d, 0.0, back)
            ok &= (a_d + ctx.dwell) + back <= self.end_by + RIDE_TOL_S
        if ctx.promised:
            ok &= arr <= ctx.latest[n]
        return np.where(ok, out, np.inf)

    @staticmethod
    def order(bounds: np.ndarray) -> np.ndarray:
        """Vehicle positions by increasing bound, ties by position."""
        return np.argsort(bounds, kind="stable")


class InsertionBounds:
    """Per vehicle, a lower bound on what inserting a request into its current route adds:
    the smallest of :meth:`VehicleContext._pickup_bounds
    <microtransit.dispatch.routes.VehicleContext._pickup_bounds>` over the route's pickup
    positions, for every vehicle at once in numpy.

    That scan is the one ``cheapest_insertion`` runs first: it does not look at a pickup
    position whose bound exceeds what the insertion may add, so a vehicle whose bound here
    exceeds it finds nothing, and need not be asked (the greedy insertion's winner is the
    same). Profiled at 10 times the nyc-midtown demand with 1,000 shuttles, asking
    vehicles that find nothing was 41% of the insertion dispatcher's time
    (docs/dispatch.md "Third round"). :meth:`bounds` gives the scan's own floats, the same
    operations in the same order; :meth:`vehicle_bounds` and :meth:`row`, which the greedy
    insertion uses, keep a part of them per pickup stop across requests and rule out the
    positions where the rider does not fit (docs/dispatch.md "Sixth round: the insertion
    dispatcher"). Rows are padded to the longest route; :meth:`update` a vehicle
    whenever its route changes. For a request that the route already visits the scan
    uses a weaker bound: such a vehicle must not be skipped by this one.
    """

    #: the per-position float fields and their padding past a route's end, kept in one
    #: array so that one gather takes a batch of vehicles. They are stored so that the
    #: scan's conditional terms need no masks: the hop into the route's end is +inf (its
    #: detour is then -inf, clipped to 0), the suffix's cost of a second's delay is 0
    #: where a later pickup waits (and at the end), and ``pad`` is +inf past the end
    FIELDS = (("arr", 0.0), ("free", 0.0), ("hop_in", math.inf), ("arr_next", 0.0),
              ("shift", 0.0), ("pad", math.inf))
    #: the per-position int fields: the state's stop, the stop of the visit that follows
    #: (0 at and past the route's end, where the terms above neutralize it), and the
    #: state's packed load (places.py; :meth:`vehicle_bounds` rules out a full vehicle)
    STOPS = (("stop", 0), ("next_stop", 0), ("load", 0))

    def __init__(self, vcs: Sequence[VehicleContext], plans: Sequence[Codes],
                 table: ReachTable) -> None:
        self.vcs = vcs
        self.table = table
        k = len(vcs)
        # field-major (field, vehicle, position): a gather of vehicles is contiguous per field
        self.data = np.zeros((len(self.FIELDS), k, 0))
        self.stops = np.zeros((len(self.STOPS), k, 0), dtype=np.intp)
        self._alloc(max((len(p) for p in plans), default=0) + 1)
        # a vehicle's row is built when it is first asked for (most never are)
        self.plans = list(plans)
        self.stale = np.ones(k, dtype=bool)
        self.length = np.zeros(k, dtype=np.int64)  # positions filled (0: infeasible)
        # per pickup stop, the request-time-free part of the bounds (vehicle_bounds)
        self.version = np.zeros(k, dtype=np.int64)  # bumped whenever a route changes
        self.earliest = min((vc.t_ready for vc in vcs), default=math.inf)
        self._by_stop: dict[tuple[int, int], _StopBounds] = {}
        self._asked: tuple[int, _StopBounds | None, dict[int, np.ndarray]] | None = None

    def _alloc(self, width: int) -> None:
        k, old = len(self.vcs), self.data.shape[2]
        data = np.empty((len(self.FIELDS), k, width))
        for f, (_name, fill) in enumerate(self.FIELDS):
            data[f] = fill
        data[:, :, :old] = self.data
        self.data = data
        stops = np.zeros((len(self.STOPS), k, width), dtype=np.intp)
        stops[:, :, :old] = self.stops
        self.stops = stops

    def update(self, pos: int, codes: Codes) -> None:
        """Take the route ``codes`` of vehicle ``vcs[pos]``."""
        self.plans[pos] = codes
        self.stale[pos] = True
        self.version[pos] += 1

    def _build(self, pos: int) -> None:
        self.stale[pos] = False
        self.length[pos] = 0
        rows = self.vcs[pos].bound_rows(self.plans[pos])
        out, stops = self.data[:, pos], self.stops[:, pos]
        for f, (_name, fill) in enumerate(self.FIELDS):
            out[f] = fill
        stops[:] = 0
        if rows is None:
            return
        stop, arr, free, next_stop, hop_in, nowait, arr_next, shift = rows
        n = len(stop)
        if n > self.data.shape[2]:
            self._alloc(max(n, 2 * self.data.shape[2]))
            out, stops = self.data[:, pos], self.stops[:, pos]
        last = n - 1  # the route's end: no visit follows
        out[0, :n] = arr
        out[1, :n] = free
        out[2, :last] = hop_in[:last]
        out[3, :n] = arr_next
        out[4, :last] = [s if w else 0.0 for s, w in zip(shift[:last], nowait, strict=False)]
        out[5, :n] = 0.0
        stops[0, :n] = stop
        stops[1, :last] = next_stop[:last]
        stops[2, :n] = [state[3] for state in self.vcs[pos].prefix_states(self.plans[pos])[:n]]
        self.length[pos] = n

    def bounds(self, n: int, vehicles: np.ndarray) -> np.ndarray:
        """The position bounds of request ``n`` for the vehicles at positions
        ``vehicles``, one row each (``inf`` past a route's end, and for a route that is
        infeasible): a row's smallest is the vehicle's bound; its first
        ``len(route) + 1`` are what ``_pickup_bounds`` returns, the same floats."""
        for pos in vehicles[self.stale[vehicles]].tolist():
            self._build(pos)
        length = self.length[vehicles]
        width = max(int(length.max()) if len(vehicles) else 1, 1)
        arr, free, hop_in, arr_next, shift, pad = self.data[:, vehicles, :width]
        stop, next_stop = self.stops[:2, vehicles, :width]
        ctx = self.table._ctx
        T = ctx.T_array
        sp, sd, tr = ctx.stop_of[2 * n], ctx.stop_of[2 * n + 1], ctx.treq[n]
        ride_lb = ctx.wr * (0.0 if sp == sd else ctx.T[sp][sd] + ctx.dwell)
        at_p = stop == sp
        h_p = T[stop, sp]
        h_p[:, 0] = self.table.hops[vehicles, sp]  # the first state is the origin
        h_p[at_p] = 0.0
        t_p = np.where(at_p, arr, free + h_p)
        np.maximum(t_p, tr, out=t_p)  # a pickup never happens before its request
        bound = ctx.ww * (t_p - tr) + ride_lb
        # the terms of a pickup before codes[i] (i < L): its detour (adding 0.0 where it
        # is not positive changes nothing), the suffix's delay
        next_at_p = next_stop == sp
        h_b = T[sp, next_stop]
        h_b[next_at_p] = 0.0
        detour = h_p + h_b - hop_in  # -inf at the end: travel times are finite (zone.model)
        bound += ctx.wd * np.maximum(detour, 0.0)
        delta = np.where(next_at_p, t_p, t_p + ctx.dwell + h_b) - arr_next
        bound += np.maximum(delta, 0.0) * shift
        bound += pad
        return bound

    def vehicle_bounds(self, n: int, vehicles: np.ndarray) -> np.ndarray:
        """The bound of request ``n`` for each vehicle at positions ``vehicles`` (the
        smallest of its position bounds, :meth:`row`), inf for an infeasible route.

        When ``n`` was requested no later than every vehicle is ready (every request
        the simulator hands over but prebooked ones), a pickup never waits for it, so
        a bound is a part that depends on the route and the pickup stop alone, less
        ``wait_weight`` times the request time, plus the request's direct ride and a
        dwell: that part is kept per pickup stop and rider's places, and recomputed only
        for the vehicles whose route changed since (:meth:`update`); it is +inf at the
        positions where the rider does not fit (the scan's pickup there is infeasible:
        the same test). A request of a later time takes :meth:`bounds`. Both are the
        scan's own bounds (:meth:`bounds` bit for bit; the kept part to within float
        rounding, some 1e-11 s, well inside the 1e-6 s slack of every comparison with a
        bound), and a vehicle's bound here is the smallest of its :meth:`row` exactly
        (the same operations, which round monotonically).
        """
        ctx = self.table._ctx
        sp, sd, tr = ctx.stop_of[2 * n], ctx.stop_of[2 * n + 1], ctx.treq[n]
        if not tr <= self.earliest:
            rows = self.bounds(n, vehicles)
            self._asked = (n, None, dict(zip(vehicles.tolist(), rows, strict=True)))
            return rows.min(axis=1) if len(vehicles) else np.zeros(0)
        key = (sp, ctx.pax[n])
        cache = self._by_stop.get(key)
        if cache is None:
            cache = self._by_stop[key] = _StopBounds(len(self.vcs), self.data.shape[2])
        need = vehicles[cache.seen[vehicles] != self.version[vehicles]]
        if len(need):
            self._fill(cache, sp, ctx.pax[n], need)
        self._asked = (n, cache, {})
        ride_lb = ctx.wr * (0.0 if sp == sd else ctx.T[sp][sd] + ctx.dwell)
        return (cache.least[vehicles] - ctx.ww * tr) + ride_lb

    def row(self, n: int, pos: int, length: int) -> list[float]:
        """The first ``length`` position bounds of request ``n`` for vehicle ``pos``, as
        the last :meth:`vehicle_bounds` (which asked for ``n`` and that vehicle) found
        them."""
        asked = self._asked
        if asked is None or asked[0] != n:
            raise ValueError(f"row({n}, ...) without vehicle_bounds({n}, ...) first")
        _n, cache, rows = asked
        if cache is None:
            return rows[pos][:length].tolist()
        ctx = self.table._ctx
        sp, sd = ctx.stop_of[2 * n], ctx.stop_of[2 * n + 1]
        ride_lb = ctx.wr * (0.0 if sp == sd else ctx.T[sp][sd] + ctx.dwell)
        return ((cache.part[pos, :length] - ctx.ww * ctx.treq[n])
                + ride_lb).tolist()

    def _fill(self, cache: _StopBounds, sp: int, places: int, vehicles: np.ndarray) -> None:
        """Recompute ``cache``'s part of the bounds at pickup stop ``sp`` for a rider
        taking ``places`` (packed) for ``vehicles``: :meth:`bounds` without the request's
        time and ride (every pickup time is at least the vehicle's ``t_ready``, so never
        raised to the request's), +inf where the rider does not fit."""
        for pos in vehicles[self.stale[vehicles]].tolist():
            self._build(pos)
        width = max(int(self.length[vehicles].max()), 1)
        arr, free, hop_in, arr_next, shift, pad = self.data[:, vehicles, :width]
        stop, next_stop, load = self.stops[:, vehicles, :width]
        ctx = self.table._ctx
        T = ctx.T_array
        at_p = stop == sp
        h_p = T[:, sp][stop]
        h_p[:, 0] = self.table.hops[vehicles, sp]  # the first state is the origin
        h_p[at_p] = 0.0
        t_p = np.where(at_p, arr, free + h_p)
        part = ctx.ww * t_p
        next_at_p = next_stop == sp
        h_b = T[sp][next_stop]
        h_b[next_at_p] = 0.0
        detour = h_p + h_b - hop_in  # -inf at the end, as in bounds()
        part += ctx.wd * np.maximum(detour, 0.0)
        delta = np.where(next_at_p, t_p, t_p + ctx.dwell + h_b) - arr_next
        part += np.maximum(delta, 0.0) * shift
        part += pad
        part[((load + places) & OVER) != 0] = math.inf  # the pickup's own load test
        if width > cache.part.shape[1]:
            cache.widen(max(width, self.data.shape[2]))
        cache.part[vehicles, :width] = part
        cache.part[vehicles, width:] = math.inf
        cache.least[vehicles] = part.min(axis=1)
        cache.seen[vehicles] = self.version[vehicles]


class _StopBounds:
    """One pickup stop's part of :class:`InsertionBounds`' bounds: per vehicle and pickup
    position, the bound less the request's terms (``part``), its smallest (``least``),
    and the route version it was computed for (``seen``; -1: not yet)."""

    def __init__(self, vehicles: int, width: int) -> None:
        self.part = np.full((vehicles, max(width, 1)), math.inf)
        self.least = np.full(vehicles, math.inf)
        self.seen = np.full(vehicles, -1, dtype=np.int64)

    def widen(self, width: int) -> None:
        part = np.full((self.part.shape[0], width), math.inf)
        part[:, :self.part.shape[1]] = self.part
        self.part = part


def pools(vcs: Sequence[VehicleContext], pending: Sequence[int], k: int | None,
          table: ReachTable | None = None) -> list[list[int]]:
    """Per vehicle, the pending requests it may add: each request goes to the ``k``
    vehicles with the smallest :func:`reach_bound` (ties by position); all if ``k`` is
    None or at least the fleet size. ``table``: the epoch's :class:`ReachTable` (built
    here if not given)."""
    if k is None or k >= len(vcs):
        return [list(pending) for _ in vcs]
    table = table if table is not None else ReachTable(vcs)
    out: list[list[int]] = [[] for _ in vcs]
    for n in pending:
        for pos in ReachTable.order(table.reach(n))[:k].tolist():
            out[pos].append(n)
    return out


class CandidateScores:
    """What :func:`candidates` computes of each request for one vehicle and one route that
    does not depend on the duals: its :func:`cost_bound`, and the travel time to its pickup
    from the nearest stop of the route (or the origin). Column generation keeps one per
    vehicle for an epoch, since every pricing round ranks requests for the same route (the
    vehicle's current plan, its first base); each value is computed once, when first asked,
    by the same operations as before, so the ranking is the same."""

    def __init__(self, vc: VehicleContext, route: Codes) -> None:
        self.vc = vc
        self.route = route
        self.bound: dict[int, float] = {}  # request -> cost_bound(vc, request)
        self.near: dict[int, float] = {}  # request -> seconds to its pickup, from the nearest
        self._stops: list[int] | None = None
        # the beam search's scans so far, per route and request: the largest beat asked
        # and what the route's evaluator returned for it (see _search)
        self.scans: dict[Codes, dict[int, tuple[float, Insertions]]] = {}

    def for_route(self, route: Codes) -> CandidateScores:
        """These scores if they are ``route``'s, else new ones for it."""
        if route is self.route or route == self.route:
            return self
        return CandidateScores(self.vc, route)

    def nearest(self, n: int) -> float:
        """Seconds to the pickup of ``n`` from the nearest stop of the route or the origin."""
        vc = self.vc
        T, stop_of = vc.ctx.T, vc.ctx.stop_of
        if self._stops is None:
            self._stops = sorted({stop_of[c] for c in self.route})
        p = stop_of[2 * n]
        near = vc.hop(vc.origin, p)
        for s in self._stops:
            if T[s][p] < near:
                near = T[s][p]
        self.near[n] = near
        return near


def candidates(vc: VehicleContext, route: Codes, pending: Sequence[int], pi: Mapping[int, float],
               k: int, eps: float, scores: CandidateScores | None = None) -> list[int]:
    """Pending requests worth inserting, best first: dual value minus the travel time from
    the nearest stop of the route (or the origin) to the pickup.

    Only requests with ``pi_n > cost_bound + eps`` are kept. Any route that picks up
    ``n`` costs at least :func:`cost_bound` more than the same route without ``n`` (which
    is feasible: removing a request delays no one, by the triangle inequality), so when
    ``pi_n`` does not exceed that bound, the route without ``n`` has a reduced cost at
    least as low: dropping ``n`` loses no negative column (``pi_n <= 0`` is the special
    case of a request the vehicle reaches at once, under the paper's cost). ``scores``:
    the vehicle's :class:`CandidateScores` of ``route`` so far (filled here)."""
    scores = CandidateScores(vc, route) if scores is None else scores.for_route(route)
    bound, near = scores.bound, scores.near
    scored = []
    for n in pending:
        pi_n = pi[n]
        if pi_n <= eps:
            continue
        b = bound.get(n)
        if b is None:
            b = bound[n] = cost_bound(vc, n)
        if pi_n - b <= eps:
            continue
        d = near.get(n)
        if d is None:
            d = scores.nearest(n)
        scored.append((-(pi_n - d), n))
    scored.sort()
    return [n for _, n in scored[:k]]


# the last search of a vehicle: its inputs, the negative routes it found, best first, and
# the reduced cost up to which that list is complete (see _search)
Priced = tuple[float, Codes, float, tuple[int, ...]]  # (reduced cost, codes, cost, requests)
PricingMemo = dict[int, tuple[tuple[object, ...], list[Priced], float]]


def price_vehicle(
    vc: VehicleContext,
    bases: Sequence[tuple[float, Codes]],
    pending: Sequence[int],
    pi: Mapping[int, float],
    mu: float,
    params: DispatchParams,
    opts: PricingParams,
    known: set[Codes],
    memo: PricingMemo | None = None,
    pool: Sequence[int] | None = None,
    scores: CandidateScores | None = None,
) -> list[Column]:
    """Up to ``columns_per_vehicle`` new routes of negative reduced cost, most negative first.

    ``bases`` are feasible routes ``(cost, codes)``; ``known`` the vehicle's routes already
    in the master (skipped). With ``memo`` (one per epoch), a search whose inputs (bases,
    candidates, their duals and ``mu``) equal the vehicle's previous search is not run
    again: its negative routes are reused, minus those now in the master. The result is
    the same as searching again, because ``known`` only filters the output. ``pool``
    (default ``pending``) are the requests this vehicle may add; ``scores``, the vehicle's
    :class:`CandidateScores` of its first base so far (the same answer, sooner).
    """
    route = bases[0][1] if bases else ()
    scores = CandidateScores(vc, route) if scores is None else scores.for_route(route)
    cands = candidates(vc, route, pending if pool is None else pool, pi, opts.candidates,
                       opts.eps, scores)
    if not cands:  # only base routes, and every base is in the master already
        return []
    pend = frozenset(pending)

    def covered(codes: Codes) -> tuple[int, ...]:
        return tuple(sorted(c >> 1 for c in codes if not c & 1 and (c >> 1) in pend))

    frontier = []
    seen: set[Codes] = set()
    for cost, codes in bases:
        if codes in seen:
            continue
        seen.add(codes)
        reqs = covered(codes)
        frontier.append((cost - sum(pi[n] for n in reqs) - mu, codes, cost, reqs))
    key = (mu, tuple(cands), tuple(pi[n] for n in cands), tuple(frontier))
    hit = memo.get(vc.vid) if memo is not None else None
    if hit is not None and hit[0] == key:
        out = _new_columns(vc.vid, hit[1], hit[2], known, opts.columns_per_vehicle)
        if out is not None:
            return out
    negative, complete_to = _search(vc, frontier, seen, cands, pi, mu, params, opts, known,
                                    scores.bound, scores.scans)
    if memo is not None:
        memo[vc.vid] = (key, negative, complete_to)
    out = _new_columns(vc.vid, negative, complete_to, known, opts.columns_per_vehicle)
    assert out is not None  # the search kept enough routes that are not in ``known``
    return out


def _new_columns(vid: int, negative: list[Priced], complete_to: float, known: set[Codes],
                 k: int) -> list[Column] | None:
    """The first ``k`` routes of ``negative`` not in ``known``, as columns; None when the
    list, complete only up to reduced cost ``complete_to``, holds fewer than ``k`` of them
    up to there (and may lack some: search again)."""
    out: list[Column] = []
    for rc, codes, cost, reqs in negative:
        if rc > complete_to:
            return None
        if codes not in known:
            out.append(Column(vid, codes, cost, reqs))
            if len(out) == k:
                return out
    return out if complete_to == math.inf else None


def _search(  # noqa: C901 (pricing's hot loop, inlined on purpose)
        vc: VehicleContext, frontier: list[tuple[float, Codes, float, tuple[int, ...]]],
        seen: set[Codes], cands: list[int], pi: Mapping[int, float], mu: float,
        params: DispatchParams, opts: PricingParams, known: set[Codes] | None = None,
        bounds: Mapping[int, float] | None = None,
        scans: dict[Codes, dict[int, tuple[float, Insertions]]] | None = None,
) -> tuple[list[Priced], float]:
    """The beam search: the routes of reduced cost below ``-eps`` it meets, best first
    (ties by visit sequence), and the reduced cost up to which that list is complete.

    Only the children that can matter are built: before the last depth, the
    ``beam_width`` cheapest (the next frontier); and the routes of reduced cost below
    ``-eps``, all of them without ``known``, else only those that can be among the
    ``columns_per_vehicle`` cheapest not in ``known`` (pricing's output). A child's
    reduced cost is its parent's, plus what the insertion adds, minus ``pi_n``; what an
    insertion adds is at least :func:`cost_bound`, and at each pickup position at least the
    scan's own position bound. So a (route, request) pair whose bound exceeds the cutoff
    (the higher of the beam's and the output's: ``-eps``, or the ``columns_per_vehicle``-th
    cheapest new route so far) by more than float round-off is skipped, and the scan is
    told the most it may add
    (:meth:`~microtransit.dispatch.routes.VehicleContext.cheapest_insertions_within`).
    The list then holds every route of the unpruned search up to the output's final
    cutoff (``inf`` when it never bound), so its first ``columns_per_vehicle`` not in
    ``known`` are the unpruned search's (tests/dispatch/test_pricing_pruning.py).
    ``bounds``: :func:`cost_bound` of the candidates, when the caller has them. ``scans``:
    per route and request, the largest beat the vehicle's evaluator was asked so far in
    the epoch and its answer (filled here): a pair asked again with no larger beat takes
    that answer without the call, which is what the evaluator's own memo returns."""
    found: list[Priced] = []
    keep, width, eps, ncols = opts.positions, opts.beam_width, opts.eps, opts.columns_per_vehicle
    best = _Smallest(ncols)  # reduced costs of the new routes (not in ``known``)
    bound = ({n: cost_bound(vc, n) for n in cands} if bounds is None
             else {n: bounds[n] for n in cands})
    # the candidates with their duals and bounds, looked up once (the same floats)
    scored = [(n, pi[n], bound[n]) for n in cands]
    within = vc.cheapest_insertions_within
    if scans is None:
        scans = {}
    for depth in range(opts.max_insertions):
        last = depth == opts.max_insertions - 1  # then the beam is not needed
        children = []
        top = _Smallest(width)  # reduced costs of this depth's children
        stale = True  # the cutoffs change only when a child is pushed
        cutoff = math.inf
        for rc0, codes, _cost, reqs in frontier:
            asked = scans.get(codes)
            if asked is None:
                asked = scans[codes] = {}
            for n, pi_n, bound_n in scored:
                if n in reqs:
                    continue
                if stale:  # the output's cutoff, then the beam's (none at the last depth)
                    cutoff = best.kth(-eps)
                    if not last:
                        cutoff = max(cutoff, top.kth(math.inf))
                    stale = False
                # what the insertion may add for a child to matter (round-off slack)
                beat = cutoff - rc0 + pi_n + _SLACK
                if bound_n > beat:
                    continue
                # only the keep cheapest positions are used: the others are not scanned
                hit = asked.get(n)
                if hit is not None and hit[0] >= beat:
                    found_n = hit[1]
                else:
                    found_n = within(codes, n, keep, beat)
                    asked[n] = (beat, found_n)
                if not found_n:  # most pairs: then no child, nothing more to compute
                    continue
                p, d = 2 * n, 2 * n + 1
                reqs2 = tuple(sorted((*reqs, n)))
                duals = sum([pi[m] for m in reqs2])  # the same sum, in the same order
                for c2, i, j in found_n:
                    rc = c2 - duals - mu
                    if rc > cutoff + _SLACK:  # it cannot matter either (see above)
                        continue
                    new = (*codes[:i], p, *codes[i:j], d, *codes[j:])
                    if new in seen:
                        continue
                    seen.add(new)
                    child = (rc, new, c2, reqs2)
                    children.append(child)
                    if rc < -eps:
                        found.append(child)
                        if known is not None and new not in known:
                            best.push(rc)
                    top.push(rc)
                    stale = True
        if not children or last:
            break
        children.sort(key=lambda ch: (ch[0], ch[1]))
        frontier = children[:width]
    found.sort(key=lambda f: (f[0], f[1]))
    return found, best.kth(math.inf)


class _Smallest:
    """The ``k`` smallest of the values pushed so far (a max-heap of their negations)."""

    def __init__(self, k: int) -> None:
        self.k = k
        self.heap: list[float] = []

    def push(self, value: float) -> None:
        if len(self.heap) < self.k:
            heapq.heappush(self.heap, -value)
        elif value < -self.heap[0]:
            heapq.heapreplace(self.heap, -value)

    def kth(self, default: float) -> float:
        """The ``k``-th smallest value, ``default`` while fewer than ``k`` were pushed."""
        return -self.heap[0] if len(self.heap) == self.k else default


#: absolute slack on the pruning bounds of :func:`_search`: far above the round-off of
#: costs and duals of up to 1e7 s, far below any difference that matters
_SLACK = 1e-6
