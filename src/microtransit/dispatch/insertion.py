"""Greedy insertion dispatch, the baseline of MATSim DRT and FleetPy.

Each pending request, in order of request time, goes to the vehicle and the (pickup,
drop-off) positions that add the least to that vehicle's route cost ``c_r``; the order of
the visits already planned is never changed. A request with no feasible insertion stays
pending. Like the column-generation dispatcher it never raises into the simulation.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from microtransit.config import DispatchParams
from microtransit.dispatch._common import (
    Day,
    clean_pending,
    collector_paused,
    keep_plans,
    prepared,
)
from microtransit.dispatch.master import penalty
from microtransit.dispatch.pricing import InsertionBounds, ReachTable, cost_bound
from microtransit.dispatch.routes import Codes, VehicleContext, decode_all
from microtransit.dispatch.types import (
    DayContext,
    DispatchResult,
    DispatchStats,
    VehicleState,
)

log = logging.getLogger("microtransit")


class InsertionDispatcher:
    """Cheapest-insertion dispatcher (implements :class:`Dispatcher`).

    ``stats.status`` is "optimal" when the pass completed (it is a heuristic: no
    optimality is claimed), "empty" without pending requests, "fallback" on an error.
    """

    def __init__(self, params: DispatchParams | None = None, *,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.params = params if params is not None else DispatchParams()
        self.clock = clock
        self._day: Day | None = None

    def prepare(self, day: DayContext) -> None:
        """Take the day (:meth:`Dispatcher.prepare`)."""
        self._day = Day(day)

    def dispatch(
        self,
        *,
        t_epoch: float,
        vehicles: Sequence[VehicleState],
        pending: Sequence[int],
    ) -> DispatchResult:
        """Insert the pending requests greedily (:meth:`Dispatcher.dispatch`); never raises:
        on an error every vehicle keeps its plan (``stats.status = "fallback"``)."""
        day = prepared(self._day)
        t0 = self.clock()
        try:
            pend = clean_pending(pending, vehicles)
            if not pend and not any(v.movable for v in vehicles):
                result = keep_plans(vehicles, DispatchStats(status="empty"))
            else:
                with collector_paused():  # a quarter of the CPU at 10x (docs/dispatch.md)
                    result = self._insert(day, t_epoch, vehicles, pend)
        except Exception as exc:  # the simulation must go on (docs/design.md §5)
            log.warning("insertion dispatch at t=%.0f fell back: %s", t_epoch, exc)
            result = keep_plans(vehicles, DispatchStats(
                status="fallback", fallback_reason=f"{type(exc).__name__}: {exc}"))
        result.stats.solve_s = self.clock() - t0
        return result

    def _insert(self, day: Day, t_epoch: float, vehicles: Sequence[VehicleState],
                pend: list[int]) -> DispatchResult:
        P = self.params
        ctx = day.context(P, vehicles)
        vcs = [ctx.vehicle(v) for v in vehicles]
        pens = {n: penalty(t_epoch, ctx.treq[n], P, direct_s=float(day.requests.direct_s[n]))
                for n in pend}
        plans, costs, assigned = greedy_insertion(
            vcs, pend, {n: g for n, (g, _) in pens.items()} if P.penalty_rule == "service"
            else None, movable=any(v.movable for v in vehicles),
            vehicles_per_request=P.insertion_vehicles_per_request or None,
            relocate_sooner=P.relocate_to == "sooner")
        stats = DispatchStats(status="optimal")
        unserved = 0.0
        for n in pend:
            if n not in assigned:
                g, capped = pens[n]
                unserved += g
                stats.penalty_capped += capped
        stats.objective = sum(c for c in costs if c is not None) + unserved
        out = {v.vid: decode_all(p) for v, p in zip(vehicles, plans, strict=True)}
        vid_of = {n: vehicles[k].vid for n, k in assigned.items()}
        return DispatchResult(out, dict(sorted(vid_of.items())), stats)


def greedy_insertion(vcs: Sequence[VehicleContext], pend: Sequence[int],
                     penalties: Mapping[int, float] | None = None, *, movable: bool = False,
                     table: ReachTable | None = None, vehicles_per_request: int | None = None,
                     relocate_sooner: bool = False,
                     ) -> tuple[list[Codes], list[float | None], dict[int, int]]:
    """Insert each pending request (by request time, then index) where it adds least cost.

    With ``penalties`` (the service rule's ``g_n``), a request whose cheapest insertion
    adds at least its penalty stays pending, as the master would leave it; without, every
    request with a feasible insertion is inserted (the paper's baseline).
    With ``movable``, a relocate pass follows (:func:`reassign_pass`). ``table``: the
    epoch's :class:`~microtransit.dispatch.pricing.ReachTable` (built here if not given).
    ``vehicles_per_request`` (a heuristic; None = all, exact) limits each request to the
    vehicles with the smallest cost bounds; ``relocate_sooner`` (a heuristic) the relocate
    pass to the vehicles that reach a request's pickup sooner than its plan does.
    Returns the routes, their costs (None for a vehicle whose current plan is infeasible:
    nothing is inserted into it) and ``request -> vehicle position in vcs`` (the pending
    requests inserted, and the movable ones moved).
    """
    plans: list[Codes] = [vc.keep for vc in vcs]
    costs: list[float | None] = [vc.run(vc.keep) for vc in vcs]
    for vc, c in zip(vcs, costs, strict=True):
        if c is None:
            log.warning("vehicle %d: current plan infeasible; no insertion into it", vc.vid)
    assigned: dict[int, int] = {}
    if not vcs:
        return plans, costs, assigned
    treq = vcs[0].ctx.treq
    table = table if table is not None else ReachTable(vcs)
    empty = table.free.copy()  # vehicles whose route is still empty
    route_bounds = InsertionBounds(vcs, plans, table)
    for n in sorted(pend, key=lambda m: (treq[m], m)):
        # a vehicle adds at least cost_bound to its cost (triangle inequality): the
        # vehicles are tried by that bound, and those that cannot beat (or tie) the best
        # insertion so far, or the penalty, are skipped. The winner is the same as trying
        # them all.
        cutoff = penalties[n] if penalties is not None else math.inf
        best = best_insertion(vcs, plans, costs, n, table=table, cutoff=cutoff, empty=empty,
                              nearest=vehicles_per_request, route_bounds=route_bounds)
        if best is None or best[0] >= cutoff:
            continue
        _, k, i, j = best
        codes = plans[k]
        plans[k] = (*codes[:i], 2 * n, *codes[i:j], 2 * n + 1, *codes[j:])
        costs[k] = vcs[k].run(plans[k])
        route_bounds.update(k, plans[k])
        empty[k] = False
        assigned[n] = k
    if movable:
        assigned.update(reassign_pass(vcs, plans, costs, table, empty, vehicles_per_request,
                                      sooner=relocate_sooner, route_bounds=route_bounds))
    return plans, costs, assigned


def best_insertion(vcs: Sequence[VehicleContext], plans: Sequence[Codes],
                   costs: Sequence[float | None], n: int, skip: int = -1, *,
                   table: ReachTable | None = None, cutoff: float = math.inf,
                   empty: np.ndarray | None = None, nearest: int | None = None,
                   allowed: np.ndarray | None = None,
                   route_bounds: InsertionBounds | None = None,
                   ) -> tuple[float, int, int, int] | None:
    """The cheapest insertion of ``n`` over the vehicles (not ``skip``):
    ``(added cost, vehicle position, i, j)``, ties to the lower position.

    With ``table`` (the epoch's :class:`~microtransit.dispatch.pricing.ReachTable`) the
    bounds of all vehicles come from it at once (the same values). Vehicles whose bound is
    above ``cutoff`` are not tried: the result is then exact whenever the cheapest
    insertion adds less than ``cutoff`` (what a caller that rejects anything from
    ``cutoff`` up needs), else it may be None or a costlier insertion. ``empty`` (with
    ``table``) marks the vehicles whose route is empty and who carry no one: their
    insertions are priced at once (:meth:`ReachTable.empty_route_costs`, the same values),
    the cheapest of them starts the search, and only the others are scanned. ``nearest``
    (with ``table``; a heuristic) tries only that many vehicles of smallest bound;
    ``allowed`` (with ``table``) only the vehicles it marks. ``route_bounds`` (with
    ``table``; the routes' :class:`~microtransit.dispatch.pricing.InsertionBounds`, up to
    date with ``plans``) ranks the vehicles by its tighter bounds instead (the same
    result: a vehicle is skipped only when it cannot beat or tie the best insertion).
    """
    best: tuple[float, int, int, int] | None = None
    rows = route_bounds if table is not None else None  # the vehicles' position bounds
    if table is not None:
        best, ranked = _ranked(table, n, skip, cutoff, empty, nearest, allowed,
                               route_bounds)
    else:
        ranked = sorted((cost_bound(vc, n), k) for k, vc in enumerate(vcs))
    for lb, k in ranked:
        # the same float slack as between equal costs: a bound is exact arithmetic's
        if lb > cutoff + 1e-6 or (best is not None and lb > best[0] + 1e-6):
            break
        base = costs[k]
        if k == skip or base is None:
            continue
        # positions that cannot beat the best so far (or the cutoff) are not scanned
        beat = min(best[0] if best is not None else math.inf, cutoff)
        pos = None if rows is None else rows.row(n, k, len(plans[k]) + 1)
        ins = vcs[k].cheapest_insertion(plans[k], n, beat, pos)
        if ins is not None:
            c, i, j = ins
            cand = (c - base, k, i, j)
            if best is None or cand < best:
                best = cand
    return best


def _ranked(table: ReachTable, n: int, skip: int, cutoff: float, empty: np.ndarray | None,
            nearest: int | None, allowed: np.ndarray | None,
            route_bounds: InsertionBounds | None,
            ) -> tuple[tuple[float, int, int, int] | None, list[tuple[float, int]]]:
    """:func:`best_insertion`'s start with ``table``: the cheapest insertion into an empty
    route (or None), and the other vehicles to try as ``(bound, position)`` in the order
    to try them (with ``route_bounds``, only those whose bound lets them beat or tie the
    cutoff and that insertion: the loop would stop at the first of the others)."""
    best: tuple[float, int, int, int] | None = None
    bounds = table.cost(n)
    # without ``nearest`` the vehicles are ranked by route_bounds alone: no sort here
    by_bound = route_bounds is None or nearest is not None
    order = ReachTable.order(bounds) if by_bound else np.arange(len(bounds))
    if nearest is not None and nearest < len(order):
        if empty is not None:
            empty = empty & np.isin(np.arange(len(order)), order[:nearest])
        order = order[:nearest]
    if allowed is not None:
        order = order[allowed[order]]
        if empty is not None:
            empty = empty & allowed
    if empty is not None and empty.any():
        idle = empty.copy()
        if 0 <= skip < len(idle):
            idle[skip] = False
        if idle.any():
            added = np.where(idle, table.empty_route_costs(n), np.inf)
            k0 = int(np.argmin(added))  # the first of equal minima: the lower position
            if np.isfinite(added[k0]):
                best = (float(added[k0]), k0, 0, 0)
        order = order[~empty[order]]
    ranks = bounds[order]
    if route_bounds is not None:
        # only the vehicles the loop below would reach (it stops past the cutoff
        # and past the best so far)
        reach = min(cutoff, best[0]) if best is not None else cutoff
        order = order[ranks <= reach + 1e-6]
        ranks = route_bounds.vehicle_bounds(n, order)
        near = ranks <= reach + 1e-6
        order, ranks = order[near], ranks[near]
        by = np.argsort(ranks, kind="stable")
        order, ranks = order[by], ranks[by]
    ranked = list(zip(ranks.tolist(), order.tolist(), strict=True))
    return best, ranked


def reassign_pass(vcs: Sequence[VehicleContext], plans: list[Codes],
                  costs: list[float | None], table: ReachTable | None = None,
                  empty: np.ndarray | None = None, nearest: int | None = None, *,
                  sooner: bool = False, route_bounds: InsertionBounds | None = None,
                  ) -> dict[int, int]:
    """Move each movable request (by request time) to another vehicle when taking it out
    of its route and inserting it at its cheapest place elsewhere lowers the total cost.

    With ``sooner`` (a heuristic) a request is tried only on the vehicles whose
    ``reach_bound`` is below its planned pickup in its current route (the master's
    movers, :func:`~microtransit.dispatch.cg.worth_moving`): a move that would pick it up
    later only to spare a detour is not looked for. ``route_bounds``: as for
    :func:`best_insertion` (kept up to date here).

    Changes ``plans`` and ``costs`` in place; returns ``request -> new vehicle position``.
    """
    moved: dict[int, int] = {}
    owner = {n: k for k, vc in enumerate(vcs) for n in vc.movable}
    treq = vcs[0].ctx.treq if vcs else []
    for n in sorted(owner, key=lambda m: (treq[m], m)):
        k = owner[n]
        cost_k = costs[k]
        if cost_k is None or 2 * n not in plans[k]:
            continue
        rest = tuple(c for c in plans[k] if c >> 1 != n)
        cost_rest = vcs[k].run(rest)
        if cost_rest is None:
            continue
        saving = cost_k - cost_rest
        allowed = None
        if sooner:
            if table is None:
                table = ReachTable(vcs)
            states = vcs[k].prefix_states(plans[k])
            i_pick = plans[k].index(2 * n)
            if i_pick + 1 >= len(states):
                continue
            planned_wait = states[i_pick + 1][1] - vcs[k].ctx.treq[n]
            allowed = table.reach(n) < planned_wait - 1e-6
            allowed[k] = False
            if not allowed.any():
                continue
        best = best_insertion(vcs, plans, costs, n, skip=k, table=table,
                              cutoff=saving - 1e-6, empty=empty, nearest=nearest,
                              allowed=allowed, route_bounds=route_bounds)
        if best is None or best[0] >= saving - 1e-6:
            continue
        _, k2, i, j = best
        codes = plans[k2]
        plans[k2] = (*codes[:i], 2 * n, *codes[i:j], 2 * n + 1, *codes[j:])
        costs[k2] = vcs[k2].run(plans[k2])
        plans[k], costs[k] = rest, cost_rest
        if route_bounds is not None:
            route_bounds.update(k2, plans[k2])
            route_bounds.update(k, rest)
        if empty is not None:
            empty[k2] = False
            empty[k] = not rest and not vcs[k].onboard
        owner[n] = k2
        moved[n] = k2
    return moved
