"""Which idle vehicle goes to which idle stop (paper Models 3 and 4, docs/design.md §7 step 4).

Each vehicle of ``V_idle_hat`` is assigned to one idle stop; stop ``s`` receives between
``lower_s`` and ``upper_s`` vehicles (``lower = upper = zeta`` is Model 3; the bounds of an
:class:`~microtransit.control.ratio.Allocation` are Model 4, the tie-breaking model);
the total travel time ``sum rho[v, s]`` is minimized.

This is an assignment problem: stop ``s`` becomes ``upper_s`` slots, the first
``lower_s`` of them mandatory; ``sum(upper) - K`` dummy rows may fill only optional slots,
so exactly ``K - sum(lower)`` optional slots get a vehicle.
:func:`scipy.optimize.linear_sum_assignment` solves it exactly.

Equal-cost optima are resolved deterministically, by a lexicographic objective:

1. total travel time, compared at ``resolution_s`` (1 ms): times are rounded to integer
   multiples of it, so that float noise cannot make two equally good plans differ;
2. the number of vehicles whose target changes (``current``), fewest first;
3. the assignment vector itself, smallest first in row order (stop indices ascending):
   vehicle 0 takes the lowest-indexed stop it can in some optimum, then vehicle 1, ...

Steps 1-2 are one assignment with integer costs ``time * (K + 1) + changed``, which
float64 represents and sums exactly below 2**53. Step 3 walks the rows in order and moves
row ``i`` to the lowest stop ``j`` that some optimum with rows ``0..i-1`` fixed gives it.
Two optima differ by cycles of zero cost in the residual graph, so that is the lowest ``j``
for which the exchange "``i`` goes to ``j``, the displaced vehicles (rows after ``i``) move
on stop to stop, until ``i``'s old stop is restored or the counts' slack absorbs the
change" costs nothing. It is found by a shortest path on a graph of the idle stops (plus
one node for the counts' slack), in integer arithmetic, so each row costs a few small
array operations instead of re-solving the assignment (docs/rebalancing.md,
"Equal-cost assignments").
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from microtransit._types import FloatArray, IntArray

__all__ = ["assignment_cost", "nearest", "relocate"]

_EXACT = 2**53  # float64 holds every integer below this exactly


def relocate(
    rho: FloatArray,
    lower: IntArray,
    upper: IntArray,
    *,
    current: IntArray | None = None,
    resolution_s: float = 1e-3,
) -> IntArray:
    """Assign vehicles to idle stops within per-stop bounds at least total travel time.

    Parameters
    ----------
    rho
        ``n_vehicles x n_idle`` travel seconds from each vehicle to each idle stop.
    lower, upper
        Per idle stop, fewest and most vehicles it receives
        (``sum(lower) <= n_vehicles <= sum(upper)``).
    current
        Per vehicle, the idle-stop index of its current target, or -1 for none; among
        equally fast assignments the one changing the fewest targets wins.
    resolution_s
        Travel times are compared after rounding to multiples of this.

    Returns
    -------
    IntArray
        Idle-stop index per vehicle (row of ``rho``).

    Raises
    ------
    ValueError
        On bad shapes, negative or non-finite times, or infeasible bounds.
    """
    R = np.asarray(rho, dtype=np.float64)
    if R.ndim != 2:
        raise ValueError("rho must be a 2-D array (vehicles x idle stops)")
    n_v, n_s = R.shape
    lo = np.asarray(lower, dtype=np.int64)
    up = np.asarray(upper, dtype=np.int64)
    if lo.shape != (n_s,) or up.shape != (n_s,):
        raise ValueError("lower and upper need one entry per idle stop")
    # the bounds as Python ints: a few idle stops, where numpy's reductions cost more
    lo_list, up_list = lo.tolist(), up.tolist()
    if any(a < 0 or b < a for a, b in zip(lo_list, up_list, strict=True)):
        raise ValueError("bounds must satisfy 0 <= lower <= upper")
    if not sum(lo_list) <= n_v <= sum(up_list):
        raise ValueError(
            f"{n_v} vehicles cannot meet stop counts between {sum(lo_list)} and {sum(up_list)}"
        )
    if 1 <= n_v <= 2:  # most epochs move one or two vehicles: a few choices of stops
        return _few_vehicles(R.tolist(), lo_list, up_list, current, resolution_s)
    if not np.isfinite(R).all() or (R < 0).any():
        raise ValueError("travel times must be finite and non-negative")
    if n_v == 0:
        return np.zeros(0, dtype=np.int64)

    cost = _lexicographic_costs(R, current, resolution_s)
    slot_stop = np.repeat(np.arange(n_s), up)
    # A slot is mandatory when it is among the first lower_s slots of its stop.
    rank = np.arange(len(slot_stop)) - np.repeat(np.cumsum(up) - up, up)
    mandatory = rank < lo[slot_stop]
    n_dummy = len(slot_stop) - n_v
    full = np.empty((n_v + n_dummy, len(slot_stop)), dtype=np.float64)
    full[:n_v] = cost[:, slot_stop]
    full[n_v:] = np.where(mandatory, np.inf, 0.0)

    assign = _solve(full, slot_stop, n_v)
    return _lexicographically_smallest(cost, assign, lo, up)


def nearest(
    rho: FloatArray, *, current: IntArray | None = None, resolution_s: float = 1e-3
) -> IntArray:
    """Each vehicle's nearest idle stop (no count constraints), with :func:`relocate`'s
    tie rules: equal times (at ``resolution_s``) prefer the current target, then the
    lowest index."""
    R = np.asarray(rho, dtype=np.float64)
    if R.ndim != 2 or R.shape[1] == 0:
        raise ValueError("rho must be a 2-D array (vehicles x idle stops)")
    if not np.all(np.isfinite(R)) or np.any(R < 0):
        raise ValueError("travel times must be finite and non-negative")
    if R.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    return np.argmin(_lexicographic_costs(R, current, resolution_s), axis=1).astype(np.int64)


def assignment_cost(rho: FloatArray, assign: IntArray) -> float:
    """Total travel seconds of an assignment (``assign[v]`` = idle-stop index)."""
    R = np.asarray(rho, dtype=np.float64)
    a = np.asarray(assign, dtype=np.int64)
    return float(R[np.arange(len(a)), a].sum())


def _lexicographic_costs(
    R: FloatArray, current: IntArray | None, resolution_s: float
) -> IntArray:
    """Integer costs ``round(rho / resolution) * (n + 1) + changed`` (steps 1-2)."""
    if not resolution_s > 0:
        raise ValueError("resolution_s must be positive")
    n_v, n_s = R.shape
    changed = np.ones((n_v, n_s), dtype=np.int64)
    if current is not None:
        cur = np.asarray(current, dtype=np.int64)
        if cur.shape != (n_v,) or (cur < -1).any() or (cur >= n_s).any():
            raise ValueError("current must give, per vehicle, an idle-stop index or -1")
        rows = np.flatnonzero(cur >= 0)
        changed[rows, cur[rows]] = 0
    ticks = np.rint(R / resolution_s)
    weight = n_v + 1  # more than the largest possible total of `changed`
    if float(ticks.max()) * weight * n_v + n_v >= _EXACT:
        raise ValueError("travel times too large for exact comparison at this resolution")
    return ticks.astype(np.int64) * weight + changed


def _few_vehicles(rows: list[list[float]], lo: list[int], up: list[int],
                  current: IntArray | None, resolution_s: float) -> IntArray:
    """What the assignment and its step 3 give for one or two vehicles (``rows``: their
    rows of ``rho``), with :func:`relocate`'s checks and :func:`_lexicographic_costs`'
    costs, in Python (a few idle stops). One vehicle takes the stop it must fill (a lower
    bound of 1) if any, else the cheapest stop with room; two try every pair of stops
    within the bounds. The lowest indices win among equal costs.
    tests/control/test_relocation.py checks both against the general rule."""
    if not all(math.isfinite(x) and x >= 0 for row in rows for x in row):
        raise ValueError("travel times must be finite and non-negative")
    if not resolution_s > 0:
        raise ValueError("resolution_s must be positive")
    n_v, n_s = len(rows), len(rows[0])
    cur = [-1] * n_v
    if current is not None:
        c = np.asarray(current, dtype=np.int64)
        if c.shape != (n_v,) or not all(-1 <= x < n_s for x in c.tolist()):
            raise ValueError("current must give, per vehicle, an idle-stop index or -1")
        cur = c.tolist()
    # round half to even, as np.rint: ticks of resolution_s, weighted by K + 1
    ticks = [[round(x / resolution_s) for x in row] for row in rows]
    weight = n_v + 1
    if float(max(max(row) for row in ticks)) * weight * n_v + n_v >= _EXACT:
        raise ValueError("travel times too large for exact comparison at this resolution")
    if n_v == 1:
        return np.array([_one_stop(ticks[0], cur[0], lo, up)], dtype=np.int64)
    return np.array(_two_stops(ticks, cur, lo, up), dtype=np.int64)


def _one_stop(ticks: list[int], cur: int, lo: list[int], up: list[int]) -> int:
    """One vehicle's stop: the one it must fill, else the cheapest with room."""
    for s, a in enumerate(lo):
        if a > 0:
            return s
    best, best_cost = -1, 0
    for s, b in enumerate(up):
        if b > 0:
            cost = ticks[s] * 2 + (s != cur)
            if best < 0 or cost < best_cost:
                best, best_cost = s, cost
    return best


