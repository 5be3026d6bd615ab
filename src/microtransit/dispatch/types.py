"""What a dispatcher is given and what it returns (the simulator <-> dispatch interface).

A dispatcher is prepared once per day with a :class:`DayContext` (what is fixed for the
day), then asked once per epoch (docs/dispatch.md "Writing your own dispatcher").
Requests are referred to by their index in the day's :class:`RequestTable`, stops by
their zone index. A vehicle's *plan* is the ordered tuple of its remaining
:class:`Visit` s; relocation to an idle stop is not a visit (the rebalancer handles it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

from microtransit._types import BoolArray, FloatArray, IntArray  # re-exported for dispatchers
from microtransit.config import DispatchParams


@dataclass(frozen=True, order=True)
class Visit:
    """A pickup or drop-off of one request."""

    request: int
    pickup: bool


@dataclass(frozen=True, eq=False)
class RequestTable:
    """The day's requests as arrays (immutable problem data).

    ``max_ride_s[n] = max(ride_factor * direct_s[n], direct_s[n] + ride_slack_s)``.
    ``wheelchair[n]``: the request needs a wheelchair place (None: no request does).
    A pickup never happens before ``t_request[n]`` nor, when promised, after
    ``pickup_by[n]``.
    """

    pickup: IntArray
    dropoff: IntArray
    passengers: IntArray
    t_request: FloatArray
    direct_s: FloatArray
    max_ride_s: FloatArray
    wheelchair: BoolArray | None = None
    #: the promised latest pickup of each request (``DispatchParams.max_wait_s``), +inf
    #: where none; None: no promises at all (the paper)
    pickup_by: FloatArray | None = None

    def __len__(self) -> int:
        return len(self.pickup)

    def stop_of(self, visit: Visit) -> int:
        """The zone stop of ``visit``: the request's pickup stop, or its drop-off stop."""
        return int(self.pickup[visit.request] if visit.pickup else self.dropoff[visit.request])


@dataclass(frozen=True, eq=False)
class DayContext:
    """What is fixed for a whole day, given once to :meth:`Dispatcher.prepare`.

    - ``requests``: every request of the day, also those not yet revealed; a dispatcher
      plans only for the ``pending`` ones and those already in the vehicles' plans (the
      rest is there so indices can be looked up, not to be planned ahead for).
    - ``times``: the zone's congested stop-to-stop seconds, ``times[a, b]``.
    - ``params``: the scenario's dispatch parameters, with which the engine simulates and
      the audit checks the day (``capacity``, ``dwell_s``, ``epoch_s``, ...).
    """

    requests: RequestTable
    times: FloatArray
    params: DispatchParams


@dataclass(frozen=True)
class VehicleState:
    """A vehicle as the planner sees it at the decision time ``t_{tau+1}``.

    - ``origin_stop``: the stop the route starts from, or ``-1`` when the vehicle is
      mid-leg and may be re-routed (RTDARS-SAV); then ``origin_times[s]`` are the
      seconds from that position to every stop ``s``.
    - ``t_ready``: when the vehicle is at its origin, free to leave (arrival plus any
      committed dwell; for a mid-leg SAV, the decision time).
    - ``onboard``: ``(request, t_pickup)`` for each request on board at ``t_ready``.
    - ``plan``: its current remaining visits (all mandatory: drop-offs of on-board
      requests, pickups and drop-offs of assigned ones), in their current order.
    - ``ride_allow``: per request already in the plan, the ride-time limit to apply,
      ``max(max_ride_s, its ride time in the current plan)``, so keeping the current
      plan is always feasible even after a delay.
    - ``movable``: requests of the plan assigned but not yet picked up that may move to
      another vehicle (re-assignment, ``EngineParams.reassign``); empty in the paper.
    - ``seats`` / ``wheelchair_places``: the vehicle's places per kind (``seats`` None:
      ``params.capacity``, the paper's shuttle; docs/operating-rules.md "Places").
    - ``end_by``: every route must end, with the drive to ``end_stop`` (``-1``: none),
      by then: the shift end, or a break's latest start (docs/operating-rules.md
      "Shifts"); ``inf`` (the paper): no limit.
    - ``pickup_by``: per promised request of the plan not yet picked up, the latest
      pickup to apply, ``max(RequestTable.pickup_by, its pickup in the current plan)``
      (a driver's response delay may have moved it past the promise).
    """

    vid: int
    origin_stop: int
    t_ready: float
    onboard: tuple[tuple[int, float], ...] = ()
    plan: tuple[Visit, ...] = ()
    origin_times: FloatArray | None = None
    ride_allow: dict[int, float] = field(default_factory=dict)
    movable: tuple[int, ...] = ()
    seats: int | None = None
    wheelchair_places: int = 0
    end_by: float = math.inf
    end_stop: int = -1
    pickup_by: dict[int, float] = field(default_factory=dict)

    @property
    def is_idle(self) -> bool:
        """Nobody on board and no planned visit (the paper's ``V_idle``, docs/design.md §4)."""
        return not self.plan and not self.onboard


