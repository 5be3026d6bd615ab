"""Column generation's per-vehicle work shared out between processes (pricing processes).

Per epoch, the mandatory orderings, the base routes and the pricing of one vehicle depend on
that vehicle's state, the day and the duals only, never on another vehicle's (the memos of
:mod:`microtransit.dispatch.cg` and :mod:`microtransit.dispatch.pricing` are per vehicle).
So the vehicles can be shared out: this process keeps one share and each worker process
another, for a whole epoch, and the column generation loop merges what every share
returns in vehicle order. The master then gets the same columns in the same order as when
one process priced them all, and the decision is the same, bit for bit
(tests/dispatch/test_pricing_processes.py). How the vehicles are shared out changes how
long an epoch takes, never what it decides: the shares are balanced on the seconds each
vehicle took in the previous epoch.

A worker that cannot be started (in a daemonic process, such as the service's decision
process) or that fails leaves its share to this process, which computes the same
columns; the epoch records it in ``DispatchStats.fallback_reason``
(:data:`PRICED_HERE`).
"""

from __future__ import annotations

import contextlib
import gc
import logging
import multiprocessing
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from multiprocessing.connection import Connection
from typing import Any, Protocol

import numpy as np

from microtransit.config import DispatchParams, PricingParams
from microtransit.dispatch.master import Column
from microtransit.dispatch.pricing import CandidateScores, PricingMemo, price_vehicle
from microtransit.dispatch.routes import Codes, VehicleContext, evaluate_route
from microtransit.dispatch.types import DayContext, FloatArray, RequestTable, VehicleState

log = logging.getLogger("microtransit")

#: ``fallback_reason`` of an epoch whose worker shares this process priced (the decision
#: is the same; only its time differs)
PRICED_HERE = "pricing processes unavailable, priced in this process"

#: a vehicle's base routes, (cost, codes) each
Bases = list[tuple[float, Codes]]
#: a vehicle's mandatory orderings by its state key (:func:`state_key`)
OrderCache = dict[tuple[object, ...], list[tuple[float, Codes]]]


class DayData(Protocol):
    """The day's requests and travel times (a :class:`DayContext`, or cg's prepared day)."""

    requests: RequestTable
    times: FloatArray


# ----- the work of one vehicle, the same in this process and in a worker --------------------

def state_key(v: VehicleState) -> tuple[object, ...]:
    """Everything of a vehicle's state that its route evaluation depends on."""
    otimes = None if v.origin_times is None else np.asarray(v.origin_times,
                                                            dtype=np.float64).tobytes()
    return (v.origin_stop, v.t_ready, v.onboard, v.plan, otimes,
            tuple(sorted(v.ride_allow.items())), v.seats, v.wheelchair_places, v.end_by,
            v.end_stop, tuple(sorted(v.pickup_by.items())))


def mandatory_orderings(vc: VehicleContext, opts: PricingParams, cache: OrderCache,
                        okey: tuple[object, ...]) -> list[tuple[float, Codes]]:
    """The cheapest orderings of the vehicle's mandatory visits (from ``cache``, by state
    key ``okey``, when a previous epoch saw the same state); when the enumeration hits its
    node limit, the relocate search's improvement of the plan is added."""
    hit = cache.get(okey)
    if hit is not None:
        return hit
    orders, complete = vc.orderings(opts.ordering_node_limit, opts.ordering_bases)
    if not complete and vc.run(vc.keep) is not None:
        better = vc.improve(vc.keep)
        if better is not None:
            orders = sorted({*orders, better})
    return orders


def keep_cost(vc: VehicleContext, v: VehicleState, day: DayData,
              params: DispatchParams) -> tuple[float, str]:
    """The cost of keeping the vehicle's plan, and why it is infeasible ("" if it is not):
    an infeasible plan (an inconsistent state) is kept anyway, priced as it is."""
    cost = vc.run(vc.keep)
    if cost is not None:
        return cost, ""
    ev = evaluate_route(v, v.plan, day.requests, day.times, params)
    return ev.cost, ev.reason or "infeasible"


