"""Pricing: routes with negative reduced cost ``c_r - sum_{n in r} pi_n - mu_v`` per vehicle.

An insertion-based beam search (DESIGN 1.5): from each *base* route of the vehicle (its
current plan, its cheapest orderings of the mandatory visits, and its routes used by the
current LP solution) insert candidate pending requests, ranked by dual value and
proximity, one at a time at every feasible (pickup, drop-off) position pair, up to
``pricing_max_insertions`` new requests deep, keeping the ``beam_width`` best partial
routes per depth. With unbounded options the search enumerates every route reachable by
insertions, which on tiny instances is every feasible route (the tests rely on that).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from microtransit.config import DispatchParams
from microtransit.dispatch.master import Column
from microtransit.dispatch.routes import Codes, VehicleContext


@dataclass(frozen=True)
class PricingOptions:
    """Search limits of the pricing heuristic beyond those of :class:`DispatchParams`."""

    beam_width: int = 6  # partial routes kept per depth
    positions_per_insertion: int = 3  # cheapest position pairs kept per (route, request)
    ordering_bases: int = 2  # cheapest mandatory orderings used as bases
    ordering_node_limit: int = 5000  # DFS budget when enumerating mandatory orderings
    eps: float = 1e-6  # a column enters when its reduced cost is below -eps

    def __post_init__(self) -> None:
        if min(self.beam_width, self.positions_per_insertion, self.ordering_bases) < 1:
            raise ValueError("pricing limits must be at least 1")


def candidates(vc: VehicleContext, route: Codes, pending: Sequence[int], pi: Mapping[int, float],
               k: int, eps: float) -> list[int]:
    """Pending requests worth inserting, best first: dual value minus the travel time from
    the nearest stop of the route (or the origin) to the pickup; only positive duals, since
    an insertion never lowers ``c_r`` (times obey the triangle inequality)."""
    T, stop_of = vc.ctx.T, vc.ctx.stop_of
    stops = sorted({stop_of[c] for c in route})
    scored = []
    for n in pending:
        if pi[n] <= eps:
            continue
        p = stop_of[2 * n]
        near = vc.hop(vc.origin, p)
        for s in stops:
            if T[s][p] < near:
                near = T[s][p]
        scored.append((-(pi[n] - near), n))
    scored.sort()
    return [n for _, n in scored[:k]]


def price_vehicle(
    vc: VehicleContext,
    bases: Sequence[tuple[float, Codes]],
    pending: Sequence[int],
    pi: Mapping[int, float],
    mu: float,
    params: DispatchParams,
    opts: PricingOptions,
    known: set[Codes],
) -> list[Column]:
    """Up to ``columns_per_vehicle`` new routes of negative reduced cost, most negative first.

    ``bases`` are feasible routes ``(cost, codes)``; ``known`` the vehicle's routes already
    in the master (skipped).
    """
    pend = frozenset(pending)

    def covered(codes: Codes) -> tuple[int, ...]:
        return tuple(sorted(c >> 1 for c in codes if not c & 1 and (c >> 1) in pend))

    cands = candidates(vc, bases[0][1] if bases else (), pending, pi,
                       params.pricing_candidates, opts.eps)
    found: dict[Codes, tuple[float, float, tuple[int, ...]]] = {}
    frontier = []
    seen: set[Codes] = set()
    for cost, codes in bases:
        if codes in seen:
            continue
        seen.add(codes)
        reqs = covered(codes)
        frontier.append((cost - sum(pi[n] for n in reqs) - mu, codes, cost, reqs))
    if cands:
        for _ in range(params.pricing_max_insertions):
            children = []
            for _rc, codes, _cost, reqs in frontier:
                states = None
                for n in cands:
                    if n in reqs:
                        continue
                    p, d = 2 * n, 2 * n + 1
                    if states is None and not vc.has_insertions(codes, n):
                        states = vc.prefix_states(codes)
                    for c2, i, j in vc.insertions(codes, n, states)[:opts.positions_per_insertion]:
                        new = (*codes[:i], p, *codes[i:j], d, *codes[j:])
                        if new in seen:
                            continue
                        seen.add(new)
                        reqs2 = tuple(sorted((*reqs, n)))
                        rc = c2 - sum(pi[m] for m in reqs2) - mu
                        children.append((rc, new, c2, reqs2))
                        if rc < -opts.eps and new not in known:
                            found[new] = (rc, c2, reqs2)
            if not children:
                break
            children.sort(key=lambda ch: (ch[0], ch[1]))
            frontier = children[:opts.beam_width]
    best = sorted(found.items(), key=lambda kv: (kv[1][0], kv[0]))[:params.columns_per_vehicle]
    return [Column(vc.vid, codes, cost, reqs) for codes, (_rc, cost, reqs) in best]
