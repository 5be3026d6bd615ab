"""Brute force for tiny instances: every feasible route of every vehicle, every assignment.

Independent of the pricing search: routes are all precedence-respecting orders of the
mandatory visits plus the visits of every subset of the pending requests, judged by
:func:`evaluate_route`.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from itertools import combinations

from microtransit.config import DispatchParams
from microtransit.dispatch.master import penalty
from microtransit.dispatch.routes import evaluate_route
from microtransit.dispatch.types import FloatArray, RequestTable, VehicleState, Visit


def orders(visits: list[Visit], picked: frozenset[int], load: int, pax: Sequence[int],
           cap: int) -> Iterator[list[Visit]]:
    """Every order of ``visits`` with each pickup before its drop-off (prefix load <= cap)."""
    if not visits:
        yield []
        return
    for k, v in enumerate(visits):
        if not v.pickup and v.request not in picked:
            continue
        new_load = load + (pax[v.request] if v.pickup else -pax[v.request])
        if new_load > cap:
            continue
        rest = visits[:k] + visits[k + 1:]
        nxt = picked | {v.request} if v.pickup else picked
        for tail in orders(rest, nxt, new_load, pax, cap):
            yield [v, *tail]


def all_routes(v: VehicleState, pending: Sequence[int], req: RequestTable, times: FloatArray,
               params: DispatchParams) -> list[tuple[float, tuple[int, ...], tuple[Visit, ...]]]:
    """(cost, pending requests served, visits) of every feasible route of ``v``."""
    onboard = frozenset(n for n, _ in v.onboard)
    mandatory = list(v.plan)
    pax = [int(p) for p in req.passengers]
    load0 = sum(pax[n] for n in onboard)
    out = []
    for k in range(len(pending) + 1):
        for sub in combinations(sorted(pending), k):
            visits = mandatory + [Visit(n, True) for n in sub] + [Visit(n, False) for n in sub]
            for seq in orders(visits, onboard, load0, pax, params.capacity):
                ev = evaluate_route(v, seq, req, times, params)
                if ev.feasible:
                    out.append((ev.cost, sub, tuple(seq)))
    return out


def optimum(vehicles: Sequence[VehicleState], pending: Sequence[int], req: RequestTable,
            times: FloatArray, params: DispatchParams, t_epoch: float,
            routes: Sequence[list[tuple[float, tuple[int, ...], tuple[Visit, ...]]]] | None = None,
            ) -> float:
    """The optimal objective of Model 1 over all feasible routes (two vehicles)."""
    assert len(vehicles) == 2
    g = {n: penalty(t_epoch, float(req.t_request[n]), params,
                    direct_s=float(req.direct_s[n]))[0] for n in pending}
    if routes is None:
        routes = [all_routes(v, pending, req, times, params) for v in vehicles]
    best_by_sub = []
    for vroutes in routes:
        best: dict[tuple[int, ...], float] = {}
        for cost, sub, _ in vroutes:
            best[sub] = min(best.get(sub, float("inf")), cost)
        best_by_sub.append(best)
    out = float("inf")
    for s0, c0 in best_by_sub[0].items():
        for s1, c1 in best_by_sub[1].items():
            if set(s0) & set(s1):
                continue
            unserved = [n for n in pending if n not in s0 and n not in s1]
            out = min(out, c0 + c1 + sum(g[n] for n in unserved))
    return out
