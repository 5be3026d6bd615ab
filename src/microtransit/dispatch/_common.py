"""Helpers shared by the dispatchers: the prepared day, input cleaning, keep-plans."""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np

from microtransit.config import DispatchParams
from microtransit.dispatch.routes import RequestLists, RouteContext
from microtransit.dispatch.types import (
    DayContext,
    DispatchResult,
    DispatchStats,
    FloatArray,
    RequestTable,
    VehicleState,
)

log = logging.getLogger("microtransit")


class Day:
    """The day of a :class:`DayContext` in the form the fast evaluator reads (built once,
    in ``prepare``): the request lists and the travel-time matrix as Python lists."""

    def __init__(self, day: DayContext) -> None:
        self.requests: RequestTable = day.requests
        self.times: FloatArray = np.asarray(day.times, dtype=np.float64)
        self.rows: list[list[float]] = np.asarray(day.times, dtype=np.float64).tolist()
        self.lists = RequestLists(day.requests)

    def context(self, params: DispatchParams, vehicles: Sequence[VehicleState],
                ) -> RouteContext:
        """The epoch's evaluator over this day."""
        return RouteContext(self.requests, self.rows, params, vehicles, lists=self.lists,
                            array=self.times)


def prepared(day: Day | None) -> Day:
    """``day``, or a clear error when a dispatcher is asked before it was prepared."""
    if day is None:
        raise RuntimeError("dispatch() called before prepare(day): a dispatcher is "
                           "prepared once per day (see Dispatcher.prepare)")
    return day


def clean_pending(pending: Sequence[int], vehicles: Sequence[VehicleState]) -> list[int]:
    """Pending requests sorted, without duplicates or requests some vehicle already has."""
    held = {v.request for veh in vehicles for v in veh.plan}
    held |= {int(n) for veh in vehicles for n, _ in veh.onboard}
    out = sorted({int(n) for n in pending})
    dropped = [n for n in out if n in held]
    if dropped:
        log.warning("dispatch: ignoring pending requests already planned: %s", dropped[:5])
    return [n for n in out if n not in held]


def keep_plans(vehicles: Sequence[VehicleState], stats: DispatchStats) -> DispatchResult:
    """Every vehicle keeps its plan; no request is assigned."""
    return DispatchResult({v.vid: tuple(v.plan) for v in vehicles}, {}, stats)
