"""Recent demand per idle stop and the ratio model (paper Model 2, docs/design.md §7 steps 1-3).

The ratio model chooses integers ``zeta_s >= 0`` with ``sum zeta_s = K`` minimizing

    sum_s gamma_s / max(0.5, zeta_s + c_s)

with ``c_s = 0`` (``rebalance = "paper"``) or ``c_s = parked_s`` (``"parked-aware"``).
Each term is a non-increasing, discretely convex function of ``zeta_s`` (its marginal
gains never increase), so taking the ``K`` largest marginal gains over all stops, the
greedy allocation, is optimal. Every comparison uses exact rationals
(:class:`fractions.Fraction`): the gains are ratios of small integers, and ties between
them are what the tie-breaking relocation (paper Model 4) needs to see.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from microtransit._types import FloatArray, IntArray

__all__ = [
    "Allocation",
    "allocate",
    "marginal_gain",
    "ratio_objective",
    "recent_demand",
]


def recent_demand(
    t_now: float,
    window_s: float,
    t_request: FloatArray,
    pickup_idle: IntArray,
    n_idle: int,
) -> IntArray:
    """Requests of the last ``window_s`` seconds counted by nearest idle stop (``gamma_s``).

    A request counts when ``t_now - window_s <= t_request <= t_now`` (both edges
    inclusive, paper ``N_L^tau``).

    Parameters
    ----------
    t_now
        The epoch start ``t_tau``, seconds since midnight.
    window_s
        ``L``, seconds (positive).
    t_request
        Request times ``e_n``, one per request.
    pickup_idle
        For each request, the index *into the idle-stop list* of its pickup's nearest
        idle stop (``p_n^idle``).
    n_idle
        Number of idle stops.

    Returns
    -------
    IntArray
        ``gamma``, length ``n_idle``.

    Raises
    ------
    ValueError
        On mismatched lengths, an index outside ``0..n_idle-1`` or a bad window.
    """
    if n_idle < 1:
        raise ValueError("there must be at least one idle stop")
    if not window_s > 0:
        raise ValueError("window_s must be positive")
    t = np.asarray(t_request, dtype=np.float64)
    idx = np.asarray(pickup_idle, dtype=np.int64)
    if t.shape != idx.shape or t.ndim != 1:
        raise ValueError("t_request and pickup_idle must be 1-D arrays of equal length")
    if idx.size and (idx.min() < 0 or idx.max() >= n_idle):
        raise ValueError("pickup_idle must index the idle-stop list")
    inside = (t >= t_now - window_s) & (t <= t_now)
    return np.bincount(idx[inside], minlength=n_idle).astype(np.int64)


def _term(gamma: int, z: int) -> Fraction:
    """``gamma / max(0.5, z)`` for an integer ``z >= 0``, exactly."""
    return Fraction(2 * gamma) if z <= 0 else Fraction(gamma, z)


def marginal_gain(gamma: int, z: int, parked: int = 0) -> Fraction:
    """Objective decrease from giving a stop its ``(z+1)``-th unit, exactly.

    ``parked`` is ``c_s`` (0 in paper mode). Strictly decreasing in ``z`` when
    ``gamma > 0``, identically zero when ``gamma == 0``.
    """
    return _term(gamma, z + parked) - _term(gamma, z + 1 + parked)


def ratio_objective(
    gamma: Sequence[int] | IntArray,
    zeta: Sequence[int] | IntArray,
    *,
    parked: Sequence[int] | IntArray | None = None,
) -> Fraction:
    """``sum gamma_s / max(0.5, zeta_s + c_s)`` as an exact rational (``c = parked`` or 0)."""
    c = [0] * len(gamma) if parked is None else [int(p) for p in parked]
    return sum(
        (_term(int(g), int(z) + p) for g, z, p in zip(gamma, zeta, c, strict=True)),
        start=Fraction(0),
    )


@dataclass(frozen=True, eq=False)
class Allocation:
    """The whole set of optimal solutions of the ratio model, in the appendix's terms.

    Every optimum is ``base + e`` with ``0 <= e_s <= upper_s - base_s``, ``sum e = k``, and
    ``e_s = 0`` outside ``tied``; every such vector is an optimum.

    Attributes
    ----------
    base
        ``zeta_s`` without the tied units (length ``n_idle``).
    tied
        ``X``, the tied idle stops (indices into the idle-stop list, ascending); empty
        when the optimum is unique.
    k
        Number of tied units (``0 < k < |X|`` for ``gamma > 0`` ties; 0 when no tie).
    upper
        Most units a stop may receive: ``base_s`` outside ``X``, ``base_s + 1`` for a tied
        stop with ``gamma_s > 0``, ``base_s + k`` for a tied stop with ``gamma_s = 0``
        (the zero-gain case, where such stops may take any number of the tied units).
    objective
        The optimal objective value, exactly.
    """

    base: IntArray
    tied: IntArray
    k: int
    upper: IntArray
    objective: Fraction

    @property
    def units(self) -> int:
        """``K``, the number of units allocated."""
        return int(self.base.sum()) + self.k

    def is_optimal(self, zeta: Sequence[int] | IntArray) -> bool:
        """Whether ``zeta`` is one of the optimal allocations this set describes."""
        z = np.asarray(zeta, dtype=np.int64)
        return bool(
            z.shape == self.base.shape
            and np.all(z >= self.base)
            and np.all(z <= self.upper)
            and int(z.sum()) == self.units
        )


def allocate(
    gamma: Sequence[int] | IntArray,
    n_units: int,
    *,
    parked: Sequence[int] | IntArray | None = None,
) -> Allocation:
    """Solve the ratio model exactly and describe its ties (docs/design.md §7 steps 2-3).

    Parameters
    ----------
    gamma
        Recent requests per idle stop (non-negative integers), length ``n_idle >= 1``.
    n_units
        ``K = |V_idle_hat|``, units to allocate (>= 0).
    parked
        ``None`` for the paper's model; for ``rebalance = "parked-aware"`` the idle
        vehicles already parked at each stop, counted in the denominator.

    Returns
    -------
    Allocation
        Base allocation, tied stops ``X``, tied units ``k``, per-stop upper bounds and the
        optimal objective.

    Raises
    ------
    ValueError
        On negative or non-integer counts or mismatched lengths.
    """
    g = _counts(gamma, "gamma")
    n = len(g)
    if n < 1:
        raise ValueError("there must be at least one idle stop")
    if int(n_units) != n_units or n_units < 0:
        raise ValueError("n_units must be a non-negative integer")
    K = int(n_units)
    c = [0] * n if parked is None else _counts(parked, "parked")
    if len(c) != n:
        raise ValueError("parked must have one entry per idle stop")

    base = np.zeros(n, dtype=np.int64)
    if K == 0:
        return Allocation(base, np.zeros(0, np.int64), 0, base.copy(),
                          ratio_objective(g, base, parked=parked))

    # A stop never takes more than K units, so its first K gains are all that matter.
    # Per stop they are non-increasing, so the K largest of the merged list are the
    # greedy's picks; sorting by (-gain, stop) keeps the order deterministic.
    gains = {(s, z): marginal_gain(g[s], z, c[s]) for s in range(n) for z in range(K)}
    order = sorted(gains, key=lambda sz: (-gains[sz], sz))
    threshold = gains[order[K - 1]]  # the K-th largest gain, g*
    equal = np.zeros(n, dtype=np.int64)  # units of each stop with gain == g*
    for (s, _z), gain in gains.items():
        if gain > threshold:
            base[s] += 1
        elif gain == threshold:
            equal[s] += 1
    k = K - int(base.sum())
    if int(equal.sum()) == k:  # every unit at the threshold is taken: unique optimum
        zeta = base + equal
        return Allocation(zeta, np.zeros(0, np.int64), 0, zeta.copy(),
                          ratio_objective(g, zeta, parked=parked))
    tied = np.flatnonzero(equal > 0).astype(np.int64)
    upper = base + np.minimum(equal, k)
    zeta = base.copy()  # one optimum, for the objective value
    left = k
    for t in tied.tolist():
        take = min(left, int(upper[t] - base[t]))
        zeta[t] += take
        left -= take
    return Allocation(base, tied, k, upper, ratio_objective(g, zeta, parked=parked))


def _counts(values: Sequence[int] | IntArray, name: str) -> list[int]:
    arr = np.asarray(values)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array")
    if arr.size and (not np.all(np.equal(np.mod(arr, 1), 0)) or arr.min() < 0):
        raise ValueError(f"{name} must hold non-negative integers")
    return [int(v) for v in arr]