def vehicle_bases(vc: VehicleContext, cost: float, orders: Sequence[tuple[float, Codes]],
                  opts: PricingParams, removal_limit: int | None) -> Bases:
    """The vehicle's base routes: keep the plan (at ``cost``), its cheapest orderings of the
    mandatory visits, and the plan without its movable requests."""
    vb = [(cost, vc.keep)]
    vb += [o for o in orders[:opts.ordering_bases] if o[1] != vc.keep]
    vb += without_movable(vc, vc.movable, removal_limit)
    return vb


def without_movable(vc: VehicleContext, movable: Sequence[int], limit: int | None = None,
                    ) -> list[tuple[float, Codes]]:
    """The current plan without each of its movable requests, and without all of them:
    base routes from which another vehicle can take a request over (feasible ones only;
    removing a request delays no one, so they usually are). With ``limit``, only the
    ``limit`` single removals that save the most are kept (a long plan in a saturated
    fleet may hold a dozen movable requests)."""
    out: list[tuple[float, Codes]] = []
    if not movable:
        return out
    keep_cost = vc.run(vc.keep)
    singles: list[tuple[float, Codes]] = []
    for n in movable:
        codes = tuple(c for c in vc.keep if c >> 1 != n)
        cost = vc.run(codes)
        if cost is not None:
            singles.append((cost, codes))
    if limit is not None and len(singles) > limit and keep_cost is not None:
        singles.sort(key=lambda cc: (cc[0] - keep_cost, cc[1]))  # the largest saving first
        singles = singles[:limit]
    out += singles
    if len(movable) > 1:
        gone = {c for n in movable for c in (2 * n, 2 * n + 1)}
        codes = tuple(c for c in vc.keep if c not in gone)
        cost = vc.run(codes)
        if cost is not None:
            out.append((cost, codes))
    return out


#: single-removal bases per vehicle when the pricing pools are limited (see without_movable)
REMOVAL_BASES = 3


# ----- one process's share of an epoch ---------------------------------------------------

class Share:
    """The vehicles one process works on in an epoch, and their memos: orderings and bases
    (:meth:`bases`), then column generation's pricing rounds (:meth:`price`)."""

    def __init__(self, day: DayData, params: DispatchParams, vcs: Mapping[int, VehicleContext],
                 states: Mapping[int, VehicleState], orders: OrderCache,
                 orders_next: OrderCache, clock: Callable[[], float] = time.perf_counter,
                 ) -> None:
        self.day, self.params, self.opts = day, params, params.pricing
        self.clock = clock  # for the pricing deadline
        self.vcs = vcs  # position -> the vehicle's evaluator
        self.states = states
        self.orders, self.orders_next = orders, orders_next
        self.base: dict[int, Bases] = {}
        self.known: dict[int, set[Codes]] = {}
        self.pool: dict[int, list[int]] = {}
        self.rows: list[int] = []
        self.memo: PricingMemo = {}
        self.scores: dict[int, CandidateScores] = {}
        self.spent: dict[int, float] = dict.fromkeys(vcs, 0.0)  # seconds per vehicle, this epoch

    def bases(self, movable: Mapping[int, tuple[int, ...]], removal_limit: int | None,
              ) -> list[tuple[int, float, str, Bases]]:
        """Per position (ascending): the keep cost, why the plan is infeasible ("" when it
        is not), and the base routes, with ``movable`` the vehicle's narrowed movable
        requests."""
        out = []
        for k in sorted(self.vcs):
            t0 = time.perf_counter()
            vc, v = self.vcs[k], self.states[k]
            vc.movable = movable.get(k, ())
            cost, why = keep_cost(vc, v, self.day, self.params)
            okey = state_key(v)
            orders = self.orders_next[okey] = mandatory_orderings(vc, self.opts, self.orders,
                                                                  okey)
            vb = self.base[k] = vehicle_bases(vc, cost, orders, self.opts, removal_limit)
            self.spent[k] += time.perf_counter() - t0
            out.append((k, cost, why, vb))
        return out

    def seconds(self) -> dict[int, float]:
        """Per position, the seconds its vehicle took this epoch."""
        return self.spent

    def start_pricing(self, rows: list[int], pools: Mapping[int, list[int]],
                      known: Mapping[int, set[Codes]]) -> None:
        """Column generation begins: the master's rows (sorted), and per position the
        requests it may add and its routes already in the master."""
        self.rows = rows
        self.pool = {k: pools[k] for k in self.vcs}
        self.known = {k: set(known[k]) for k in self.vcs}
        self.scores = {k: CandidateScores(vc, vc.keep) for k, vc in self.vcs.items()}

    def price(self, pi: Mapping[int, float], mu: Mapping[int, float],
              used: Mapping[int, Bases], deadline: float) -> tuple[list[tuple[int, list[Column]]],
                                                                bool]:
        """One pricing round over the share, in position order: the new columns per
        position, and whether ``deadline`` (of :attr:`clock`) cut it short. The new
        columns join ``known`` (the master takes every one of them)."""
        out = []
        for k in sorted(self.vcs):
            vpool = self.pool[k]
            if not vpool:  # nothing it may add: price_vehicle would find no candidate
                continue
            t0 = time.perf_counter()
            vc = self.vcs[k]
            cols = price_vehicle(vc, self.base[k] + sorted(used.get(k, ())), self.rows, pi,
                                 mu[vc.vid], self.params, self.opts, self.known[k], self.memo,
                                 vpool, self.scores[k])
            self.known[k].update(c.codes for c in cols)
            out.append((k, cols))
            self.spent[k] += time.perf_counter() - t0
            if self.clock() >= deadline:
                return out, True
        return out, False


