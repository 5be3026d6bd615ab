"""A simulated shuttle: where it is, what it carries and what it has been told to do."""

from __future__ import annotations

from dataclasses import dataclass, field

from microtransit.dispatch.types import Visit
from microtransit.zone.model import Leg, Position


@dataclass
class Drive:
    """The leg a vehicle is driving: started at ``t0`` from a stop or from a position."""

    leg: Leg
    t0: float
    kind: str  # "service" | "relocate"
    from_stop: int  # -1 when the leg starts at a position (after a re-route)

    @property
    def t_arrive(self) -> float:
        """When the leg ends, seconds since midnight."""
        return self.t0 + self.leg.duration_s

    def position(self, t: float) -> Position:
        """Where the vehicle is at time ``t`` (seconds since midnight), clamped to the leg."""
        return self.leg.position(t - self.t0)


@dataclass
class Vehicle:
    """Mutable vehicle state, owned by the simulation engine.

    A vehicle is either stationary at ``stop`` (free to leave at ``free_at``, or at
    ``respond_at`` when a human driver has yet to respond) or driving ``drive``.
    """

    vid: int
    stop: int
    free_at: float
    drive: Drive | None = None
    respond_at: float | None = None
    plan: list[Visit] = field(default_factory=list)
    onboard: dict[int, float] = field(default_factory=dict)  # request -> pickup time
    load: int = 0  # persons on board
    target: int | None = None  # relocation target (an idle stop), when idle
    target_at: float = float("-inf")  # when the rebalancer last set it
    version: int = 0  # how many times a decision changed its plan or target
    # with acknowledgements (Engine.acknowledge): when the work waiting for one was given,
    # the delay the driver model would take, and how many were given before it
    awaiting: tuple[float, float, int] | None = None

    @property
    def is_idle(self) -> bool:
        """Nobody on board and no planned visit (``V_idle``, docs/design.md §4); it may still
        be driving to an idle stop."""
        return not self.plan and not self.onboard

    @property
    def moving(self) -> bool:
        """Whether the vehicle is driving a leg."""
        return self.drive is not None
