"""Greedy insertion dispatch, the baseline of MATSim DRT and FleetPy.

Each pending request, in order of request time, goes to the vehicle and the (pickup,
drop-off) positions that add the least to that vehicle's route cost ``c_r``; the order of
the visits already planned is never changed. A request with no feasible insertion stays
pending. Like the column-generation dispatcher it never raises into the simulation.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence

from microtransit.config import DispatchParams
from microtransit.dispatch._common import ListsCache, clean_pending, context, keep_plans
from microtransit.dispatch.master import penalty
from microtransit.dispatch.pricing import reach_bound
from microtransit.dispatch.routes import Codes, VehicleContext, decode_all
from microtransit.dispatch.types import (
    DispatchResult,
    DispatchStats,
    FloatArray,
    RequestTable,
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
        self._cache = ListsCache()

    def dispatch(
        self,
        *,
        t_epoch: float,
        vehicles: Sequence[VehicleState],
        pending: Sequence[int],
        requests: RequestTable,
        times: FloatArray,
    ) -> DispatchResult:
        t0 = self.clock()
        try:
            pend = clean_pending(pending, vehicles)
            if not pend:
                result = keep_plans(vehicles, DispatchStats(status="empty"))
            else:
                result = self._insert(t_epoch, vehicles, pend, requests, times)
        except Exception as exc:  # the simulation must go on (DESIGN 1.5)
            log.warning("insertion dispatch at t=%.0f fell back: %s", t_epoch, exc)
            result = keep_plans(vehicles, DispatchStats(
                status="fallback", fallback_reason=f"{type(exc).__name__}: {exc}"))
        result.stats.solve_s = self.clock() - t0
        return result

    def _insert(self, t_epoch: float, vehicles: Sequence[VehicleState], pend: list[int],
                requests: RequestTable, times: FloatArray) -> DispatchResult:
        P = self.params
        ctx = context(self._cache, requests, times, P, vehicles)
        vcs = [ctx.vehicle(v) for v in vehicles]
        plans, costs, assigned = greedy_insertion(vcs, pend)
        stats = DispatchStats(status="optimal")
        unserved = 0.0
        for n in pend:
            if n not in assigned:
                g, capped = penalty(t_epoch, ctx.treq[n], P)
                unserved += g
                stats.penalty_capped += capped
        stats.objective = sum(c for c in costs if c is not None) + unserved
        out = {v.vid: decode_all(p) for v, p in zip(vehicles, plans, strict=True)}
        vid_of = {n: vehicles[k].vid for n, k in assigned.items()}
        return DispatchResult(out, dict(sorted(vid_of.items())), stats)


def greedy_insertion(vcs: Sequence[VehicleContext], pend: Sequence[int],
                     ) -> tuple[list[Codes], list[float | None], dict[int, int]]:
    """Insert each pending request (by request time, then index) where it adds least cost.

    Returns the routes, their costs (None for a vehicle whose current plan is infeasible:
    nothing is inserted into it) and ``request -> vehicle position in vcs``.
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
    for n in sorted(pend, key=lambda m: (treq[m], m)):
        best: tuple[float, int, int, int] | None = None
        # a vehicle adds at least reach_bound to its cost (triangle inequality): the
        # vehicles are tried nearest first, and those that cannot beat (or tie) the best
        # insertion so far are skipped. The winner is the same as trying them all.
        for lb, k in sorted((reach_bound(vc, n), k) for k, vc in enumerate(vcs)):
            if best is not None and lb > best[0] + 1e-6:
                break
            vc = vcs[k]
            base = costs[k]
            if base is None:
                continue
            ins = vc.insertions(plans[k], n)
            if ins:
                c, i, j = ins[0]
                cand = (c - base, k, i, j)
                if best is None or cand < best:
                    best = cand
        if best is None:
            continue
        _, k, i, j = best
        codes = plans[k]
        plans[k] = (*codes[:i], 2 * n, *codes[i:j], 2 * n + 1, *codes[j:])
        costs[k] = vcs[k].run(plans[k])
        assigned[n] = k
    return plans, costs, assigned
