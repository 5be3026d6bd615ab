"""What a dispatcher is given and what it returns (the simulator <-> dispatch interface).

Requests are referred to by their index in the day's :class:`RequestTable`, stops by
their zone index. A vehicle's *plan* is the ordered tuple of its remaining
:class:`Visit` s; relocation to an idle stop is not a visit (the rebalancer handles it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

from microtransit._types import FloatArray, IntArray  # re-exported for dispatchers


@dataclass(frozen=True, order=True)
class Visit:
    """A pickup or drop-off of one request."""

    request: int
    pickup: bool


@dataclass(frozen=True, eq=False)
class RequestTable:
    """The day's requests as arrays (immutable problem data).

    ``max_ride_s[n] = max(ride_factor * direct_s[n], direct_s[n] + ride_slack_s)``.
    """

    pickup: IntArray
    dropoff: IntArray
    passengers: IntArray
    t_request: FloatArray
    direct_s: FloatArray
    max_ride_s: FloatArray

    def __len__(self) -> int:
        return len(self.pickup)

    def stop_of(self, visit: Visit) -> int:
        return int(self.pickup[visit.request] if visit.pickup else self.dropoff[visit.request])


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
      another vehicle (re-assignment, ``DispatchParams.reassign``); empty in the paper.
    """

    vid: int
    origin_stop: int
    t_ready: float
    onboard: tuple[tuple[int, float], ...] = ()
    plan: tuple[Visit, ...] = ()
    origin_times: FloatArray | None = None
    ride_allow: dict[int, float] = field(default_factory=dict)
    movable: tuple[int, ...] = ()

    @property
    def is_idle(self) -> bool:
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
    """Decides, once per epoch, routes for every vehicle (docs/design.md §5)."""

    def dispatch(
        self,
        *,
        t_epoch: float,
        vehicles: Sequence[VehicleState],
        pending: Sequence[int],
        requests: RequestTable,
        times: FloatArray,
    ) -> DispatchResult:
        """Plan at epoch start ``t_epoch`` for decisions that take effect when the
        vehicles' states say (``t_epoch + l`` under the paper's latency, ``t_epoch``
        without latency).

        ``pending`` are the requests not yet assigned (``N^tau``); ``times`` the zone's
        congested stop-to-stop seconds. Every vehicle must get a plan containing all
        its mandatory visits, except the ``movable`` requests, which must each appear in
        exactly one plan; a request in ``assigned`` appears in exactly one plan.
        """
        ...
