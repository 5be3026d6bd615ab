"""Route evaluation: schedule, feasibility and cost ``c_r`` of a vehicle's visit sequence.

The timing rules (the contract with the simulator, docs/design.md §4-§5):

- The route starts at ``origin_stop`` at ``t_ready``; when ``origin_stop == -1`` (a
  re-routable SAV mid-leg) the first hop to stop ``s`` takes ``origin_times[s]``.
- Arriving at a stop starts a dwell of ``dwell_s``; consecutive visits at the same stop
  share that dwell, and every one of them happens at the arrival time (pickup time =
  drop-off time = start of the dwell). A visit at the origin stop itself costs a dwell
  but no travel. The vehicle leaves a stop when its dwell ends.
- A pickup never happens before its request time: if the vehicle is there earlier it
  waits, and the dwell restarts at ``t_request`` (for the simulator's pending requests,
  only a prebooked one: the others arrived before the epoch).
- A promised pickup (``DispatchParams.max_wait_s``) happens no later than its latest
  pickup: ``pickup_by[n]`` of the vehicle if given, else ``RequestTable.pickup_by[n]``.
- Feasible iff the load (persons, starting from the on-board passengers) never exceeds
  the vehicle's places of each kind (seats, wheelchair places: docs/operating-rules.md
  "Places"), each pickup precedes its drop-off, every mandatory visit (the current
  plan: on-board drop-offs, assigned pickups and drop-offs) is present, and every ride
  time (drop-off minus pickup, including on-board requests) is within its limit:
  ``ride_allow[n]`` if given, else ``max_ride_s[n]``; and the route, with the drive to the
  vehicle's ``end_stop``, ends by its ``end_by`` (a shift end or a break's latest start).
- ``c_r`` = ``wait_weight`` x the sum over requests picked up on the route of
  ``pickup time - t_request`` (the paper's cost: weights 1, 0, 0), plus ``ride_weight`` x
  the sum over requests dropped off on the route (on-board ones included) of ``drop-off
  time - pickup time``, plus ``drive_weight`` x the vehicle's driving time (the sum of its
  hops, the first one from a mid-leg origin included; dwells are not driving). Riders'
  times are counted once per request, not per passenger, as the paper counts waits.

Internally a visit is an integer *code*: ``2 n`` is the pickup of request ``n``, ``2 n + 1``
its drop-off; the hot loops work on tuples of codes and plain Python lists, because numpy
scalar arithmetic is an order of magnitude slower in such loops.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from microtransit._types import FloatArray
from microtransit.config import DispatchParams
from microtransit.dispatch.places import FIELD_BITS, OVER, start_offset
from microtransit.dispatch.types import RequestTable, VehicleState, Visit

RIDE_TOL_S = 1e-6  # ride-time limits are checked with this slack against float round-off

Codes = tuple[int, ...]
Insertions = list[tuple[float, int, int]]  # (cost, pickup position, drop-off position)
# (stop, arrival = start of the current dwell, free = end of the dwell, load, cost,
#  pickup times of the requests picked up or on board)
State = tuple[int, float, float, int, float, dict[int, float]]
# per suffix start of a route: no waits, drop-offs picked up before it, delay cost per
# second, the hop into it, the base pickup times of those drop-offs, the delay its
# promised pickups allow, and the wait cost of a second's delay to its pickups (see _tail)
TailTables = tuple[list[bool], list[list[tuple[float, int]]], list[float], list[float],
                   list[float], list[float], list[float]]


#: the tail tables of a route that has none (never read: the scan checks ``tail`` first)
_NO_TAIL: TailTables = ([], [], [], [], [], [], [])


def encode(visit: Visit) -> int:
    """The code of ``visit``: ``2 n`` for the pickup of request ``n``, ``2 n + 1`` for
    its drop-off."""
    return 2 * visit.request + (0 if visit.pickup else 1)


def decode(code: int) -> Visit:
    """The visit of ``code`` (the inverse of :func:`encode`)."""
    return Visit(code >> 1, not (code & 1))


def encode_all(visits: Iterable[Visit]) -> Codes:
    """:func:`encode` of each visit, as a tuple of codes."""
    return tuple(2 * v.request + (0 if v.pickup else 1) for v in visits)


def decode_all(codes: Iterable[int]) -> tuple[Visit, ...]:
    """:func:`decode` of each code, as a tuple of visits."""
    return tuple(Visit(c >> 1, not (c & 1)) for c in codes)


@dataclass(frozen=True)
class RouteEval:
    """The schedule of a visit sequence and whether it is feasible.

    ``times[k]`` is when visit ``k`` happens (pickup or drop-off time); ``end_s`` when the
    vehicle is free after its last visit (``t_ready`` for an empty route). ``cost`` and
    the times are computed for the whole sequence even when it is infeasible; ``reason``
    names the first violation ("" when feasible).
    """

    feasible: bool
    cost: float
    times: tuple[float, ...]
    end_s: float
    max_load: int
    reason: str = ""


def evaluate_route(  # noqa: C901 (one check per rule, in order: the readable reference)
    vehicle: VehicleState,
    visits: Sequence[Visit],
    requests: RequestTable,
    times: FloatArray,
    params: DispatchParams,
) -> RouteEval:
    """Simulate ``visits`` from the vehicle's origin and check every feasibility rule.

    This is the readable reference implementation (with a reason for each violation); the
    search uses :class:`RouteContext`, which follows the same rules on integer codes.
    """
    dwell = float(params.dwell_s)
    w_wait, w_ride, w_drive = (float(params.wait_weight), float(params.ride_weight),
                               float(params.drive_weight))
    onboard = {int(n): float(t) for n, t in vehicle.onboard}
    seats = params.capacity if vehicle.seats is None else int(vehicle.seats)
    wheel_places = int(vehicle.wheelchair_places)
    wc = requests.wheelchair

    def places(n: int) -> tuple[int, int]:
        """(seats, wheelchair places) of request ``n``: a wheelchair rider takes a
        wheelchair place, the rest of its group seats."""
        w = 1 if wc is not None and bool(wc[n]) else 0
        return int(requests.passengers[n]) - w, w

    load = sum(places(n)[0] for n in onboard)
    wload = sum(places(n)[1] for n in onboard)
    reasons: list[str] = []
    if load > seats:
        reasons.append(f"on-board load {load} above capacity {seats}")
    if wload > wheel_places:
        reasons.append(f"on-board wheelchairs {wload} above {wheel_places} places")
    reasons += _visit_set_violations(vehicle, visits, onboard)

    stop = int(vehicle.origin_stop)
    arr = free = float(vehicle.t_ready)
    origin_row = None if vehicle.origin_times is None else np.asarray(vehicle.origin_times)
    if stop < 0 and origin_row is None:
        raise ValueError(f"vehicle {vehicle.vid} is mid-leg but has no origin_times")
    ptime = dict(onboard)
    cost = 0.0
    max_load = load + wload
    out: list[float] = []
    promised = requests.pickup_by
    for v in visits:
        n = v.request
        s = requests.stop_of(v)
        if s != stop:
            hop = float(times[stop, s] if stop >= 0 else origin_row[s])  # type: ignore[index]
            arr = free + hop
            stop = s
            cost += w_drive * hop
        if v.pickup:
            tr = float(requests.t_request[n])
            arr = max(arr, tr)
            ps, pw = places(n)
            load += ps
            wload += pw
            max_load = max(max_load, load + wload)
            if load > seats:
                reasons.append(f"load {load} above capacity {seats} at {v}")
            if wload > wheel_places:
                reasons.append(f"wheelchairs {wload} above {wheel_places} places at {v}")
            latest = vehicle.pickup_by.get(
                n, math.inf if promised is None else float(promised[n]))
            if arr > latest + RIDE_TOL_S:
                reasons.append(f"pickup of request {n} at {arr:.1f} s after its promise "
                               f"{latest:.1f} s")
            if n not in ptime:
                ptime[n] = arr
                cost += w_wait * (arr - tr)
        else:
            ps, pw = places(n)
            load -= ps
            wload -= pw
            if n not in ptime:
                reasons.append(f"drop-off of request {n} before its pickup")
            else:
                limit = vehicle.ride_allow.get(n, float(requests.max_ride_s[n]))
                ride = arr - ptime[n]
                cost += w_ride * ride
                if ride > limit + RIDE_TOL_S:
                    reasons.append(f"ride time {ride:.1f} s of request {n} above {limit:.1f} s")
        free = arr + dwell
        out.append(arr)
    if math.isfinite(vehicle.end_by):
        e = int(vehicle.end_stop)
        back = 0.0 if e < 0 or e == stop else float(
            times[stop, e] if stop >= 0 else origin_row[e])  # type: ignore[index]
        if free + back > vehicle.end_by + RIDE_TOL_S:
            reasons.append(f"ends at {free + back:.1f} s (back at stop {e}), after its "
                           f"limit {vehicle.end_by:.1f} s")
    return RouteEval(not reasons, cost, tuple(out), free, max_load, reasons[0] if reasons else "")


def _visit_set_violations(vehicle: VehicleState, visits: Sequence[Visit],
                          onboard: dict[int, float]) -> list[str]:
    """What is wrong with ``visits`` as a set, whatever the order: duplicates, missing
    mandatory visits (the plan's, the on-board drop-offs), pickups of on-board requests,
    pickups without their drop-off."""
    reasons: list[str] = []
    seen: set[tuple[int, bool]] = set()
    for v in visits:
        key = (v.request, v.pickup)
        if key in seen:
            reasons.append(f"visit {v} appears twice")
        seen.add(key)
    missing = [v for v in vehicle.plan if (v.request, v.pickup) not in seen]
    missing += [Visit(n, False) for n in onboard if (n, False) not in seen]
    if missing:
        reasons.append(f"mandatory visit {missing[0]} missing")
    for v in visits:
        if v.pickup and v.request in onboard:
            reasons.append(f"pickup of on-board request {v.request}")
        if v.pickup and (v.request, False) not in seen:
            reasons.append(f"request {v.request} picked up but not dropped off")
    return reasons


# ----- fast evaluation on codes ---------------------------------------------------------


class RouteContext:
    """Per-epoch data of the fast evaluator: matrix rows and request data as Python lists.

    Built once per epoch (the day's :class:`RequestLists` can be passed in, cached);
    ``limit`` already includes every vehicle's ``ride_allow`` and the tolerance.
    """

    def __init__(
        self,
        requests: RequestTable,
        times: FloatArray | list[list[float]],
        params: DispatchParams,
        vehicles: Sequence[VehicleState] = (),
        *,
        lists: RequestLists | None = None,
        array: FloatArray | None = None,
    ) -> None:
        self.requests = requests
        self.params = params
        self.T: list[list[float]] = times if isinstance(times, list) else np.asarray(
            times, dtype=np.float64).tolist()
        # the same matrix in numpy, for the per-epoch tables (pricing.ReachTable)
        self.T_array: np.ndarray = array if array is not None else np.asarray(
            times, dtype=np.float64)
        rl = lists if lists is not None else RequestLists(requests)
        self.stop_of = rl.stop_of
        self.pax = rl.pax
        self.treq = rl.treq
        self.limit = list(rl.limit)  # a copy: this epoch's ride_allow overrides entries
        for v in vehicles:
            for n, lim in v.ride_allow.items():
                self.limit[int(n)] = float(lim) + RIDE_TOL_S
        # latest pickups (+inf: no promise), with the same tolerance; a copy, as limit
        self.promised = rl.promised or any(v.pickup_by for v in vehicles)
        self.latest = list(rl.latest) if self.promised else rl.latest
        for v in vehicles:
            for n, t in v.pickup_by.items():
                self.latest[int(n)] = float(t) + RIDE_TOL_S
        self.cap = int(params.capacity)  # seats of a vehicle that gives none
        self.over = OVER
        self.dwell = float(params.dwell_s)
        # the route cost's weights (waiting, in-vehicle, driving seconds)
        self.ww = float(params.wait_weight)
        self.wr = float(params.ride_weight)
        self.wd = float(params.drive_weight)

    def vehicle(self, v: VehicleState) -> VehicleContext:
        """The evaluator of vehicle ``v``'s routes in this epoch."""
        return VehicleContext(self, v)


class RequestLists:
    """A request table as Python lists (built once per day)."""

    def __init__(self, requests: RequestTable) -> None:
        codes = np.empty(2 * len(requests), dtype=np.int64)
        codes[0::2] = requests.pickup
        codes[1::2] = requests.dropoff
        self.stop_of: list[int] = codes.tolist()
        # places taken, packed per kind (microtransit.dispatch.places)
        pax = np.asarray(requests.passengers, dtype=np.int64)
        if requests.wheelchair is not None:
            w = np.asarray(requests.wheelchair, dtype=np.int64)
            pax = pax - w + (w << FIELD_BITS)
        self.pax: list[int] = pax.tolist()
        self.treq: list[float] = np.asarray(requests.t_request, dtype=np.float64).tolist()
        self.limit: list[float] = (np.asarray(requests.max_ride_s, dtype=np.float64)
                                   + RIDE_TOL_S).tolist()
        by = requests.pickup_by
        self.promised = by is not None and bool(np.isfinite(by).any())
        self.latest: list[float] = ([math.inf] * len(requests) if by is None else
                                    (np.asarray(by, dtype=np.float64) + RIDE_TOL_S).tolist())


class VehicleContext:
    """One vehicle's start state for the fast evaluator."""

    def __init__(self, ctx: RouteContext, v: VehicleState) -> None:
        self.ctx = ctx
        self.vid = v.vid
        self.origin = int(v.origin_stop)
        if self.origin < 0 and v.origin_times is None:
            raise ValueError(f"vehicle {v.vid} is mid-leg but has no origin_times")
        self.origin_row: list[float] = (
            [] if v.origin_times is None else np.asarray(v.origin_times, dtype=np.float64).tolist())
        self.t_ready = float(v.t_ready)
        self.onboard: dict[int, float] = {int(n): float(t) for n, t in v.onboard}
        self.seats = ctx.cap if v.seats is None else int(v.seats)
        self.wheelchair_places = int(v.wheelchair_places)
        # loads are packed places from this offset: ``load & OVER`` means over (places.py)
        self.offset = start_offset(self.seats, self.wheelchair_places)
        self.load0 = self.offset + sum(ctx.pax[n] for n in self.onboard)
        self.overloaded = bool(self.load0 & OVER)  # an impossible state: no route is feasible
        # the route's end limit (a shift end, a break): the end of the last dwell plus the
        # drive to end_stop, per last stop (empty when there is no limit)
        self.end_by = float(v.end_by)
        self.timed = math.isfinite(self.end_by)
        e = int(v.end_stop)
        self.end_stop = e
        self.back: list[float] = ([] if not self.timed else
                                  [0.0] * len(ctx.T) if e < 0 else
                                  [row[e] for row in ctx.T])
        if self.timed and e >= 0:
            self.back[e] = 0.0
        self.keep: Codes = encode_all(v.plan)
        for n in self.onboard:  # an on-board drop-off missing from the plan is still mandatory
            if 2 * n + 1 not in self.keep:
                self.keep = (*self.keep, 2 * n + 1)
        self.mandatory = frozenset(self.keep)
        self.movable: tuple[int, ...] = tuple(int(n) for n in v.movable)
        self.start: State = (self.origin, self.t_ready, self.t_ready, self.load0, 0.0,
                             self.onboard)
        # insertions depend on the route and the request only, not on the duals: pricing
        # rounds of one epoch reuse them
        self._insertions: dict[tuple[Codes, int], list[tuple[float, int, int]]] = {}
        self._cheapest: dict[tuple[Codes, int, int], list[tuple[float, int, int]]] = {}
        self._tails: dict[Codes, TailTables] = {}
        self._rows: dict[Codes, list[tuple[int, float, float, int, float, bool, float,
                                           float]]] = {}
        self._states: dict[Codes, list[State]] = {}
        # cheapest_insertions_within: (the largest beat scanned, what it found, the
        # route's pickup-position bounds for the request once a scan needed them, else
        # None, and the least of them: +inf if the route is infeasible)
        self._within: dict[tuple[Codes, int, int],
                           tuple[float, Insertions, list[float] | None, float]] = {}

    def hop(self, stop: int, s: int) -> float:
        """Congested seconds from ``stop`` to stop ``s``; ``stop = -1`` is the vehicle's
        mid-leg origin (``origin_times``)."""
        return self.ctx.T[stop][s] if stop >= 0 else self.origin_row[s]

    def run(self, codes: Sequence[int], state: State | None = None, i0: int = 0) -> float | None:
        """Cost of ``codes[i0:]`` continued from ``state`` (default: the origin), None if
        infeasible. Precedence and load are checked; completeness is the caller's job."""
        if self.overloaded:
            return None
        ctx = self.ctx
        T, stop_of, pax, treq, limit = ctx.T, ctx.stop_of, ctx.pax, ctx.treq, ctx.limit
        over, dwell, orow, latest = OVER, ctx.dwell, self.origin_row, ctx.latest
        ww, wr, wd = ctx.ww, ctx.wr, ctx.wd
        stop, arr, free, load, cost, pt0 = state if state is not None else self.start
        pt = dict(pt0)
        for k in range(i0, len(codes)):
            c = codes[k]
            s = stop_of[c]
            if s != stop:
                h = T[stop][s] if stop >= 0 else orow[s]
                arr = free + h
                cost += wd * h
                stop = s
            n = c >> 1
            if c & 1:
                load -= pax[n]
                p = pt.get(n)
                if p is None or arr - p > limit[n]:
                    return None
                cost += wr * (arr - p)
            else:
                tr = treq[n]
                if tr > arr:
                    arr = tr
                load += pax[n]
                if load & over or n in pt or arr > latest[n]:
                    return None
                pt[n] = arr
                cost += ww * (arr - tr)
            free = arr + dwell
        if self.timed and not self.in_time(stop, free):
            return None
        return cost

    def in_time(self, stop: int, free: float) -> bool:
        """Whether a route whose last dwell at ``stop`` ends at ``free`` is back at the end
        stop by ``end_by`` (always, without a limit)."""
        if not self.timed:
            return True
        back = self.back[stop] if stop >= 0 else (
            self.origin_row[self.end_stop] if self.end_stop >= 0 else 0.0)
        return free + back <= self.end_by + RIDE_TOL_S

    def step(self, state: State, c: int) -> State | None:
        """The state after one more visit, None if that visit is infeasible."""
        if self.overloaded:
            return None
        ctx = self.ctx
        stop, arr, free, load, cost, pt = state
        s = ctx.stop_of[c]
        if s != stop:
            h = ctx.T[stop][s] if stop >= 0 else self.origin_row[s]
            arr = free + h
            cost += ctx.wd * h
            stop = s
        n = c >> 1
        if c & 1:
            p = pt.get(n)
            if p is None or arr - p > ctx.limit[n]:
                return None
            load -= ctx.pax[n]
            cost += ctx.wr * (arr - p)
        else:
            tr = ctx.treq[n]
            if tr > arr:
                arr = tr
            load += ctx.pax[n]
            if load & OVER or n in pt or arr > ctx.latest[n]:
                return None
            pt = dict(pt)
            pt[n] = arr
            cost += ctx.ww * (arr - tr)
        return (stop, arr, arr + ctx.dwell, load, cost, pt)

    def prefix_states(self, codes: Sequence[int]) -> list[State]:
        """``out[i]`` = state before visit ``i`` (``len(codes) + 1`` states, fewer if the
        route becomes infeasible). Memoized per route: the greedy insertion and its
        relocate pass scan one vehicle's unchanged route for request after request. The
        list and its states are shared: never change them (no caller does; a visit's
        state is built anew by :meth:`step`)."""
        key = tuple(codes)
        hit = self._states.get(key)
        if hit is not None:
            return hit
        out = self._prefix_states(key)
        self._states[key] = out
        return out

    def _prefix_states(self, codes: Codes) -> list[State]:
        out = [self.start]
        st: State | None = self.start
        for c in codes:
            st = self.step(st, c)  # type: ignore[arg-type]
            if st is None:
                break
            out.append(st)
        return out

    def has_insertions(self, codes: Codes, n: int, keep: int | None = None) -> bool:
        """Whether :meth:`insertions` (or, with ``keep``, :meth:`cheapest_insertions`) of
        request ``n`` into ``codes`` is memoized."""
        return (codes, n) in self._insertions or (
            keep is not None and (codes, n, keep) in self._cheapest)

    def insertions(
        self, codes: Codes, n: int, states: list[State] | None = None,
    ) -> list[tuple[float, int, int]]:
        """Every feasible insertion of request ``n`` into the feasible route ``codes``.

        Returns ``(cost, i, j)`` sorted by cost then position: the new route is
        ``codes[:i] + (pickup,) + codes[i:j] + (drop-off,) + codes[j:]``. Memoized.
        """
        key = (codes, n)
        hit = self._insertions.get(key)
        if hit is not None:
            return hit
        if states is None:
            states = self.prefix_states(codes)
        if len(states) < len(codes) + 1:
            out: list[tuple[float, int, int]] = []  # the base route itself is infeasible
        else:
            out = self._scan_insertions(codes, n, states)
        self._insertions[key] = out
        return out

    def cheapest_insertions(self, codes: Codes, n: int, keep: int,
                            states: list[State] | None = None,
                            ) -> list[tuple[float, int, int]]:
        """``insertions(codes, n)[:keep]``, without scanning the pickup positions, nor
        the drop-off positions, that provably cannot hold one of them
        (:meth:`_scan_insertions` with its drop-off bound). Memoized."""
        hit = self._insertions.get((codes, n))
        if hit is not None:
            return hit[:keep]
        key = (codes, n, keep)
        out = self._cheapest.get(key)
        if out is None:
            if states is None:
                states = self.prefix_states(codes)
            out = self._cheapest[key] = ([] if len(states) < len(codes) + 1
                                         else self._scan_insertions(codes, n, states, keep=keep,
                                                                    dropoff_bound=True))
        return out

    def cheapest_insertions_within(self, codes: Codes, n: int, keep: int, beat: float,
                                   states: list[State] | None = None,
                                   ) -> list[tuple[float, int, int]]:
        """The insertions of ``cheapest_insertions(codes, n, keep)`` that add at most
        ``beat`` to the route's cost, and possibly some of the others (those that add
        more are not all found): pickup positions whose bound (:meth:`_pickup_bounds`)
        exceeds ``beat`` are not scanned, nor the drop-off positions from which every
        insertion provably adds more than ``beat`` (:meth:`_scan_from`). Memoized with the
        largest ``beat`` scanned, the least position bound (the route's, for ``n``) and,
        once a scan needed them, the position bounds: a later call with a larger ``beat``
        reuses them, and one that no position can meet returns at once."""
        hit = self._insertions.get((codes, n))
        if hit is not None:
            return hit[:keep]
        full = self._cheapest.get((codes, n, keep))
        if full is not None:
            return full
        if beat == math.inf:
            return self.cheapest_insertions(codes, n, keep, states)
        key = (codes, n, keep)
        part = self._within.get(key)
        if part is not None:
            if part[0] >= beat:
                return part[1]
            # a larger beat: the same route, the same position bounds
            bounds, least = part[2], part[3]
        else:
            if states is None:
                states = self.prefix_states(codes)
            bounds = self._position_bounds(codes, n, states)
            least = math.inf if bounds is None else min(bounds)
        if least > beat + 1e-6:
            # infeasible route, or the scan would skip every pickup position: only the
            # least bound is kept (most pairs end here; a larger beat computes the
            # bounds again, the same floats)
            out: Insertions = []
            kept = None
        else:
            if states is None:
                states = self.prefix_states(codes)
            if bounds is None:
                bounds = self._position_bounds(codes, n, states)
                assert bounds is not None  # a feasible route (its least bound is finite)
            out = self._scan_insertions(codes, n, states, beat, keep=keep, bounds=bounds,
                                        dropoff_bound=True)
            kept = bounds
        self._within[key] = (beat, out, kept, least)
        return out

    def _position_bounds(self, codes: Codes, n: int, states: list[State],
                         ) -> list[float] | None:
        """The pickup-position bounds :meth:`_scan_insertions` prunes by when given a
        ``beat`` or ``keep`` (the same list), None when the route is infeasible."""
        if len(states) < len(codes) + 1:
            return None
        tail = None if (2 * n in codes or 2 * n + 1 in codes) else self._tail(codes, states)
        return self._pickup_bounds(states, n, codes, tail)

    def cheapest_insertion(self, codes: Codes, n: int, beat: float = math.inf,
                           bounds: Sequence[float] | None = None,
                           ) -> tuple[float, int, int] | None:
        """The first of :meth:`insertions` (cheapest, then lowest position), or None, when
        it adds at most ``beat`` to the route's cost; otherwise None or a costlier one.

        Pickup positions that provably add more than ``beat``, or more than the cheapest
        insertion found so far, are not scanned: an insertion at position ``i`` adds at
        least the new request's wait there (its exact pickup time) and its direct ride plus
        a dwell, under the route cost's weights, because the other requests are only
        delayed and the drive only lengthens (the triangle inequality, as
        :func:`~microtransit.dispatch.pricing.cost_bound`). Uses the memos of
        :meth:`insertions` and :meth:`cheapest_insertions`; fills the latter when
        ``beat`` is infinite. ``bounds``: those position bounds (:meth:`_pickup_bounds`),
        when the caller has them already (the same floats).
        """
        hit = self._insertions.get((codes, n))
        if hit is None:
            hit = self._cheapest.get((codes, n, 1))
        if hit is not None:
            return hit[0] if hit else None
        if beat == math.inf:
            first = self.cheapest_insertions(codes, n, 1)
            return first[0] if first else None
        states = self.prefix_states(codes)
        if len(states) < len(codes) + 1:
            return None
        out = self._scan_insertions(codes, n, states, beat, keep=1, bounds=bounds,
                                    dropoff_bound=True)
        return out[0] if out else None

    def _scan_insertions(self, codes: Codes, n: int, states: list[State],
                         beat: float = math.inf, keep: int | None = None,
                         bounds: Sequence[float] | None = None, dropoff_bound: bool = False,
                         ) -> list[tuple[float, int, int]]:
        """:meth:`insertions` of ``n`` into a feasible route with prefix ``states``: each
        pickup position ``i``, then each drop-off position ``j`` along the way.

        With ``beat`` and/or ``keep``, only the ``keep`` cheapest (by cost, then position)
        among those that add at most ``beat``: a pickup position whose lower bound
        (:meth:`_pickup_bounds`) exceeds ``beat``, or the ``keep``-th cheapest cost found
        so far, by more than 1e-6 is not scanned, since none of its insertions can be
        among them (see :meth:`cheapest_insertion`). With ``dropoff_bound`` too, the pickup
        positions are tried by increasing bound (so the limit falls sooner; which are
        found does not depend on the order but for those above the final limit), and a
        pickup position's drop-off positions stop where a lower bound on what every later
        one adds exceeds that limit (:meth:`_scan_from`); the insertions it leaves out add
        more than ``beat`` or than the ``keep``-th cheapest, so the result is the same,
        but for which of those costlier insertions it holds when fewer than ``keep`` add
        at most ``beat`` (``cheapest_insertion``'s "None or a costlier one").
        """
        L = len(codes)
        # the base route's suffixes, for the shifted-suffix shortcut (not when the route
        # already visits n: then the full run rejects the duplicate)
        tail = None if (2 * n in codes or 2 * n + 1 in codes) else self._tail(codes, states)
        base_cost = states[L][4]
        out: list[tuple[float, int, int]] = []
        step, p = self.step, 2 * n
        if tail is None or (beat == math.inf and keep is None):
            bounds = None if beat == math.inf and keep is None else self._pickup_bounds(
                states, n, codes, tail)
        elif bounds is None:
            bounds = self._pickup_bounds(states, n, codes, tail)
        limit = beat + 1e-6  # the bound is exact arithmetic's: float ties are kept
        positions: Iterable[int] = range(L + 1)
        if dropoff_bound and bounds is not None:
            # the most promising pickup positions first: the limit falls sooner (those
            # above it now would come last and are never scanned: the limit only falls)
            positions = [k for k, b in enumerate(bounds) if b <= limit]
            if len(positions) > 1:
                positions.sort(key=bounds.__getitem__)
        for i in positions:
            if bounds is not None and bounds[i] > limit:
                if dropoff_bound:
                    break  # the later positions' bounds are larger still
                continue
            st = step(states[i], p)
            if st is None:
                continue
            self._scan_from(codes, n, states, tail, i, st, out,
                            limit if dropoff_bound else math.inf)
            if keep is not None and len(out) >= keep:
                out.sort()
                del out[keep:]
                limit = min(limit, out[-1][0] - base_cost + 1e-6)
        out.sort()
        return out if keep is None else out[:keep]

    def _scan_from(  # noqa: C901 (the hottest loop, inlined on purpose)
            self, codes: Codes, n: int, states: list[State], tail: TailTables | None,
                   i: int, st: State, out: list[tuple[float, int, int]],
                   beat: float = math.inf) -> None:
        """Append to ``out`` every feasible insertion of ``n`` with its pickup at position
        ``i`` (``st``: the state right after that pickup), drop-off position by position;
        with a finite ``beat``, only up to the drop-off position from which every
        insertion provably adds more than ``beat`` to the route's cost.

        That bound, for the drop-off positions from ``j`` on, when no pickup from ``i``
        on waits for its request time: the new route's cost up to ``codes[j - 1]``
        (which holds the pickup) less the base route's, plus the new request's ride so
        far (it is dropped off no earlier), plus the delay ``D`` it already has at
        ``codes[j - 1]`` times the wait weight of each later pickup. The rest of the
        new route visits the base route's rest and one stop more from the same stop:
        by the triangle inequality it drives no less, every later visit is delayed by at
        least ``D`` (no waits absorb it), so each later pickup waits ``D`` longer, and
        no ride shrinks (a ride's drop-off is delayed at least as much as its pickup)."""
        ctx = self.ctx
        T, stop_of, limit, pax, treq = ctx.T, ctx.stop_of, ctx.limit, ctx.pax, ctx.treq
        over, dwell, ww, wr, wd = OVER, ctx.dwell, ctx.ww, ctx.wr, ctx.wd
        latest = ctx.latest
        L = len(codes)
        limit_n, sd = limit[n], stop_of[2 * n + 1]
        timed, in_time = self.timed, self.in_time
        last_stop, last_free = states[L][0], states[L][2]
        base_cost = states[L][4]
        rerun = self._rerun
        # walk the middle segment codes[i:j] by hand (step() inlined, one dict per i:
        # this is the hottest loop of the dispatcher)
        stop, arr, free, load, cost, pt = st
        t_pick = arr
        # the drop-off bound holds when no pickup from i on waits (see above)
        bounded = beat != math.inf and tail is not None and tail[0][i]
        # the tail tables' fields, looked up once (none are read without them)
        nowait, drops, shift, hops, picked_base, slack, wait_shift = (
            tail if tail is not None else _NO_TAIL)
        for j in range(i, L + 1):
            if bounded and j > i:
                late = arr - states[j][1]  # the delay at codes[j - 1]
                if (cost - states[j][4] + wr * (arr - t_pick)
                        + (late * wait_shift[j] if late > 0.0 else 0.0)) > beat:
                    break
            # drop-off right here (at the same stop: within the current dwell), then
            # the rest of the base route
            h_d = 0.0 if sd == stop else T[stop][sd]
            a_d = arr if sd == stop else free + h_d
            if a_d - t_pick <= limit_n:
                cost_d = cost + wd * h_d + wr * (a_d - t_pick)
                if j == L:
                    if not timed or in_time(sd, a_d + dwell):
                        out.append((cost_d, i, j))
                elif tail is not None and nowait[j]:
                    # no pickup of the suffix waits for its request time: the suffix
                    # runs as in the base route, shifted by delta >= 0; the loads are
                    # unchanged, so only the ride times of requests picked up before
                    # j can break (same rules as run(), without re-walking it). Its
                    # cost is the base suffix's, with the new hop into codes[j] and
                    # every later pickup and every drop-off of a request picked up
                    # before j delayed by delta
                    s_j = stop_of[codes[j]]
                    same = sd == s_j  # then the drop-off shares codes[j]'s dwell
                    h_j = 0.0 if same else T[sd][s_j]
                    delta = (a_d if same else a_d + dwell + h_j) - states[j + 1][1]
                    if delta > slack[j]:
                        pass  # a promised pickup of the suffix would be late
                    elif delta >= 0.0:
                        picked = 0.0  # their pickup times now (moved when after i)
                        for a_k, m in drops[j]:
                            q = pt[m]
                            if a_k + delta - q > limit[m]:
                                break
                            picked += q
                        else:
                            # the base route's end moves by delta too
                            if not timed or in_time(last_stop, last_free + delta):
                                out.append((cost_d + base_cost - states[j][4]
                                            + wd * (h_j - hops[j]) + delta * shift[j]
                                            + wr * (picked_base[j] - picked), i, j))
                    else:  # only without the triangle inequality
                        out += rerun(codes, (sd, a_d, a_d + dwell, load - pax[n], cost_d, pt),
                                     i, j)
                else:
                    out += rerun(codes, (sd, a_d, a_d + dwell, load - pax[n], cost_d, pt),
                                 i, j)
            if j == L:
                break
            # then visit codes[j]; later drop-offs stay infeasible once the load, a
            # base ride time or this request's own ride time is violated
            c = codes[j]
            s_c = stop_of[c]
            if s_c != stop:
                h = T[stop][s_c]
                arr = free + h
                cost += wd * h
                stop = s_c
            m = c >> 1
            if c & 1:
                q_m = pt.get(m)
                if q_m is None or arr - q_m > limit[m] or arr - t_pick > limit_n:
                    break
                load -= pax[m]
                cost += wr * (arr - q_m)
            else:
                tr = treq[m]
                arr = tr if tr > arr else arr  # a pickup never happens before its request
                load += pax[m]
                if load & over or m in pt or arr - t_pick > limit_n or arr > latest[m]:
                    break
                pt[m] = arr
                cost += ww * (arr - tr)
            free = arr + dwell

    def _pickup_bounds(self, states: list[State], n: int, codes: Codes = (),
                       tail: TailTables | None = None) -> list[float]:
        """Per pickup position ``i``, a lower bound on what inserting ``n`` there adds to
        the route's cost: its wait at the pickup time ``step()`` gives there, plus its
        direct ride and a dwell (the other requests are only delayed and the drive only
        lengthens: the triangle inequality, no waits for request times). With the base
        route's ``tail`` tables (:meth:`_tail`), also the pickup's own detour, under the
        drive weight, and the delay ``delta`` it alone causes at ``codes[i]``, under the
        suffix's cost of a second's delay: when no later pickup waits for its request
        time, every later visit is delayed by at least ``delta`` (the drop-off, wherever
        it goes, only adds to it), each later pickup's wait and each ride across ``i``
        grow by as much, and no other rider's time shrinks."""
        ctx = self.ctx
        T, orow, stop_of = ctx.T, self.origin_row, ctx.stop_of
        sp, sd, tr = stop_of[2 * n], stop_of[2 * n + 1], ctx.treq[n]
        ride_lb = ctx.wr * (0.0 if sp == sd else T[sp][sd] + ctx.dwell)
        ww, wd, dwell = ctx.ww, ctx.wd, ctx.dwell
        out = []
        if tail is None:
            for s_i, a_i, f_i, _load, _cost, _pt in states:
                h_p = 0.0 if s_i == sp else (T[s_i][sp] if s_i >= 0 else orow[sp])
                t_p = a_i if s_i == sp else f_i + h_p
                t_p = t_p if t_p > tr else tr
                out.append(ww * (t_p - tr) + ride_lb)
            return out
        # the route's per-position data, read once per route (_position_rows); the same
        # float operations in the same order as term by term
        T_sp = T[sp]
        for s_i, a_i, f_i, s_b, hop_in, nowait, a_next, shift in self._position_rows(
                codes, states, tail):
            h_p = 0.0 if s_i == sp else (T[s_i][sp] if s_i >= 0 else orow[sp])
            t_p = a_i if s_i == sp else f_i + h_p
            t_p = t_p if t_p > tr else tr
            bound = ww * (t_p - tr) + ride_lb
            if s_b >= 0:  # a position before codes[i] (i < L)
                h_b = 0.0 if s_b == sp else T_sp[s_b]
                detour = h_p + h_b - hop_in
                if detour > 0.0:
                    bound += wd * detour
                if nowait:
                    delta = (t_p if s_b == sp else t_p + dwell + h_b) - a_next
                    if delta > 0.0:
                        bound += delta * shift
            out.append(bound)
        return out

    def _position_rows(self, codes: Codes, states: list[State], tail: TailTables,
                       ) -> list[tuple[int, float, float, int, float, bool, float, float]]:
        """Per pickup position ``i`` of the feasible route ``codes``, what
        :meth:`_pickup_bounds` reads: the stop, arrival and free time of ``states[i]``;
        for ``i < L`` the stop of ``codes[i]``, the base hop into it, whether no pickup
        from ``i`` on waits, the arrival at ``codes[i]`` and the suffix's cost of a
        second's delay (stop -1 at ``i = L``). Memoized per route."""
        hit = self._rows.get(codes)
        if hit is not None:
            return hit
        stop_of = self.ctx.stop_of
        nowait, _drops, shift, hops = tail[0], tail[1], tail[2], tail[3]
        rows = [(states[i][0], states[i][1], states[i][2], stop_of[c], hops[i], nowait[i],
                 states[i + 1][1], shift[i]) for i, c in enumerate(codes)]
        last = states[len(codes)]
        rows.append((last[0], last[1], last[2], -1, 0.0, False, 0.0, 0.0))
        self._rows[codes] = rows
        return rows

    def bound_rows(self, codes: Codes) -> tuple[list[int], list[float], list[float],
                                                list[int], list[float], list[bool],
                                                list[float], list[float]] | None:
        """The per-position data :meth:`_pickup_bounds` reads of the feasible route
        ``codes``, for a request the route does not visit, as lists over the ``L + 1``
        pickup positions (:class:`~microtransit.dispatch.pricing.InsertionBounds` evaluates
        them for every vehicle at once): the stop, arrival and free time of each state; for
        ``i < L`` the stop of ``codes[i]``, the base hop into it, whether no pickup from
        ``i`` on waits, the arrival at ``codes[i]`` and the suffix's cost of a second's
        delay (stop -1 and zeros at ``i = L``). None when the route is infeasible."""
        states = self.prefix_states(codes)
        L = len(codes)
        if len(states) < L + 1:
            return None
        # the scan's own rows (memoized per route), field by field; position L has no
        # next visit (stop -1, no hop, no delay)
        rows = self._position_rows(codes, states, self._tail(codes, states))
        stop, arr, free, next_stop, hop_in, nowait, arr_next, shift = (
            list(field) for field in zip(*rows, strict=True))
        return stop, arr, free, next_stop, hop_in, nowait, arr_next, shift

    def _rerun(self, codes: Codes, state: State, i: int, j: int,
               ) -> list[tuple[float, int, int]]:
        """The insertion ``(cost, i, j)`` whose drop-off left ``state``, by running the rest
        of the base route ``codes[j:]`` in full; empty if infeasible."""
        c = self.run(codes, state, j)
        return [] if c is None else [(c, i, j)]

    def _tail(self, codes: Codes, states: list[State],
              ) -> TailTables:
        """Per suffix start ``j`` of a feasible route: whether no pickup from ``j`` on waits
        for its request time; the (arrival, request) of its drop-offs whose pickup comes
        before ``j`` (or is on board); the cost of delaying the suffix by one second
        (``wait_weight`` per pickup, ``ride_weight`` per such drop-off); the base route's
        hop into ``codes[j]``; the sum of those drop-offs' pickup times in the base
        route (an insertion that moves such a pickup changes that ride); the delay
        the suffix's promised pickups allow (+inf without promises); and the cost of
        delaying its pickups alone by one second (``wait_weight`` per pickup). Memoized."""
        hit = self._tails.get(codes)
        if hit is not None:
            return hit
        ctx = self.ctx
        T, stop_of, treq, orow = ctx.T, ctx.stop_of, ctx.treq, self.origin_row
        L = len(codes)
        nowait = [True] * (L + 1)
        npick = [0] * (L + 1)
        hops = [0.0] * (L + 1)
        drops: list[list[tuple[float, int]]] = [[] for _ in range(L + 1)]
        picked_at = dict.fromkeys(self.onboard, -1)
        for k, c in enumerate(codes):
            if not c & 1:
                picked_at[c >> 1] = k
        # one backward pass; once a pickup waits, every earlier suffix has a wait too
        ok, picks = True, 0
        for k in range(L - 1, -1, -1):
            c = codes[k]
            state = states[k]
            stop = state[0]
            s = stop_of[c]
            if c & 1:
                # one (arrival, request) entry, shared by every suffix start it crosses
                entry = (states[k + 1][1], c >> 1)
                for j in range(picked_at.get(c >> 1, -1) + 1, k + 1):
                    drops[j].append(entry)
                if s != stop:
                    hops[k] = T[stop][s] if stop >= 0 else orow[s]
            else:
                picks += 1
                if s != stop:
                    h = hops[k] = T[stop][s] if stop >= 0 else orow[s]
                    travel = state[2] + h
                else:
                    travel = state[1]
                if ok and treq[c >> 1] > travel:
                    ok = False
            nowait[k] = ok
            npick[k] = picks
        ww, wr = ctx.ww, ctx.wr
        shift = [ww * npick[j] + wr * len(drops[j]) for j in range(L + 1)]
        wait_shift = [ww * k for k in npick]
        base_pt = states[L][5]
        picked = [sum([base_pt[m] for _a, m in dj]) if dj else 0 for dj in drops]
        # the most the suffix from j may be delayed before a promised pickup is late
        slack = [math.inf] * (L + 1)
        if ctx.promised:
            latest = ctx.latest
            for k in range(L - 1, -1, -1):
                c = codes[k]
                slack[k] = slack[k + 1] if c & 1 else min(
                    slack[k + 1], latest[c >> 1] - states[k + 1][1])
        out = (nowait, drops, shift, hops, picked, slack, wait_shift)
        self._tails[codes] = out
        return out

    def orderings(self, node_limit: int, keep: int | None = None,
                  ) -> tuple[list[tuple[float, Codes]], bool]:
        """Feasible precedence-respecting orderings of the mandatory visits, cheapest first.

        Depth-first with feasibility pruning; stops after ``node_limit`` partial
        sequences (then ``complete`` is False and the list holds what was found). With
        ``keep``, only the ``keep`` cheapest are wanted: a partial sequence already
        costlier than the ``keep``-th cheapest complete one found is cut (costs only grow
        along a sequence), which leaves the ``keep`` cheapest unchanged when complete.
        """
        visits = sorted(self.mandatory)
        found: list[tuple[float, Codes]] = []
        budget = node_limit  # partial sequences left (closure cells: cheaper than lists)
        picks = {c for c in visits if not c & 1}
        bound = math.inf  # the keep-th cheapest complete cost so far
        best: list[float] = []  # the keep cheapest complete costs so far, sorted

        ctx = self.ctx
        T, stop_of, pax, treq, limit = ctx.T, ctx.stop_of, ctx.pax, ctx.treq, ctx.limit
        over, dwell, orow, dead = OVER, ctx.dwell, self.origin_row, self.overloaded
        # in_time() inlined: the recursive closure below is a reference cycle, which must
        # not hold this context (with all its memos), or the context outlives its epoch
        # until the collector's next pass, which cg.py pauses during a decision
        timed, back, end_lim = self.timed, self.back, self.end_by + RIDE_TOL_S
        back_mid_leg = orow[self.end_stop] if timed and self.end_stop >= 0 and orow else 0.0
        ww, wr, wd, latest = ctx.ww, ctx.wr, ctx.wd, ctx.latest
        pt = dict(self.onboard)  # pickup times so far; undone on backtracking

        # step() inlined, with one shared pickup-time dict instead of a copy per node
        def dfs(stop: int, arr: float, free: float, load: int, cost: float,
                seq: list[int], rest: list[int]) -> None:
            nonlocal budget, bound
            if not rest:
                if timed and free + (back[stop] if stop >= 0 else back_mid_leg) > end_lim:
                    return
                found.append((cost, tuple(seq)))
                if keep is not None:
                    bisect.insort(best, cost)
                    if len(best) >= keep:
                        bound = best[keep - 1]
                return
            if cost > bound:
                return
            for k, c in enumerate(rest):
                n = c >> 1
                if c & 1 and (c - 1) in picks and n not in pt:
                    continue  # drop-off before its pickup
                if budget <= 0:
                    return
                budget -= 1
                if dead:
                    continue
                s = stop_of[c]
                h = 0.0 if s == stop else (T[stop][s] if stop >= 0 else orow[s])
                a = arr if s == stop else free + h
                if c & 1:
                    q = pt.get(n)
                    if q is None or a - q > limit[n]:
                        continue
                    seq.append(c)
                    dfs(s, a, a + dwell, load - pax[n], cost + wd * h + wr * (a - q), seq,
                        rest[:k] + rest[k + 1:])
                    seq.pop()
                else:
                    tr = treq[n]
                    if tr > a:
                        a = tr
                    if (load + pax[n]) & over or n in pt or a > latest[n]:
                        continue
                    pt[n] = a
                    seq.append(c)
                    dfs(s, a, a + dwell, load + pax[n], cost + wd * h + ww * (a - tr), seq,
                        rest[:k] + rest[k + 1:])
                    seq.pop()
                    del pt[n]

        st0 = self.start
        dfs(st0[0], st0[1], st0[2], st0[3], st0[4], [], visits)
        found.sort()
        return found, budget > 0

    def improve(self, codes: Codes) -> tuple[float, Codes] | None:
        """Relocate-move local search on an ordering (for plans too long to enumerate)."""
        best = self.run(codes)
        if best is None:
            return None
        cur = codes
        improved = True
        while improved:
            improved = False
            for a in range(len(cur)):
                rest = cur[:a] + cur[a + 1:]
                for b in range(len(rest) + 1):
                    if b == a:
                        continue
                    cand = (*rest[:b], cur[a], *rest[b:])
                    c = self.run(cand)
                    if c is not None and c < best - 1e-9:
                        best, cur, improved = c, cand, True
                        break
                if improved:
                    break
        return best, cur


def pending_in(codes: Iterable[int], pending: frozenset[int] | set[int]) -> tuple[int, ...]:
    """The pending requests a route picks up, sorted."""
    return tuple(sorted({c >> 1 for c in codes if not c & 1 and (c >> 1) in pending}))
