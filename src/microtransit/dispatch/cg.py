"""RTDARS dispatch by column generation (docs/design.md §5, paper Model 1).

Per epoch: build the master with, per vehicle, the "keep the plan" route and its cheapest
orderings of the mandatory visits; loop LP -> pricing until no route of negative reduced
cost is found, or ``max_cg_iterations`` / the time budget is reached; then solve the
master as a MIP over the generated columns, started from the best known integer solution.
Nothing here raises into the simulation: any failure falls back to the best known integer
solution, at worst "keep every plan, leave the new requests unserved".
"""

from __future__ import annotations

import logging
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from microtransit.config import DispatchParams
from microtransit.dispatch._common import (
    Day,
    clean_pending,
    collector_paused,
    keep_plans,
    prepared,
)
from microtransit.dispatch.insertion import greedy_insertion
from microtransit.dispatch.master import (
    Column,
    HighsSolver,
    LPSolver,
    MasterProblem,
    Selection,
    penalty,
)
from microtransit.dispatch.pricing import ReachTable, pools
from microtransit.dispatch.routes import (
    Codes,
    VehicleContext,
    decode_all,
    pending_in,
)
from microtransit.dispatch.shares import (
    PRICED_HERE,
    REMOVAL_BASES,
    OrderCache,
    PricingProcesses,
    RemoteShare,
    Share,
    split,
)
from microtransit.dispatch.types import (
    DayContext,
    DispatchResult,
    DispatchStats,
    RequestTable,
    VehicleState,
    Visit,
)

log = logging.getLogger("microtransit")


@dataclass
class _Progress:
    """What an epoch has built so far, for the fallback."""

    master: MasterProblem | None = None
    keep: dict[int, Column] = field(default_factory=dict)
    best: Selection | None = None
    stats: DispatchStats = field(default_factory=DispatchStats)
    theirs: list[RemoteShare] = field(default_factory=list)  # the workers' shares


def worth_moving(vcs: Sequence[VehicleContext], keep: set[int] | frozenset[int] = frozenset(),
                 *, every: bool = False, table: ReachTable | None = None,
                 ) -> dict[int, list[int]]:
    """Per movable request, the other vehicles (positions in ``vcs``) that could pick it up
    sooner than its current plan does (``reach_bound`` below its planned wait); requests no
    other vehicle can reach sooner are not offered to the master, and each ``vc.movable``
    is narrowed to the offered ones. A heuristic that keeps the master small: a request
    could in principle also move to spare a detour, at a later pickup; those in ``keep``
    (the greedy insertion moved them) stay offered, to every other vehicle. With
    ``every`` (when ``PricingParams.vehicles_per_request`` does not bind: 0, or at
    least the fleet size) every movable request is offered to every other vehicle.
    ``table``: the epoch's :class:`~microtransit.dispatch.pricing.ReachTable` (built here
    if not given)."""
    out: dict[int, list[int]] = {}
    if table is None and not every and any(vc.movable for vc in vcs):
        table = ReachTable(vcs)
    for k, vc in enumerate(vcs):
        if not vc.movable:
            continue
        mov = set(vc.movable)
        states = vc.prefix_states(vc.keep)
        planned: dict[int, float] = {}
        for i, c in enumerate(vc.keep[:len(states) - 1]):
            if not c & 1 and c >> 1 in mov:
                planned[c >> 1] = states[i + 1][1] - vc.ctx.treq[c >> 1]
        kept = []
        for n in vc.movable:
            if every or n in keep:
                sooner = [k2 for k2 in range(len(vcs)) if k2 != k]
            else:
                assert table is not None
                mask = table.reach(n) < planned.get(n, -1.0) - 1e-6
                mask[k] = False
                sooner = np.flatnonzero(mask).tolist()
            if sooner:
                out[n] = sooner
                kept.append(n)
        vc.movable = tuple(kept)
    return out


def _column(rows: frozenset[int], vid: int, codes: Codes, cost: float) -> Column:
    """A master column: the route with the requests of ``rows`` it picks up."""
    return Column(vid, codes, cost, pending_in(codes, rows))


