"""Helpers shared by the dispatchers: cached request lists, input cleaning, keep-plans."""

from __future__ import annotations

import logging
from collections.abc import Sequence

from microtransit.config import DispatchParams
from microtransit.dispatch.routes import RequestLists, RouteContext
from microtransit.dispatch.types import (
    DispatchResult,
    DispatchStats,
    FloatArray,
    RequestTable,
    VehicleState,
)

log = logging.getLogger("microtransit")


class ListsCache:
    """The day's request lists, rebuilt only when another table comes in."""

    def __init__(self) -> None:
        self._table: RequestTable | None = None
        self._lists: RequestLists | None = None
        self._times: FloatArray | None = None
        self._rows: list[list[float]] = []

    def lists(self, requests: RequestTable) -> RequestLists:
        if self._table is not requests or self._lists is None:
            self._table, self._lists = requests, RequestLists(requests)
        return self._lists

    def rows(self, times: FloatArray) -> list[list[float]]:
        if self._times is not times:
            self._times, self._rows = times, times.tolist()
        return self._rows


def context(cache: ListsCache, requests: RequestTable, times: FloatArray,
            params: DispatchParams, vehicles: Sequence[VehicleState]) -> RouteContext:
    return RouteContext(requests, cache.rows(times), params, vehicles,
                        lists=cache.lists(requests))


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