@dataclass
class DispatchStats:
    """What the epoch's optimization did, for the ``epochs`` table."""

    columns: int = 0
    lp_iterations: int = 0
    cg_iterations: int = 0
    solve_s: float = 0.0
    objective: float = float("nan")
    status: Literal["optimal", "time_limit", "fallback", "empty"] = "empty"
    fallback_reason: str = ""
    penalty_capped: int = 0  # requests whose penalty g_n hit the cap
    reassigned: int = 0  # assigned requests moved to another vehicle this epoch


@dataclass
class DispatchResult:
    """New plans for every vehicle, and which pending requests they now serve."""

    plans: dict[int, tuple[Visit, ...]]
    # request -> vehicle id: the pending requests now served, and movable ones (at least
    # those that moved; a dispatcher may list those that stayed too)
    assigned: dict[int, int]
    stats: DispatchStats


class Dispatcher(Protocol):
    """Decides, once per epoch, routes for every vehicle (docs/design.md §5).

    The engine calls :meth:`prepare` once per day, before the first epoch, then
    :meth:`dispatch` at each epoch with something to decide (pending requests, or movable
    ones). A dispatcher keeps what it derives from the day (lookup tables, caches) from
    :meth:`prepare` until the next call of it; it may be prepared for another day later.
    """

    def prepare(self, day: DayContext) -> None:
        """Take the day's fixed data: its requests, travel times and parameters."""
        ...

    def dispatch(
        self,
        *,
        t_epoch: float,
        vehicles: Sequence[VehicleState],
        pending: Sequence[int],
    ) -> DispatchResult:
        """Plan at epoch start ``t_epoch`` for the day last given to :meth:`prepare`.

        Parameters
        ----------
        t_epoch
            The epoch start; the plans take effect when the vehicles' states say
            (``t_ready``: ``t_epoch + l`` under the paper's latency, ``t_epoch`` without).
        vehicles
            Every vehicle as it will be at the decision time, in the engine's tie-breaking
            order (``EngineParams.vehicle_order``; by default least-used first: fewest
            metres driven, then id). Between equally good choices, take the earlier
            vehicle, so equal vehicles share the work.
        pending
            The requests revealed and not yet assigned (``N^tau``), indices into
            ``day.requests``.

        Returns
        -------
        DispatchResult
            ``plans`` keyed by vehicle id (``VehicleState.vid``, not position): each plan
            must hold all of that vehicle's mandatory visits, except its ``movable``
            requests, which must each appear in exactly one plan; a vehicle left out keeps
            its plan. ``assigned`` maps each pending (or moved) request now planned to its
            vehicle id; it must appear in exactly that plan. A pending request left out
            stays pending for the next epoch.
        """
        ...
