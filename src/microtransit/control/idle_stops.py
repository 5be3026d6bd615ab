"""SFL IV: idle stops moved, per shift, to that shift's most frequent pickup stops.

The rule is docs/design.md §8.

The choice uses the whole shift's requests (oracle knowledge of the day), as the paper's
SFL IV does; the simulator swaps the idle stops at each shift start and the vehicles
then rebalance to them.
"""

from __future__ import annotations

import numpy as np

from microtransit._types import FloatArray, IntArray
from microtransit.config import HOUR

__all__ = ["SHIFT_SPLIT_S", "shift_idle_stops", "shift_index", "shift_windows"]

SHIFT_SPLIT_S = 13 * HOUR  # the paper's shift change (shifts 06:00-13:00 and 13:00-19:00)


def shift_idle_stops(
    pickup_stops: IntArray,
    n_idle: int,
    *,
    fallback: IntArray,
    times: FloatArray | None = None,
) -> IntArray:
    """The ``n_idle`` most frequent pickup stops, most frequent first.

    Ties in frequency are common (on a quiet shift most pickup stops are used once), so
    with ``times`` (stop-to-stop seconds) they go to the stop closest to the shift's
    pickups: the smallest total travel time from it to every pickup of the shift, the
    same oracle knowledge; then, and without ``times``, to the smaller stop index.

    With fewer distinct pickup stops than ``n_idle`` (a quiet shift), the rest come
    from ``fallback`` (the zone's own idle stops) in its order, skipping stops already
    chosen.

    Parameters
    ----------
    pickup_stops
        Zone stop index of every request of the shift (one per request, not per person).
    n_idle
        How many idle stops to return (the zone's idle-stop count).
    fallback
        Stops to fill up with, in order of preference.
    times
        Stop-to-stop travel times for breaking ties; ``None`` breaks them by index.

    Raises
    ------
    ValueError
        If ``n_idle < 1``, a stop index is negative, or the pickups and ``fallback``
        together hold fewer than ``n_idle`` distinct stops.
    """
    if n_idle < 1:
        raise ValueError("n_idle must be at least 1")
    stops = np.asarray(pickup_stops, dtype=np.int64).ravel()
    extra = np.asarray(fallback, dtype=np.int64).ravel()
    if (stops.size and stops.min() < 0) or (extra.size and extra.min() < 0):
        raise ValueError("stop indices must be non-negative")
    values, counts = np.unique(stops, return_counts=True)  # values ascending
    if times is not None and stops.size:
        T = np.asarray(times, dtype=np.float64)
        closeness = np.round(T[np.ix_(values, stops)].sum(axis=1), 6)
    else:
        closeness = np.zeros(len(values))
    # by count descending, then closeness to the shift's pickups, then stop ascending
    order = np.lexsort((values, closeness, -counts))
    chosen = [int(s) for s in values[order[:n_idle]]]
    taken = set(chosen)
    for s in extra:
        if len(chosen) == n_idle:
            break
        if int(s) not in taken:
            chosen.append(int(s))
            taken.add(int(s))
    if len(chosen) < n_idle:
        raise ValueError(f"only {len(chosen)} distinct stops for {n_idle} idle stops")
    return np.array(chosen, dtype=np.int64)


def shift_windows(
    service_start_s: float, service_end_s: float, *, split_s: float = SHIFT_SPLIT_S
) -> list[tuple[float, float]]:
    """The shifts ``[start, end)`` covering the service hours.

    The paper's day (06:00-19:00) has two shifts split at 13:00. Other service hours
    keep the 13:00 split when it falls strictly inside them, giving
    ``[start, 13:00)`` and ``[13:00, end)``; otherwise (e.g. a 06:00-09:00 morning) the
    service is one shift. ``split_s`` sets another split time.

    Raises
    ------
    ValueError
        If the service does not end after it starts.
    """
    if not service_start_s < service_end_s:
        raise ValueError("service must end after it starts")
    if service_start_s < split_s < service_end_s:
        return [(service_start_s, split_s), (split_s, service_end_s)]
    return [(service_start_s, service_end_s)]


def shift_index(t_request: FloatArray, windows: list[tuple[float, float]]) -> IntArray:
    """The shift of each request time, -1 outside every shift.

    Windows are half-open ``[start, end)`` except the last, which also holds its end
    (a request at exactly the end of service belongs to the last shift).
    """
    t = np.asarray(t_request, dtype=np.float64)
    out = np.full(t.shape, -1, dtype=np.int64)
    for i, (start, end) in enumerate(windows):
        last = i == len(windows) - 1
        inside = (t >= start) & ((t <= end) if last else (t < end))
        out[inside & (out < 0)] = i
    return out