def _penalties(requests: RequestTable, t_epoch: float, pend: Sequence[int],
               params: DispatchParams, stats: DispatchStats) -> list[float]:
    """The penalty of leaving each pending request unserved; counts the capped ones in
    ``stats.penalty_capped``."""
    pens = []
    for n in pend:
        g, capped = penalty(t_epoch, float(requests.t_request[n]), params,
                            direct_s=float(requests.direct_s[n]))
        pens.append(g)
        stats.penalty_capped += capped
    return pens


def _incumbent(master: MasterProblem, vehicles: Sequence[VehicleState],
               vcs: Sequence[VehicleContext], ins_plans: Sequence[Codes],
               ins_costs: Sequence[float | None], progress: _Progress, rows: frozenset[int],
               ) -> Selection:
    """The best integer solution before column generation: keep every plan, or the greedy
    insertion's plans (added to ``master`` as columns); kept in ``progress.best``."""
    best = master.selection(progress.keep)
    progress.best = best
    # the greedy insertion solution: good first columns, and an integer solution the
    # final answer is never worse than
    ins_sel = dict(progress.keep)
    for k, (v, codes, cost) in enumerate(zip(vehicles, ins_plans, ins_costs, strict=True)):
        if cost is not None and codes != vcs[k].keep:
            col = _column(rows, v.vid, codes, cost)
            master.add([col])
            ins_sel[v.vid] = col
    insertion_best = master.selection(ins_sel)
    if insertion_best.objective < best.objective:
        best = progress.best = insertion_best
    return best


def _pricing_pools(vcs: Sequence[VehicleContext], pend: Sequence[int], movable: Sequence[int],
                   movers: dict[int, list[int]], k: int | None, table: ReachTable,
                   ) -> list[list[int]]:
    """Per vehicle, the requests pricing may add: the pending ones of :func:`pools`, and
    each movable request for its owner (to re-order) and the ``k`` vehicles of ``movers``
    that reach it sooner (by reach bound, ties by position)."""
    pool = pools(vcs, pend, k, table)
    owner = {n: pos for pos, vc in enumerate(vcs) for n in vc.movable}
    for n in movable:
        cands = np.asarray(movers[n], dtype=np.int64)  # ascending positions
        ranked = cands[ReachTable.order(table.reach(n)[cands])][:k].tolist()
        for pos in sorted([owner[n], *ranked]):
            pool[pos].append(n)
    return pool


