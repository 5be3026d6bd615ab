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
from microtransit.dispatch.pricing import (
    CandidateScores,
    PricingMemo,
    ReachTable,
    pools,
    price_vehicle,
)
from microtransit.dispatch.routes import (
    Codes,
    VehicleContext,
    decode_all,
    evaluate_route,
    pending_in,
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


def _state_key(v: VehicleState) -> tuple[object, ...]:
    """Everything of a vehicle's state that its route evaluation depends on."""
    otimes = None if v.origin_times is None else np.asarray(v.origin_times,
                                                            dtype=np.float64).tobytes()
    return (v.origin_stop, v.t_ready, v.onboard, v.plan, otimes,
            tuple(sorted(v.ride_allow.items())), v.seats, v.wheelchair_places, v.end_by,
            v.end_stop, tuple(sorted(v.pickup_by.items())))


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
        self._orders: dict[tuple[object, ...], list[tuple[float, Codes]]] = {}

    def prepare(self, day: DayContext) -> None:
        """Take the day (:meth:`Dispatcher.prepare`); forget the previous day's cached
        mandatory orderings and last duals and columns."""
        self._day = Day(day)
        self._orders = {}  # orderings computed on another day's requests and times
        self.last_duals, self.last_columns = None, []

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
        bases = self._initial_columns(day, vehicles, vcs, master, progress, rows, every)
        best = _incumbent(master, vehicles, vcs, ins_plans, ins_costs, progress, rows)

        budget = P.time_limit_s
        cg_deadline = t0 + max(budget - P.mip_time_limit_s, 0.5 * budget)
        pool = _pricing_pools(vcs, pend, movable, movers, opts.vehicles_per_request or None,
                              table)
        converged, pi, mu = self._generate_columns(master, vehicles, vcs, bases, pool, rows,
                                                   cg_deadline, stats)
        stats.lp_iterations = master.lp_iterations
        stats.columns = len(master.columns)
        self.last_duals = (pi, mu)
        self.last_columns = list(master.columns)

        status, sel = self._final_selection(master, best, progress, t0 + budget)
        stats.objective = sel.objective
        stats.status = "optimal" if converged and status == "optimal" else "time_limit"
        return self._result(vehicles, sel, stats)

    def _initial_columns(self, day: Day, vehicles: Sequence[VehicleState],
                         vcs: Sequence[VehicleContext], master: MasterProblem,
                         progress: _Progress, rows: frozenset[int], every: bool,
                         ) -> dict[int, list[tuple[float, Codes]]]:
        """Per vehicle, the base routes of pricing, each also a first column of ``master``:
        keep the plan, the cheapest orderings of the mandatory visits, and the plan without
        its movable requests. Records each "keep the plan" column in ``progress.keep``."""
        opts = self.pricing
        bases: dict[int, list[tuple[float, Codes]]] = {}
        orders_next: dict[tuple[object, ...], list[tuple[float, Codes]]] = {}
        first: list[Column] = []
        for v, vc in zip(vehicles, vcs, strict=True):
            keep_cost = self._keep_cost(day, v, vc)
            progress.keep[v.vid] = _column(rows, v.vid, vc.keep, keep_cost)
            okey = _state_key(v)
            orders = orders_next[okey] = self._mandatory_orderings(vc, okey)
            vb = [(keep_cost, vc.keep)]
            vb += [o for o in orders[:opts.ordering_bases] if o[1] != vc.keep]
            vb += without_movable(vc, vc.movable, None if every else REMOVAL_BASES)
            bases[v.vid] = vb
            first += [_column(rows, v.vid, codes, cost) for cost, codes in vb]
        master.add(first)  # one call: the same columns in the same order as vehicle by vehicle
        self._orders = orders_next  # only states seen this epoch can come back
        return bases

    def _keep_cost(self, day: Day, v: VehicleState, vc: VehicleContext) -> float:
        """The cost of keeping the vehicle's plan; an infeasible plan (an inconsistent
        state) is kept anyway, priced as it is, with a warning."""
        keep_cost = vc.run(vc.keep)
        if keep_cost is None:
            ev = evaluate_route(v, v.plan, day.requests, day.times, self.params)
            log.warning("vehicle %d: current plan infeasible (%s)", v.vid, ev.reason)
            keep_cost = ev.cost
        return keep_cost

    def _mandatory_orderings(self, vc: VehicleContext, okey: tuple[object, ...],
                             ) -> list[tuple[float, Codes]]:
        """The cheapest orderings of the vehicle's mandatory visits (cached by state key
        ``okey`` from the last epoch); when the enumeration hits its node limit, the
        relocate search's improvement of the plan is added."""
        orders_hit = self._orders.get(okey)
        if orders_hit is not None:
            return orders_hit
        orders, complete = vc.orderings(self.pricing.ordering_node_limit,
                                        self.pricing.ordering_bases)
        if not complete and vc.run(vc.keep) is not None:
            better = vc.improve(vc.keep)
            if better is not None:
                orders = sorted({*orders, better})
        return orders

    def _generate_columns(self, master: MasterProblem, vehicles: Sequence[VehicleState],
                          vcs: Sequence[VehicleContext],
                          bases: dict[int, list[tuple[float, Codes]]], pool: list[list[int]],
                          rows: frozenset[int], deadline: float, stats: DispatchStats,
                          ) -> tuple[bool, dict[int, float], dict[int, float]]:
        """Loop LP -> pricing until no new column, ``max_cg_iterations`` or ``deadline``.

        Each vehicle is priced from its bases and the columns the LP uses. Returns
        (converged, the last duals of the requests, of the vehicles).
        """
        P, opts = self.params, self.pricing
        known: dict[int, set[Codes]] = {v.vid: set() for v in vehicles}
        for c in master.columns:
            known[c.vid].add(c.codes)
        memo: PricingMemo = {}
        # each vehicle's candidate scores (cost bounds, proximity): the same every round
        scores = {v.vid: CandidateScores(vc, vc.keep) for v, vc in zip(vehicles, vcs,
                                                                      strict=True)}
        pi: dict[int, float] = {}
        mu: dict[int, float] = {}
        rows_sorted = sorted(rows)
        while True:
            now = self.clock()
            if stats.cg_iterations >= P.max_cg_iterations or now >= deadline:
                return False, pi, mu
            _obj, pi, mu, values = master.solve_lp(deadline - now)
            stats.cg_iterations += 1
            new: list[Column] = []
            used: dict[int, list[tuple[float, Codes]]] = {v.vid: [] for v in vehicles}
            for c, y in zip(master.columns, values, strict=True):
                if y > 1e-6:
                    used[c.vid].append((c.cost, c.codes))
            for v, vc, vpool in zip(vehicles, vcs, pool, strict=True):
                if not vpool:  # nothing it may add: price_vehicle would find no candidate
                    continue
                vbases = bases[v.vid] + sorted(used[v.vid])
                new += price_vehicle(vc, vbases, rows_sorted, pi, mu[v.vid], P, opts,
                                     known[v.vid], memo, vpool, scores[v.vid])
                if self.clock() >= deadline:
                    break
            if not new:
                return True, pi, mu
            master.add(new)
            for c in new:
                known[c.vid].add(c.codes)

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