def split(weights: Sequence[float], parts: int) -> list[list[int]]:
    """Positions ``0..len(weights)-1`` in ``parts`` shares of about equal total weight
    (the heaviest first, ties by position, each to the lightest share so far: of equal
    ones, that with fewer positions, then the first), each share ascending; share 0 is
    this process's."""
    shares: list[list[int]] = [[] for _ in range(parts)]
    totals = [0.0] * parts
    for k in sorted(range(len(weights)), key=lambda k: (-weights[k], k)):
        j = min(range(parts), key=lambda j: (totals[j], len(shares[j]), j))
        shares[j].append(k)
        totals[j] += weights[k]
    return [sorted(s) for s in shares]


# ----- the worker process ------------------------------------------------------------------

class _Worker:
    """A worker's state: the day, the dispatcher's parameters, and the epoch's
    :class:`Share`."""

    def __init__(self) -> None:
        self.fast: Any = None  # the day as cg.py's Day
        self.params: DispatchParams | None = None
        self.share: Share | None = None
        self.orders: OrderCache = {}

    def handle(self, kind: str, args: Any) -> Any:
        """One call; returns its answer (None for the calls that are not answered)."""
        from microtransit.dispatch._common import Day

        if kind == "day":
            day, self.params = args
            self.fast = Day(day)
            self.orders, self.share = {}, None
            gc.collect()
            return None
        if kind == "epoch":
            vehicles, positions = args
            if self.fast is None or self.params is None:
                raise RuntimeError("an epoch before the day")
            if self.share is not None:
                self.orders = self.share.orders_next  # only last epoch's states come back
            ctx = self.fast.context(self.params, vehicles)
            vcs = {k: ctx.vehicle(vehicles[k]) for k in positions}
            self.share = Share(self.fast, self.params, vcs,
                               {k: vehicles[k] for k in positions}, self.orders, {})
            return None
        share = self.share
        if share is None:
            raise RuntimeError(f"{kind!r} before any epoch")
        if kind == "bases":
            return share.bases(*args)
        if kind == "start_pricing":
            share.start_pricing(*args)
            return None
        if kind == "price":
            pi, mu, used, seconds_left = args
            return share.price(pi, mu, used, time.perf_counter() + seconds_left)
        if kind == "seconds":
            return share.seconds()
        raise ValueError(f"unknown call {kind!r}")


#: the calls a worker answers (the others report a failure at the next of these)
ANSWERED = frozenset({"bases", "price", "seconds"})


