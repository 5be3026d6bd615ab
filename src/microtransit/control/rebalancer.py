"""The epoch's rebalancing decision: where each idle vehicle not at an idle stop goes.

:class:`MPCRebalancer` composes the pieces of docs/design.md §7: recent demand ``gamma``
(:func:`~microtransit.control.ratio.recent_demand`), the ratio model with its ties
(:func:`~microtransit.control.ratio.allocate`) and the tie-breaking relocation
(:func:`~microtransit.control.relocation.relocate`). The simulator owns what happens
next (a vehicle whose target is unchanged keeps driving; a human driver given a new
target while idle draws a fresh response delay).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from microtransit._types import FloatArray, IntArray
from microtransit.config import RebalanceParams
from microtransit.control.ratio import Allocation, allocate, recent_demand
from microtransit.control.relocation import assignment_cost, nearest, relocate

__all__ = ["IdleVehicle", "MPCRebalancer", "RebalanceDecision", "Rebalancer"]

log = logging.getLogger("microtransit")


@dataclass(frozen=True, eq=False)
class IdleVehicle:
    """An idle vehicle not parked at an idle stop (a member of ``V_idle_hat``).

    ``times_to_idle[s]``: seconds from its current position to idle stop ``s`` (in
    idle-stop list order); ``target``: the zone stop index it is relocating to, or None.
    """

    vid: int
    times_to_idle: FloatArray
    target: int | None = None


@dataclass(frozen=True, eq=False)
class RebalanceDecision:
    """Everything one rebalancing call decided, for logs and the epochs table.

    ``allocation`` is None when rebalancing is disabled or no vehicle needs a target;
    ``travel_s`` is the total travel time to the chosen targets; ``kept`` counts vehicles
    whose target did not change.
    """

    targets: dict[int, int]
    gamma: IntArray
    allocation: Allocation | None
    travel_s: float
    kept: int


class Rebalancer(Protocol):
    """Decides, once per epoch after dispatch, an idle-stop target for every idle vehicle
    that is not parked at an idle stop (docs/design.md §7)."""

    def rebalance(
        self,
        *,
        t_now: float,
        idle_stops: IntArray,
        moving: Sequence[IdleVehicle],
        parked: IntArray,
        t_request: FloatArray,
        pickup_idle: IntArray,
    ) -> dict[int, int]:
        """Vehicle id -> target zone stop index (an element of ``idle_stops``) for every
        vehicle in ``moving``."""
        ...


class MPCRebalancer:
    """The paper's model-predictive rebalancing (Models 2-4), or nearest-idle-stop when off.

    Parameters
    ----------
    params
        ``enabled``, the demand window ``window_s`` (``L``) and ``mode``
        (``"paper"`` or ``"parked-aware"``).

    Notes
    -----
    When ``params.enabled`` is False every vehicle still gets an idle stop, because an
    idle vehicle may wait only at one: its nearest (ties: its current target, then the
    first in idle-stop order, at the relocation's 1 ms resolution).
    Vehicles are processed in ``vid`` order, so the result does not depend on the
    order of ``moving``.
    """

    def __init__(self, params: RebalanceParams | None = None) -> None:
        self.params = params if params is not None else RebalanceParams()
        self.memo_hits = 0  # allocations taken from ALLOCATIONS

    def rebalance(
        self,
        *,
        t_now: float,
        idle_stops: IntArray,
        moving: Sequence[IdleVehicle],
        parked: IntArray,
        t_request: FloatArray,
        pickup_idle: IntArray,
    ) -> dict[int, int]:
        """Vehicle id -> target zone stop index for every vehicle in ``moving``.

        Parameters
        ----------
        t_now
            The epoch start ``t_tau``.
        idle_stops
            The current idle stops (zone stop indices).
        moving
            ``V_idle_hat``: idle vehicles not at an idle stop, including those already
            driving to one.
        parked
            Per idle stop, idle vehicles parked there (used by ``"parked-aware"``).
        t_request, pickup_idle
            Every request's time ``e_n`` and its pickup's nearest idle stop as an index
            into ``idle_stops`` (requests outside the window are ignored).

        Raises
        ------
        ValueError
            On inconsistent shapes or duplicate vehicle ids.
        """
        return self.decide(
            t_now=t_now, idle_stops=idle_stops, moving=moving, parked=parked,
            t_request=t_request, pickup_idle=pickup_idle,
        ).targets

    def decide(
        self,
        *,
        t_now: float,
        idle_stops: IntArray,
        moving: Sequence[IdleVehicle],
        parked: IntArray,
        t_request: FloatArray,
        pickup_idle: IntArray,
    ) -> RebalanceDecision:
        """As :meth:`rebalance`, returning the intermediate results too."""
        stops = np.asarray(idle_stops, dtype=np.int64)
        n_idle = len(stops)
        if stops.ndim != 1 or n_idle == 0:
            raise ValueError("there must be at least one idle stop")
        parked_arr = np.asarray(parked, dtype=np.int64)
        if parked_arr.shape != (n_idle,) or min(parked_arr.tolist()) < 0:
            raise ValueError("parked needs one non-negative count per idle stop")
        gamma = recent_demand(t_now, self.params.window_s, t_request, pickup_idle, n_idle)

        vehicles = sorted(moving, key=lambda v: v.vid)
        vids = [v.vid for v in vehicles]
        if len(set(vids)) != len(vids):
            raise ValueError("vehicle ids in moving must be unique")
        if not vehicles:
            return RebalanceDecision({}, gamma, None, 0.0, 0)
        rho = np.empty((len(vehicles), n_idle), dtype=np.float64)
        for row, v in enumerate(vehicles):
            times = np.asarray(v.times_to_idle, dtype=np.float64)
            if times.shape != (n_idle,):
                raise ValueError(
                    f"vehicle {v.vid}: times_to_idle needs one entry per idle stop")
            rho[row] = times
        stop_list = stops.tolist()
        position = {s: i for i, s in enumerate(stop_list)}
        # A target that is no longer an idle stop (SFL IV moved them) counts as none.
        current = np.array(
            [position.get(v.target, -1) if v.target is not None else -1 for v in vehicles],
            dtype=np.int64,
        )

        allocation: Allocation | None
        if self.params.enabled:
            allocation = self._allocate(gamma, len(vehicles), parked_arr)
            assign = relocate(rho, allocation.base, allocation.upper, current=current)
        else:
            allocation = None
            assign = nearest(rho, current=current)

        chosen = assign.tolist()
        targets = {vid: stop_list[j] for vid, j in zip(vids, chosen, strict=True)}
        kept = sum(j == c for j, c in zip(chosen, current.tolist(), strict=True))
        # one vehicle: its own time (a sum of one float is that float)
        travel = float(rho[0, chosen[0]]) if len(chosen) == 1 else assignment_cost(rho, assign)
        if log.isEnabledFor(logging.DEBUG):  # its arguments cost more than the rest
            log.debug(
                "rebalance t=%.0f gamma=%s K=%d tied=%s k=%d kept=%d travel=%.0fs",
                t_now, gamma.tolist(), len(vehicles),
                [] if allocation is None else allocation.tied.tolist(),
                0 if allocation is None else allocation.k, kept, travel,
            )
        return RebalanceDecision(targets, gamma, allocation, travel, kept)

    def _allocate(self, gamma: IntArray, n_units: int, parked: IntArray) -> Allocation:
        """:func:`allocate` for the configured mode, memoized on its exact inputs (the
        arrays of a memoized allocation are read-only)."""
        aware = self.params.mode == "parked-aware"
        key = (aware, gamma.tobytes(), len(gamma), n_units,
               parked.tobytes() if aware else None)
        hit = ALLOCATIONS.get(key)
        if hit is not None:
            self.memo_hits += 1
            return hit
        allocation = allocate(gamma, n_units, parked=parked if aware else None)
        for arr in (allocation.base, allocation.tied, allocation.upper):
            arr.setflags(write=False)  # shared by every epoch that hits the memo
        if len(ALLOCATIONS) >= ALLOCATIONS_KEPT:
            ALLOCATIONS.clear()
        ALLOCATIONS[key] = allocation
        return allocation


#: The ratio model's answers, memoized on its exact inputs for the whole process: it is a
#: pure function of small integers (recent demand per idle stop, vehicles to place, in
#: parked-aware mode the parked counts) that repeat from epoch to epoch and from run to run
#: of a sweep (the runs of one day of requests see the same demand), so the same answer is
#: computed once. The relocation is not memoized: its travel times change as vehicles
#: drive. A dict's get and set are atomic, so threads may share it; its arrays are read-only.
ALLOCATIONS: dict[tuple[object, ...], Allocation] = {}

#: Entries ALLOCATIONS keeps before it is emptied (the keys are small).
ALLOCATIONS_KEPT = 16384