def _two_stops(ticks: list[list[int]], cur: list[int], lo: list[int],
               up: list[int]) -> tuple[int, int]:
    """Two vehicles' stops: the cheapest pair within the bounds, the first in order."""
    (t0, t1), (c0, c1) = ticks, cur
    must = [s for s, a in enumerate(lo) if a > 0]
    pair, pair_cost = (-1, -1), 0
    for s0 in range(len(t0)):
        for s1 in range(len(t1)):
            if s0 == s1:
                if up[s0] < 2 or any(s != s0 for s in must):
                    continue
            elif up[s0] < 1 or up[s1] < 1 or lo[s0] > 1 or lo[s1] > 1 or any(
                    s not in (s0, s1) for s in must):
                continue
            cost = (t0[s0] + t1[s1]) * 3 + (s0 != c0) + (s1 != c1)
            if pair[0] < 0 or cost < pair_cost:
                pair, pair_cost = (s0, s1), cost
    return pair


_INF = 2**60  # "no edge": two of them still add up inside int64


def _lexicographically_smallest(
    cost: IntArray, assign: IntArray, lower: IntArray, upper: IntArray
) -> IntArray:
    """Step 3: from the optimum ``assign``, the lexicographically smallest optimum.

    Row ``i``, now at stop ``a``, can take stop ``j`` in an optimum keeping rows
    ``0..i-1`` iff ``cost[i, j] - cost[i, a] + d(j, a) == 0``, where ``d`` is the shortest
    path from ``j`` to ``a`` in the residual graph of the rows after ``i``
    (:func:`_stop_graph`). The assignment is optimal, so no cycle is negative and the sum
    is never below zero; at zero, the cycle is applied.

    Only rows with a tie can move: with potentials ``pi`` of the stop graph (the stops'
    dual prices), every optimum sends row ``r`` to a stop minimizing ``cost[r] - pi``
    (complementary slackness; the potentials stay valid as zero-cost cycles are applied),
    so a row whose lowest such stop is its own is skipped without a path search.
    """
    n_v, n_s = cost.shape
    assign = assign.copy()
    counts = np.bincount(assign, minlength=n_s)
    # extra[r, k]: what moving row r from its stop to stop k adds to the total
    extra = cost - cost[np.arange(n_v), assign][:, None]
    pi = _potentials(_stop_graph(extra, assign, counts, lower, upper))
    reduced = cost - pi[None, :n_s]
    lowest_optimal = (reduced == reduced.min(axis=1, keepdims=True)).argmax(axis=1).tolist()
    slack = n_s
    for i in range(n_v):
        a = int(assign[i])
        if lowest_optimal[i] >= a:
            continue
        later = slice(i + 1, None)
        dist, hop = _paths_to(_stop_graph(extra[later], assign[later], counts, lower, upper), a)
        zero = np.flatnonzero(extra[i, :a] + dist[:a] == 0)
        if len(zero) == 0:
            continue
        j = int(zero[0])
        # apply the cycle i: a -> j, then j ->...-> a along the hops
        moved = [(i, j)]
        node = j
        while node != a:
            nxt = int(hop[node])
            if node != slack and nxt != slack:
                there = i + 1 + np.flatnonzero(assign[later] == node)
                moved.append((int(there[np.argmin(extra[there, nxt])]), nxt))
            node = nxt
        for r, k in moved:
            assign[r] = k
            extra[r] = cost[r] - cost[r, k]
        counts = np.bincount(assign, minlength=n_s)
    return assign


