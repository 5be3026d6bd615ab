"""Small builders for dispatch tests and benchmarks."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from microtransit.config import DispatchParams
from microtransit.dispatch.types import FloatArray, RequestTable
from microtransit.zone.assemble import grid_zone


def grid_times(rows: int = 3, cols: int = 3) -> FloatArray:
    """Manhattan times, 40 s per block (grid_zone's 400 m at 10 m/s)."""
    return np.asarray(grid_zone(rows, cols).time_s, dtype=np.float64)


def make_requests(
    times: FloatArray,
    trips: Sequence[tuple[int, int, int, float]],
    params: DispatchParams | None = None,
) -> RequestTable:
    """``trips``: (pickup, dropoff, passengers, t_request) per request."""
    p = params or DispatchParams()
    pu = np.array([t[0] for t in trips], dtype=np.int64)
    do = np.array([t[1] for t in trips], dtype=np.int64)
    direct = times[pu, do].astype(np.float64)
    return RequestTable(
        pickup=pu,
        dropoff=do,
        passengers=np.array([t[2] for t in trips], dtype=np.int64),
        t_request=np.array([t[3] for t in trips], dtype=np.float64),
        direct_s=direct,
        max_ride_s=np.maximum(p.ride_factor * direct, direct + p.ride_slack_s),
    )
