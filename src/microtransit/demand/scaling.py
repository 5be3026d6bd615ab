"""Ridership scaling (docs/design.md §9, paper Section 4.2 "Ridership Sampling").

A level-``k`` day holds every trip of the base day plus trips sampled from the earlier
days of the history, day by day going back from the base day (within a day in a seeded
random order), until ``k`` times the base day's trip count is reached. A sampled trip of a
user already in the set is kept only if its *time window* overlaps none of that user's
windows in the set. A trip's window is

    [t_request, t_request + direct travel time + tolerance_s]

where the tolerance (default 1800 s) stands for the wait and the detour: it covers the
paper's 95th-percentile base-day wait (19.35 min, Belvedere) plus the ride-time slack of
docs/design.md §5 (600 s). Two windows overlap when each starts before the other ends.
"""

from __future__ import annotations

import logging
from collections import defaultdict
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from microtransit.config import CAPACITY
from microtransit.demand.io import DEFAULT_SERVICE, history_from_frame
from microtransit.demand.model import Demand
from microtransit.demand.synthetic import BASE_DAY
from microtransit.errors import InputError

if TYPE_CHECKING:
    from microtransit.zone.model import Zone

log = logging.getLogger("microtransit")

DEFAULT_TOLERANCE_S = 1800.0


def windows_overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether two closed-open time windows ``[start, end)`` overlap."""
    return a[0] < b[1] and b[0] < a[1]


def trip_windows(demand: Demand, zone: Zone, *, tolerance_s: float = DEFAULT_TOLERANCE_S
                 ) -> np.ndarray:
    """``(n, 2)`` array of each request's window start and end."""
    start = demand.t_request
    end = start + demand.direct_time_s(zone) + tolerance_s
    return np.column_stack([start, end])


def scale_ridership(
    history: pd.DataFrame,
    zone: Zone,
    level: int,
    *,
    base_day: str = BASE_DAY,
    tolerance_s: float = DEFAULT_TOLERANCE_S,
    seed: int = 0,
    first_day: str | None = None,
    capacity: int = CAPACITY,
    service: tuple[float, float] = DEFAULT_SERVICE,
) -> Demand:
    """The base day of ``history`` scaled to ``level`` times its trips.

    Parameters
    ----------
    history
        Trips in the request schema with a ``day`` column (a synthetic history or a real
        one read with :func:`~microtransit.demand.io.read_history`); validated here.
    level
        1 (the base day itself), 2, 3, ...
    base_day
        The day to scale; only earlier days are sampled.
    tolerance_s
        Added to the direct travel time to close a trip's time window.
    seed
        Orders the trips within each sampled day (the days themselves are taken in order,
        latest first, as the paper does).
    first_day
        Ignore history days before this one (e.g. phase 1), if given.

    Raises
    ------
    InputError
        If the base day is not in the history, or the earlier days cannot supply enough
        trips under the non-overlap rule.
    """
    if level < 1:
        raise InputError(f"ridership level must be at least 1, got {level}", field="level")
    if tolerance_s < 0:
        raise InputError("tolerance_s must be non-negative", field="tolerance_s")
    hist = history_from_frame(history, zone, capacity=capacity, service=service)
    days = hist["day"].to_numpy(dtype=object)
    is_base = days == base_day
    n_base = int(is_base.sum())
    if n_base == 0:
        raise InputError(f"base day {base_day} has no trips in the history", field="day")
    target = level * n_base

    index = zone.stop_index
    pick = np.asarray([index[s] for s in hist["pickup_stop"]], dtype=np.int64)
    drop = np.asarray([index[s] for s in hist["dropoff_stop"]], dtype=np.int64)
    t = hist["t_request"].to_numpy(dtype=np.float64)
    end = t + zone.time_s[pick, drop] + tolerance_s
    users = hist["user_id"].to_numpy(dtype=object)

    chosen: list[int] = [int(i) for i in np.flatnonzero(is_base)]
    windows: dict[str, list[tuple[float, float]]] = defaultdict(list)
    for i in chosen:
        windows[users[i]].append((t[i], end[i]))

    rng = np.random.default_rng(seed)
    earlier = sorted({d for d in days if d < base_day and (first_day is None or d >= first_day)},
                     reverse=True)
    skipped = 0
    for day in earlier:
        if len(chosen) >= target:
            break
        rows = np.flatnonzero(days == day)  # already in (t_request, request_id) order
        for i in rows[rng.permutation(len(rows))]:
            if len(chosen) >= target:
                break
            w = (t[i], end[i])
            if any(windows_overlap(w, other) for other in windows[users[i]]):
                skipped += 1
                continue
            windows[users[i]].append(w)
            chosen.append(int(i))
    if len(chosen) < target:
        raise InputError(
            f"the history before {base_day} supplies only {len(chosen) - n_base} trips under "
            f"the non-overlap rule; level {level} needs {target - n_base}", field="day")
    log.debug("scaled %s x%d: %d trips, %d skipped for overlap", base_day, level,
              len(chosen), skipped)
    idx = np.asarray(chosen, dtype=np.int64)
    return Demand(
        zone.name,
        tuple(hist["request_id"].iloc[idx]),
        tuple(users[idx]),
        hist["passengers"].to_numpy(dtype=np.int64)[idx],
        pick[idx],
        drop[idx],
        t[idx],
        tuple(hist["kind"].iloc[idx]),
        base_day,
        tuple(days[idx]),
    )