def _stop_graph(
    extra: IntArray, assign: IntArray, counts: IntArray, lower: IntArray, upper: IntArray
) -> IntArray:
    """The residual graph of an assignment on the idle stops plus a slack node (last):
    ``s -> k`` moves one of the given rows from ``s`` to ``k`` (the least ``extra`` among
    them), ``s -> slack`` keeps one more vehicle at ``s`` (room below ``upper``), ``slack ->
    k`` lets ``k`` lose one (above ``lower``); ``_INF`` where there is no edge."""
    n_s = len(counts)
    weight = np.full((n_s + 1, n_s + 1), _INF, dtype=np.int64)
    np.minimum.at(weight[:n_s, :n_s], assign, extra)
    np.fill_diagonal(weight, _INF)
    weight[:n_s, n_s] = np.where(counts < upper, 0, _INF)
    weight[n_s, :n_s] = np.where(counts > lower, 0, _INF)
    return weight


def _relax(weight: IntArray, dist: IntArray) -> tuple[IntArray, IntArray]:
    """Per node, the best ``weight[x, y] + dist[y]`` and its ``y``, over existing edges and
    reached nodes only (a negative edge into an unreached node is no path)."""
    via = np.where((weight < _INF) & (dist < _INF)[None, :], weight + dist[None, :], _INF)
    best = via.argmin(axis=1)
    return via[np.arange(len(dist)), best], best