def _serve(conn: Connection) -> None:
    """A worker process: answer calls until the pipe closes or ``stop``. A call that is
    not answered ("day", "epoch", "start_pricing") reports its failure at the next call
    that is; from its first failure on, the worker answers every call with it (the
    dispatcher has taken the share back by then)."""
    worker = _Worker()
    broken = ""
    gc.disable()  # as cg.py's collector_paused, for the whole life of the worker
    while True:
        try:
            kind, args = conn.recv()
        except (EOFError, OSError):
            return
        if kind == "stop":
            return
        try:
            if broken:
                raise RuntimeError(broken)
            reply = (True, worker.handle(kind, args))
        except Exception:
            broken = broken or traceback.format_exc(limit=8)
            reply = (False, broken)
        if kind in ANSWERED:
            try:
                conn.send(reply)
            except OSError:
                return
        if kind == "seconds":
            # the epoch's last call: free its reference cycles (the orderings' recursive
            # closures hold evaluators and their memos) while the dispatcher solves the
            # final MIP, before they pile up
            gc.collect()


class PricingProcesses:
    """``processes - 1`` worker processes (spawned once, kept for the dispatcher's life),
    each holding the day; :attr:`alive` is False once one could not start or failed, after
    which every share is this process's."""

    def __init__(self, processes: int) -> None:
        self.wanted = processes
        self.conns: list[Connection] = []
        self.procs: list[Any] = []
        self.alive = processes > 1
        self.why = ""
        self._day: DayContext | None = None
        if not self.alive:
            return
        try:
            ctx = multiprocessing.get_context("spawn")  # never fork: callers have threads
            for j in range(processes - 1):
                mine, theirs = ctx.Pipe()
                proc = ctx.Process(target=_serve, args=(theirs,), daemon=True,
                                   name=f"microtransit-pricing-{j + 1}")
                proc.start()
                theirs.close()
                self.conns.append(mine)
                self.procs.append(proc)
        except Exception as exc:  # e.g. "daemonic processes are not allowed to have children"
            self.fail(f"{type(exc).__name__}: {exc}")

    @property
    def parts(self) -> int:
        """How many shares an epoch has: this process's and one per live worker."""
        return 1 + len(self.conns) if self.alive else 1

    def fail(self, why: str) -> None:
        """Stop every worker; from now on this process prices alone."""
        if self.alive:
            log.warning("pricing processes: %s; pricing in this process from now on", why)
        self.alive = False
        self.why = why
        self.close()

    def send(self, j: int, kind: str, args: Any) -> None:
        """A call to worker ``j`` (0-based) that is not answered."""
        self.conns[j].send((kind, args))

    def receive(self, j: int) -> Any:
        """The answer of worker ``j`` to its last answered call; raises RuntimeError if it
        failed."""
        ok, answer = self.conns[j].recv()
        if not ok:
            raise RuntimeError(f"pricing worker {j + 1} failed:\n{answer}")
        return answer

    def prepare(self, day: DayContext, params: DispatchParams) -> None:
        """Give every worker the day and the dispatcher's parameters (again only when the
        day changed)."""
        if not self.alive or day is self._day:
            return
        self._day = day
        try:
            for j in range(len(self.conns)):
                self.send(j, "day", (day, params))
        except Exception as exc:
            self.fail(f"{type(exc).__name__}: {exc}")

    def close(self) -> None:
        """Stop the workers (each ends when its pipe closes)."""
        for conn in self.conns:
            with contextlib.suppress(Exception):  # already gone: nothing to stop
                conn.send(("stop", None))
            conn.close()
        for proc in self.procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
        self.conns, self.procs = [], []