class ColumnGenerationDispatcher:
    """RTDARS column-generation dispatcher (implements :class:`Dispatcher`).

    Parameters
    ----------
    params
        The epoch's limits and model parameters, with the pricing heuristic's search
        limits in ``params.pricing``.
    solver_factory
        Makes the :class:`LPSolver` of each epoch (HiGHS by default; tests inject failing
        solvers to exercise the fallback).
    clock
        Wall clock in seconds, for the time budget.
    """

    def __init__(
        self,
        params: DispatchParams | None = None,
        *,
        solver_factory: Callable[[], LPSolver] = HighsSolver,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.params = params if params is not None else DispatchParams()
        self.pricing = self.params.pricing
        self.solver_factory = solver_factory
        self.clock = clock
        self._day: Day | None = None
        self.last_duals: tuple[dict[int, float], dict[int, float]] | None = None
        self.last_columns: list[Column] = []
        # a vehicle's mandatory orderings depend only on its state (and the day's requests
        # and times): a vehicle on a long leg keeps the same state for several epochs
        self._orders: OrderCache = {}
        self._orders_next: OrderCache = {}
        # per vehicle id, the seconds its orderings, bases and pricing took last epoch:
        # what the shares are balanced on
        self._seconds: dict[int, float] = {}
        self._workers: PricingProcesses | None = None  # started by the first prepare
        self._gave_up = False  # the workers failed or were closed: not started again

    def prepare(self, day: DayContext) -> None:
        """Take the day (:meth:`Dispatcher.prepare`); forget the previous day's cached
        mandatory orderings and last duals and columns. With ``[dispatch.pricing]
        processes`` above 1, the first call starts the pricing workers, and every call
        gives them the day."""
        self._day = Day(day)
        self._orders = {}  # orderings computed on another day's requests and times
        self.last_duals, self.last_columns = None, []
        if self.pricing.processes > 1 and self._workers is None and not self._gave_up:
            self._workers = PricingProcesses(self.pricing.processes)
            weakref.finalize(self, self._workers.close)
        if self._workers is not None:
            self._workers.prepare(day, self.params)

    def __copy__(self) -> ColumnGenerationDispatcher:
        """A copy with the same settings and caches that prices in its own process only:
        the workers stay this dispatcher's, with this dispatcher's day (the service's
        quotes decide on a dry copy, gofs/wait_time.py)."""
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new._workers, new._gave_up = None, True
        return new

    def __getstate__(self) -> dict[str, object]:
        """What pickles: everything but the workers (the copy starts its own when it is
        prepared)."""
        state = dict(self.__dict__)
        state["_workers"] = None
        return state

    def close(self) -> None:
        """Stop the pricing workers, if any (they also end with this process); the
        dispatcher then prices in this process."""
        if self._workers is not None:
            self._workers.close()
            self._workers = None
        self._gave_up = True

    def dispatch(
        self,
        *,
        t_epoch: float,
        vehicles: Sequence[VehicleState],
        pending: Sequence[int],
    ) -> DispatchResult:
        """Plan one epoch by column generation, docs/design.md §5 (:meth:`Dispatcher.dispatch`).

        Never raises: on any error the epoch falls back to the best known integer solution,
        at worst every vehicle keeping its plan (§5.7, ``stats.status = "fallback"``).
        ``stats.solve_s`` is the epoch's wall time in seconds; :attr:`last_duals` and
        :attr:`last_columns` keep the final LP's duals and the generated columns.
        """
        day = prepared(self._day)
        t0 = self.clock()
        progress = _Progress()
        with collector_paused():
            try:
                pend = clean_pending(pending, vehicles)
                if not pend and not any(v.movable for v in vehicles):
                    return keep_plans(vehicles, DispatchStats(status="empty",
                                                              solve_s=self.clock() - t0))
                result = self._solve(day, t_epoch, list(vehicles), pend, t0, progress)
            except Exception as exc:  # the simulation must go on (docs/design.md §5)
                log.warning("dispatch at t=%.0f fell back: %s", t_epoch, exc)
                for rs in progress.theirs:
                    rs.settle()
                result = self._fallback(vehicles, progress, f"{type(exc).__name__}: {exc}")
        result.stats.solve_s = self.clock() - t0
        return result

    # ------------------------------------------------------------------------------------
    def _solve(self, day: Day, t_epoch: float, vehicles: list[VehicleState], pend: list[int],
               t0: float, progress: _Progress) -> DispatchResult:
        """One epoch: first columns, column generation, then the MIP over the columns.

        ``progress`` is filled as the epoch goes, so the fallback can use what was built.
        """
        P, opts = self.params, self.pricing
        stats = progress.stats
        ctx = day.context(P, vehicles)
        pens = _penalties(day.requests, t_epoch, pend, P, stats)
        vcs = [ctx.vehicle(v) for v in vehicles]
        # the vehicles' shares: the workers begin their orderings while this process
        # inserts greedily
        mine, theirs = self._shares(vehicles, vcs, day)
        progress.theirs = theirs
        table = ReachTable(vcs)  # the epoch's ETA table, for every bound below
        # the greedy insertion solution (with its relocate pass over every movable
        # request): good first columns, and an integer solution the final answer is never
        # worse than; the requests it moves stay movable in the master
        ins_plans, ins_costs, ins_assigned = greedy_insertion(
            vcs, pend, dict(zip(pend, pens, strict=True)) if P.penalty_rule == "service"
            else None, movable=any(vc.movable for vc in vcs), table=table,
            vehicles_per_request=P.insertion_vehicles_per_request or None,
            relocate_sooner=P.relocate_to == "sooner")
        pend_set = set(pend)
        every = not opts.vehicles_per_request or opts.vehicles_per_request >= len(vcs)
        movers = worth_moving(vcs, keep={n for n in ins_assigned if n not in pend_set},
                              every=every, table=table)
        movable = sorted(movers)
        master = MasterProblem(pend, [v.vid for v in vehicles], pens, self.solver_factory(),
                               movable)
        progress.master = master
        rows = frozenset(pend) | frozenset(movable)
        self._initial_columns(vehicles, vcs, master, progress, rows, every, mine, theirs)
        best = _incumbent(master, vehicles, vcs, ins_plans, ins_costs, progress, rows)

        budget = P.time_limit_s
        cg_deadline = t0 + max(budget - P.mip_time_limit_s, 0.5 * budget)
        pool = _pricing_pools(vcs, pend, movable, movers, opts.vehicles_per_request or None,
                              table)
        converged, pi, mu = self._generate_columns(master, vehicles, pool, rows, cg_deadline,
                                                   stats, mine, theirs)
        self._orders = self._orders_next  # only states seen this epoch can come back
        spent = mine.seconds()
        for rs in theirs:
            spent.update(rs.seconds())
        self._seconds = {vehicles[k].vid: t for k, t in spent.items()}
        if self._workers is not None and not self._workers.alive:
            stats.fallback_reason = f"{PRICED_HERE} ({self._workers.why})"
            self._workers = None  # recorded once: every later epoch is priced here too
            self._gave_up = True
        stats.lp_iterations = master.lp_iterations
        stats.columns = len(master.columns)
        self.last_duals = (pi, mu)
        self.last_columns = list(master.columns)

        status, sel = self._final_selection(master, best, progress, t0 + budget)
        stats.objective = sel.objective
        stats.status = "optimal" if converged and status == "optimal" else "time_limit"
        return self._result(vehicles, sel, stats)

    def _shares(self, vehicles: Sequence[VehicleState], vcs: Sequence[VehicleContext],
                day: Day) -> tuple[Share, list[RemoteShare]]:
        """The epoch's shares of the vehicles: this process's, and one per live pricing
        worker (started with the vehicles' states), balanced on the seconds each vehicle
        took last epoch. Only how long the epoch takes depends on them."""
        workers = self._workers
        parts = workers.parts if workers is not None else 1
        self._orders_next = {}
        positions = list(range(len(vehicles)))
        if parts > 1:
            split_up = split([self._seconds.get(v.vid, 0.0) for v in vehicles], parts)
        else:
            split_up = [positions]

        def local(ks: Sequence[int]) -> Share:
            return Share(day, self.params, {k: vcs[k] for k in ks},
                         {k: vehicles[k] for k in ks}, self._orders, self._orders_next,
                         self.clock)

        remote = []
        if workers is not None:
            for j, ks in enumerate(split_up[1:]):
                rs = RemoteShare(workers, j, ks, local)
                rs.start(vehicles)
                remote.append(rs)
        return local(split_up[0]), remote

    def _initial_columns(self, vehicles: Sequence[VehicleState],
                         vcs: Sequence[VehicleContext], master: MasterProblem,
                         progress: _Progress, rows: frozenset[int], every: bool,
                         mine: Share, theirs: Sequence[RemoteShare]) -> None:
        """Per position, the base routes of pricing, each also a first column of
        ``master``: keep the plan, the cheapest orderings of the mandatory visits, and the
        plan without its movable requests (each share computes its own). Records each
        "keep the plan" column in ``progress.keep``."""
        removal = None if every else REMOVAL_BASES
        for rs in theirs:
            rs.send_bases({k: vcs[k].movable for k in rs.positions}, removal)
        got = mine.bases({k: vcs[k].movable for k in mine.vcs}, removal)
        for rs in theirs:
            got += rs.bases()
        got.sort(key=lambda g: g[0])
        first: list[Column] = []
        for k, keep_cost, why, vb in got:
            v = vehicles[k]
            if why:
                log.warning("vehicle %d: current plan infeasible (%s)", v.vid, why)
            progress.keep[v.vid] = _column(rows, v.vid, vcs[k].keep, keep_cost)
            first += [_column(rows, v.vid, codes, cost) for cost, codes in vb]
        master.add(first)  # one call: the same columns in the same order as vehicle by vehicle

    def _generate_columns(self, master: MasterProblem, vehicles: Sequence[VehicleState],
                          pool: list[list[int]], rows: frozenset[int], deadline: float,
                          stats: DispatchStats, mine: Share, theirs: Sequence[RemoteShare],
                          ) -> tuple[bool, dict[int, float], dict[int, float]]:
        """Loop LP -> pricing until no new column, ``max_cg_iterations`` or ``deadline``.

        Each vehicle is priced by its share, from its bases and the columns the LP uses;
        the new columns join the master in vehicle order. Returns (converged, the last
        duals of the requests, of the vehicles).
        """
        P = self.params
        pos = {v.vid: k for k, v in enumerate(vehicles)}
        known: dict[int, set[Codes]] = {k: set() for k in range(len(vehicles))}
        for c in master.columns:
            known[pos[c.vid]].add(c.codes)
        rows_sorted = sorted(rows)
        pools = dict(enumerate(pool))
        mine.start_pricing(rows_sorted, pools, known)
        for rs in theirs:
            rs.start_pricing(rows_sorted, pools, known)
        pi: dict[int, float] = {}
        mu: dict[int, float] = {}
        while True:
            now = self.clock()
            if stats.cg_iterations >= P.max_cg_iterations or now >= deadline:
                return False, pi, mu
            _obj, pi, mu, values = master.solve_lp(deadline - now)
            stats.cg_iterations += 1
            used: dict[int, list[tuple[float, Codes]]] = {}
            for c, y in zip(master.columns, values, strict=True):
                if y > 1e-6:
                    used.setdefault(pos[c.vid], []).append((c.cost, c.codes))
            left = max(deadline - self.clock(), 0.0)
            for rs in theirs:
                ks = rs.positions
                rs.send_price(pi, {vehicles[k].vid: mu[vehicles[k].vid] for k in ks},
                              {k: used[k] for k in ks if k in used}, deadline, left)
            priced, _cut = mine.price(pi, mu, used, deadline)
            for rs in theirs:
                priced += rs.price()[0]
            priced.sort(key=lambda kc: kc[0])
            new = [c for _k, cols in priced for c in cols]
            if not new:
                return True, pi, mu
            master.add(new)
            for c in new:
                known[pos[c.vid]].add(c.codes)

    def _final_selection(self, master: MasterProblem, best: Selection, progress: _Progress,
                         end: float) -> tuple[str, Selection]:
        """The MIP over the generated columns, started from the better of the master's
        greedy selection and ``best``, within the time left before ``end``; a time-out
        incumbent worse than that start is replaced by it. Returns (status, selection)."""
        start = master.greedy(progress.keep)
        if best.objective < start.objective:
            start = best
        progress.best = start
        remaining = end - self.clock()
        mip_limit = max(min(self.params.mip_time_limit_s, remaining), 0.05)
        if self.params.master_split == "components":
            status, sel, parts = master.solve_mip_by_components(mip_limit, start,
                                                                self.solver_factory)
            log.debug("final MIP in %d independent parts", parts)
        else:
            status, sel = master.solve_mip(mip_limit, start)
        if sel.objective > start.objective + 1e-6:  # a time-out incumbent worse than greedy
            sel, status = start, "time_limit"
        progress.best = sel
        return status, sel

    def _result(self, vehicles: Sequence[VehicleState], sel: Selection,
                stats: DispatchStats) -> DispatchResult:
        plans: dict[int, tuple[Visit, ...]] = {}
        assigned: dict[int, int] = {}
        for v in vehicles:
            col = sel.chosen[v.vid]
            plans[v.vid] = decode_all(col.codes)
            for n in col.requests:
                assigned[n] = v.vid
        return DispatchResult(plans, dict(sorted(assigned.items())), stats)

    def _fallback(self, vehicles: Sequence[VehicleState], progress: _Progress,
                  reason: str) -> DispatchResult:
        stats = progress.stats
        stats.status = "fallback"
        stats.fallback_reason = reason
        master = progress.master
        if master is not None:
            stats.columns = len(master.columns)
            stats.lp_iterations = master.lp_iterations
            try:
                sel = progress.best
                if len(progress.keep) == len(vehicles):
                    greedy = master.greedy(progress.keep)
                    if sel is None or greedy.objective < sel.objective:
                        sel = greedy
                if sel is not None:
                    stats.objective = sel.objective
                    return self._result(vehicles, sel, stats)
            except Exception as exc:  # even the fallback's own search must not stop a run
                log.warning("dispatch fallback: no integer solution from columns: %s", exc)
        return keep_plans(vehicles, stats)