def _paths_to(weight: IntArray, target: int) -> tuple[IntArray, IntArray]:
    """Bellman-Ford towards ``target``: the cheapest path's cost from each node, and its
    next node (``_INF`` and -1 when there is none). No cycle may be negative."""
    n = len(weight)
    dist = np.full(n, _INF, dtype=np.int64)
    dist[target] = 0
    hop = np.full(n, -1, dtype=np.int64)
    for _ in range(n - 1):
        value, best = _relax(weight, dist)
        shorter = value < dist
        if not shorter.any():
            break
        dist = np.where(shorter, value, dist)
        hop = np.where(shorter, best, hop)
    return dist, hop


def _potentials(weight: IntArray) -> IntArray:
    """Node potentials with ``pi[y] <= pi[x] + weight[x, y]`` on every edge: the cheapest
    path into each node from a virtual source joined to all by 0 (Bellman-Ford)."""
    pi = np.zeros(len(weight), dtype=np.int64)
    for _ in range(len(weight)):
        value, _best = _relax(weight.T, pi)
        if not (value < pi).any():
            break
        pi = np.minimum(pi, value)
    return pi


def _solve(matrix: FloatArray, slot_stop: IntArray, n_v: int) -> IntArray:
    rows, cols = linear_sum_assignment(matrix)
    out = np.empty(n_v, dtype=np.int64)
    real = rows < n_v
    out[rows[real]] = slot_stop[cols[real]]
    return out


def _value(cost: IntArray, assign: IntArray) -> int:
    return int(cost[np.arange(len(assign)), assign].sum())