class RemoteShare:
    """Worker ``j``'s share of an epoch, as column generation sees it: each stage is sent,
    then its answer received. If the worker fails (or has failed), the share is computed
    here from then on, from this process's evaluators of the same vehicles: :meth:`_take`
    replays the stages the worker had been given, so the result is the same."""

    def __init__(self, processes: PricingProcesses, j: int, positions: list[int],
                 make_local: Callable[[list[int]], Share]) -> None:
        self.processes, self.j, self.positions = processes, j, positions
        self.make_local = make_local  # positions -> a Share of them in this process
        self.taken: Share | None = None
        self.owed = 0  # answers sent for and not received yet
        self._movable: dict[int, tuple[int, ...]] = {}
        self._removal: int | None = None
        self._asked = False  # the worker was asked for the bases
        self._bases: list[tuple[int, float, str, Bases]] | None = None
        self._pricing: tuple[list[int], Mapping[int, list[int]],
                             Mapping[int, set[Codes]]] | None = None
        self._round: tuple[Mapping[int, float], Mapping[int, float], Mapping[int, Bases],
                           float] | None = None

    def _call(self, kind: str, args: Any) -> bool:
        """Send a call if the worker still works; False when the share is (now) here."""
        if self.taken is None and self.processes.alive:
            try:
                self.processes.send(self.j, kind, args)
                self.owed += kind in ANSWERED
                return True
            except Exception as exc:
                self.processes.fail(f"{type(exc).__name__}: {exc}")
        self._take()
        return False

    def _receive(self) -> Any:
        """The worker's answer, or None when it failed (the share is then here)."""
        try:
            self.owed -= 1
            return self.processes.receive(self.j)
        except Exception as exc:
            self.processes.fail(f"{type(exc).__name__}: {exc}")
            self._take()
            return None

    def _take(self) -> None:
        """The share, here: replay the stages the worker was given so far (the bases, and
        the start of pricing); a round it was given is priced by :meth:`price`."""
        if self.taken is not None:
            return
        self.taken = share = self.make_local(self.positions)
        if self._bases is not None:  # received: the same routes
            for k, _cost, _why, vb in self._bases:
                share.vcs[k].movable = self._movable.get(k, ())
                share.base[k] = vb
        elif self._asked:  # asked, not received
            self._bases = share.bases(self._movable, self._removal)
        if self._pricing is not None:
            share.start_pricing(*self._pricing)

    def start(self, vehicles: Sequence[VehicleState]) -> None:
        """The epoch begins: the worker builds its vehicles' evaluators."""
        self._call("epoch", (vehicles, self.positions))

    def settle(self) -> None:
        """Read the answers still owed (an epoch that failed half-way), so that the next
        epoch's calls get their own."""
        while self.owed > 0 and self.taken is None:
            self._receive()

    def send_bases(self, movable: dict[int, tuple[int, ...]], removal_limit: int | None,
                   ) -> None:
        """Ask for the share's bases (:meth:`Share.bases`)."""
        self._movable, self._removal = movable, removal_limit
        if self._call("bases", (movable, removal_limit)):
            self._asked = True
            return
        assert self.taken is not None
        self._bases = self.taken.bases(movable, removal_limit)

    def bases(self) -> list[tuple[int, float, str, Bases]]:
        """The answer of :meth:`send_bases`."""
        if self._bases is None:
            got = self._receive()
            if got is not None:
                self._bases = got
        assert self._bases is not None  # received, or computed by _take
        return self._bases

    def start_pricing(self, rows: list[int], pools: Mapping[int, list[int]],
                      known: Mapping[int, set[Codes]]) -> None:
        """:meth:`Share.start_pricing` for the share (``known``: the caller's, by
        position, which it keeps up to date for a takeover)."""
        mine = {k: pools[k] for k in self.positions}
        if self._call("start_pricing", (rows, mine, {k: known[k] for k in self.positions})):
            self._pricing = (rows, mine, known)
            return
        assert self.taken is not None
        self.taken.start_pricing(rows, mine, known)

    def send_price(self, pi: Mapping[int, float], mu: Mapping[int, float],
                   used: Mapping[int, Bases], deadline: float, seconds_left: float) -> None:
        """Ask for a pricing round (:meth:`Share.price`): ``deadline`` on the caller's clock,
        for a takeover, and ``seconds_left`` until then, for the worker."""
        self._round = (pi, mu, used, deadline)
        self._call("price", (pi, mu, used, seconds_left))

    def price(self) -> tuple[list[tuple[int, list[Column]]], bool]:
        """The answer of :meth:`send_price`."""
        if self.taken is None:
            got = self._receive()
            if got is not None:
                return got
        assert self.taken is not None
        assert self._round is not None
        return self.taken.price(*self._round)

    def seconds(self) -> dict[int, float]:
        """Per position, the seconds its vehicle took this epoch (0 when unknown)."""
        if self.taken is None and self._call("seconds", None):
            got = self._receive()
            if got is not None:
                return got
        if self.taken is not None:
            return self.taken.seconds()
        return dict.fromkeys(self.positions, 0.0)
