"""Small building blocks for simulation tests, offered as fixtures."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest

from microtransit.demand.model import Demand
from microtransit.dispatch.types import (
    DayContext,
    DispatchResult,
    DispatchStats,
    VehicleState,
    Visit,
)


def make_demand(rows: Sequence[tuple[int, int, float]] | Sequence[tuple[int, int, float, int]],
                zone: str = "grid") -> Demand:
    """Requests from ``(pickup, dropoff, t_request[, passengers])`` tuples, ids r0, r1, ..."""
    pax = [r[3] if len(r) > 3 else 1 for r in rows]  # type: ignore[misc]
    return Demand(
        zone=zone,
        request_id=tuple(f"r{k}" for k in range(len(rows))),
        user_id=tuple(f"u{k}" for k in range(len(rows))),
        passengers=np.array(pax),
        pickup=np.array([r[0] for r in rows]),
        dropoff=np.array([r[1] for r in rows]),
        t_request=np.array([r[2] for r in rows], dtype=float),
        kind=("",) * len(rows),
    )


class AppendDispatcher:
    """A test double: each pending request goes to one chosen vehicle, appended to its plan.

    ``choose(pending_request, states)`` returns the vehicle id; default: the vehicle that
    is ready earliest (ties: lowest id). With ``front`` the new pickup goes first.
    """

    def __init__(self, choose=None, *, front: bool = False) -> None:  # type: ignore[no-untyped-def]
        self.choose = choose
        self.front = front
        self.calls: list[tuple[float, list[VehicleState], list[int]]] = []
        self.days: list[DayContext] = []

    def prepare(self, day: DayContext) -> None:
        self.days.append(day)

    def dispatch(self, *, t_epoch: float, vehicles: Sequence[VehicleState],
                 pending: Sequence[int]) -> DispatchResult:
        self.calls.append((t_epoch, list(vehicles), list(pending)))
        plans = {v.vid: tuple(v.plan) for v in vehicles}
        assigned = {}
        for n in pending:
            if self.choose is not None:
                vid = self.choose(n, vehicles)
            else:
                vid = min(vehicles, key=lambda v: (v.t_ready + 1e6 * len(plans[v.vid]), v.vid)).vid
            if self.front:  # pickup first, drop-off last
                plans[vid] = (Visit(n, True), *plans[vid], Visit(n, False))
            else:
                plans[vid] = plans[vid] + (Visit(n, True), Visit(n, False))
            assigned[n] = vid
        return DispatchResult(plans, assigned, DispatchStats(status="optimal"))


def simulate_kept(zone, demand, scenario, **kw):  # type: ignore[no-untyped-def]
    """:func:`microtransit.sim.simulate`, keeping the zone, the demand and the response
    times on the result (``res.zone``, ``res.demand``, ``res.response_times``) for
    ``check_sound`` (tests/conftest.py)."""
    from microtransit.sim import simulate

    res = simulate(zone, demand, scenario, **kw)
    res.zone, res.demand = zone, demand
    res.response_times = kw.get("response_times")
    return res


@pytest.fixture
def demand_of():
    """``demand_of(rows)`` builds a Demand (see :func:`make_demand`)."""
    return make_demand


@pytest.fixture
def append_dispatcher():
    """The :class:`AppendDispatcher` class."""
    return AppendDispatcher
