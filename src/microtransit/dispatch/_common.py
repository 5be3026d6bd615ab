"""Helpers shared by the dispatchers: the prepared day, input cleaning, keep-plans."""

from __future__ import annotations

import gc
import logging
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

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
        self.rows: list[list[float]] = matrix_rows(self.times)
        self.lists = RequestLists(day.requests)

    def context(self, params: DispatchParams, vehicles: Sequence[VehicleState],
                ) -> RouteContext:
        """The epoch's evaluator over this day."""
        return RouteContext(self.requests, self.rows, params, vehicles, lists=self.lists,
                            array=self.times)


#: The travel-time matrices this process has turned into lists, most recent last: (the
#: array, a copy of it, its rows). The runs of a sweep share a zone (RUN_INPUTS), and a
#: zone's matrix as lists (235,000 floats in West Atlanta) cost 15-60 ms a run to build.
_ROWS: list[tuple[FloatArray, FloatArray, list[list[float]]]] = []
_ROWS_KEPT = 3
_ROWS_LOCK = threading.Lock()


def matrix_rows(times: FloatArray) -> list[list[float]]:
    """``times.tolist()``, shared by every dispatcher of this process given the same array
    with the same values (checked against a copy: an array changed in place gets new
    rows). The rows are read, never written, by the evaluator (routes.RouteContext)."""
    with _ROWS_LOCK:  # a Dask worker may run several threads
        for k, (arr, copy, rows) in enumerate(_ROWS):
            if arr is times and np.array_equal(arr, copy):
                _ROWS.append(_ROWS.pop(k))
                return rows
    rows = times.tolist()
    with _ROWS_LOCK:
        _ROWS[:] = [e for e in _ROWS if e[0] is not times][-(_ROWS_KEPT - 1):]
        _ROWS.append((times, times.copy(), rows))
    return rows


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


@contextmanager
def collector_paused() -> Iterator[None]:
    """Python's cyclic garbage collector off for the block, back on after it (if it was on).

    An epoch builds millions of short-lived tuples, lists and dicts (pricing's routes and
    memos); they hold no reference cycles and are freed by reference counting, but their
    allocation keeps triggering the collector, whose passes over the epoch's growing memos
    (and, once they are promoted, over the whole heap) were a third of column generation's
    CPU on the nyc-midtown morning (docs/dispatch.md "Fourth round"), and a quarter of the
    insertion dispatcher's at 10x. What the collector would have freed (a few recursive
    closures per epoch) is freed at its next pass after the block. Decisions do not depend
    on it: nothing here relies on finalizers."""
    was_on = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_on:
            gc.enable()
