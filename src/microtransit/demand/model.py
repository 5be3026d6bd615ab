"""The day's requests: one :class:`Request`, and :class:`Demand`, the day as arrays.

A request (docs/design.md §3) has an id, a user id, a group size (persons), a pickup and a
drop-off stop (zone stop indices) and a request time ``e_n`` in seconds since midnight.
:class:`Demand` is immutable problem data: it is sorted by ``(t_request, request_id)`` when
built and never changes during a run.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from microtransit._types import BoolArray, FloatArray, IntArray

if TYPE_CHECKING:
    import pandas as pd

    from microtransit.zone.model import Zone


REQUEST_KINDS = ("station", "direct", "")
# File schema (docs/design.md §3): required columns, then the optional ones this package writes.
REQUIRED_COLUMNS = ("request_id", "user_id", "passengers", "pickup_stop", "dropoff_stop",
                    "t_request")
OPTIONAL_COLUMNS = ("day", "kind", "source_day", "wheelchair",
                    *("t_booked", "t_cancel", "no_show"))
#: The operating-rule columns (docs/operating-rules.md): when a request was booked (a
#: prebooked ride, seconds since midnight, at most t_request), when its rider cancels, and
#: whether the rider is not there when the vehicle comes.
RULE_COLUMNS = ("t_booked", "t_cancel", "no_show")


@dataclass(frozen=True)
class Request:
    """One trip request; ``pickup`` and ``dropoff`` are zone stop indices."""

    request_id: str
    user_id: str
    passengers: int
    pickup: int
    dropoff: int
    t_request: float
    kind: str = ""
    source_day: str = ""


@dataclass(frozen=True, eq=False)
class Demand:
    """The requests of one service day, as parallel arrays sorted by (t_request, request_id).

    ``kind`` is ``"station"`` (a trip to or from a rail station), ``"direct"`` or ``""``
    (unknown). ``day`` is the scenario's day; ``source_day`` (optional, per request) is
    the history day a request was taken from when ridership was scaled (docs/design.md §9).
    ``wheelchair`` (optional, per request): the request needs a wheelchair place
    (docs/operating-rules.md "Places"); empty: none does.
    The operating rules (docs/operating-rules.md), each empty when not given: ``t_booked``
    (when the request became known, at most ``t_request``; NaN: at ``t_request``),
    ``t_cancel`` (when its rider cancels; NaN: never) and ``no_show``.
    """

    zone: str
    request_id: tuple[str, ...]
    user_id: tuple[str, ...]
    passengers: IntArray
    pickup: IntArray
    dropoff: IntArray
    t_request: FloatArray
    kind: tuple[str, ...]
    day: str | None = None
    source_day: tuple[str, ...] = ()
    wheelchair: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    t_booked: FloatArray = field(default_factory=lambda: np.zeros(0))
    t_cancel: FloatArray = field(default_factory=lambda: np.zeros(0))
    no_show: npt.NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))

    def __post_init__(self) -> None:
        n = len(self.request_id)
        set_ = object.__setattr__
        set_(self, "passengers", np.asarray(self.passengers, dtype=np.int64))
        set_(self, "pickup", np.asarray(self.pickup, dtype=np.int64))
        set_(self, "dropoff", np.asarray(self.dropoff, dtype=np.int64))
        set_(self, "t_request", np.asarray(self.t_request, dtype=np.float64))
        set_(self, "request_id", tuple(str(r) for r in self.request_id))
        set_(self, "user_id", tuple(str(u) for u in self.user_id))
        set_(self, "kind", tuple(self.kind) if len(self.kind) else ("",) * n)
        set_(self, "source_day", tuple(self.source_day) if len(self.source_day) else ("",) * n)
        set_(self, "wheelchair", np.asarray(self.wheelchair, dtype=bool) if len(self.wheelchair)
             else np.zeros(n, dtype=bool))
        for name in ("t_booked", "t_cancel"):
            v = np.asarray(getattr(self, name), dtype=np.float64)
            set_(self, name, v if len(v) else np.full(n, np.nan))
        v = np.asarray(self.no_show, dtype=bool)
        set_(self, "no_show", v if len(v) else np.zeros(n, dtype=bool))
        arrays = (self.user_id, self.passengers, self.pickup, self.dropoff, self.t_request,
                  self.kind, self.source_day, self.wheelchair, self.t_booked, self.t_cancel,
                  self.no_show)
        if any(len(a) != n for a in arrays):
            raise ValueError("every Demand field must have one entry per request")
        if len(set(self.request_id)) != n:
            raise ValueError("request ids must be unique")
        if n and (self.passengers.min() < 1 or np.any(self.pickup == self.dropoff)):
            raise ValueError("a request needs at least one passenger and two distinct stops")
        if any(k not in REQUEST_KINDS for k in self.kind):
            raise ValueError(f"request kind must be one of {REQUEST_KINDS}")
        # Sort once, here, so every Demand honours the documented order.
        order = sorted(range(n), key=lambda i: (self.t_request[i], self.request_id[i]))
        if order != list(range(n)):
            idx = np.asarray(order, dtype=np.int64)
            for name in ("request_id", "user_id", "kind", "source_day"):
                seq = getattr(self, name)
                set_(self, name, tuple(seq[i] for i in order))
            for name in ("passengers", "pickup", "dropoff", "t_request", "wheelchair",
                         *RULE_COLUMNS):
                set_(self, name, getattr(self, name)[idx])
        for name in ("passengers", "pickup", "dropoff", "t_request", "wheelchair",
                     *RULE_COLUMNS):
            getattr(self, name).setflags(write=False)

    # ----- counts -------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.request_id)

    @property
    def n_requests(self) -> int:
        """Trips (requests)."""
        return len(self.request_id)

    @property
    def n_users(self) -> int:
        """Persons: the paper's "users" (39 trips carry 43 users)."""
        return int(self.passengers.sum())

    def __getitem__(self, i: int) -> Request:
        return Request(self.request_id[i], self.user_id[i], int(self.passengers[i]),
                       int(self.pickup[i]), int(self.dropoff[i]), float(self.t_request[i]),
                       self.kind[i], self.source_day[i])

    def __iter__(self) -> Iterator[Request]:
        return (self[i] for i in range(len(self)))

    @property
    def has_rules(self) -> bool:
        """Whether any request is prebooked, cancels or does not show up."""
        return bool(np.isfinite(self.t_booked).any() or np.isfinite(self.t_cancel).any()
                    or self.no_show.any())

    @property
    def t_known(self) -> FloatArray:
        """When each request becomes known to the dispatcher: ``t_booked``, else
        ``t_request``."""
        return np.where(np.isfinite(self.t_booked), self.t_booked, self.t_request)

    # ----- derived -------------------------------------------------------------------
    def direct_time_s(self, zone: Zone) -> FloatArray:
        """Congested direct travel time of every request, seconds."""
        return np.asarray(zone.time_s[self.pickup, self.dropoff], dtype=np.float64)

    def pickup_idle(self, zone: Zone) -> IntArray:
        """``p_n^idle``: the idle stop nearest (by travel time) to each pickup."""
        return np.asarray(zone.nearest_idle[self.pickup], dtype=np.int64)

    def trips_per_hour(self, *, start_h: int = 0, end_h: int = 24) -> IntArray:
        """Requests per clock hour ``start_h..end_h-1`` (by request time)."""
        hours = np.floor(self.t_request / 3600.0).astype(np.int64)
        return np.asarray([int(np.sum(hours == h)) for h in range(start_h, end_h)],
                          dtype=np.int64)

    def summary(self) -> dict[str, object]:
        """Counts as ``microtransit demand`` prints them."""
        kinds = np.asarray(self.kind, dtype=object)
        first = int(np.floor(self.t_request.min() / 3600.0)) if len(self) else 6
        last = int(np.floor(self.t_request.max() / 3600.0)) + 1 if len(self) else 19
        per_hour = self.trips_per_hour(start_h=first, end_h=last)
        return {
            "zone": self.zone,
            "day": self.day,
            "trips": self.n_requests,
            "users": self.n_users,
            "station_trips": int(np.sum(kinds == "station")),
            "direct_trips": int(np.sum(kinds == "direct")),
            "unknown_kind_trips": int(np.sum(kinds == "")),
            "distinct_riders": len(set(self.user_id)),
            "trips_per_hour": {f"{h:02d}:00": int(c)
                               for h, c in zip(range(first, last), per_hour, strict=True)},
        }

    def select(self, index: Sequence[int] | IntArray) -> Demand:
        """The requests at ``index`` (any order; the result is sorted again)."""
        idx = np.asarray(index, dtype=np.int64)
        return Demand(self.zone, tuple(self.request_id[i] for i in idx),
                      tuple(self.user_id[i] for i in idx), self.passengers[idx],
                      self.pickup[idx], self.dropoff[idx], self.t_request[idx],
                      tuple(self.kind[i] for i in idx), self.day,
                      tuple(self.source_day[i] for i in idx), self.wheelchair[idx],
                      self.t_booked[idx], self.t_cancel[idx], self.no_show[idx])

    @classmethod
    def from_requests(cls, zone: str, requests: Sequence[Request], *,
                      day: str | None = None) -> Demand:
        """The day of ``requests``, given in any order (sorted when built)."""
        return cls(zone, tuple(r.request_id for r in requests),
                   tuple(r.user_id for r in requests),
                   np.asarray([r.passengers for r in requests], dtype=np.int64),
                   np.asarray([r.pickup for r in requests], dtype=np.int64),
                   np.asarray([r.dropoff for r in requests], dtype=np.int64),
                   np.asarray([r.t_request for r in requests], dtype=np.float64),
                   tuple(r.kind for r in requests), day,
                   tuple(r.source_day for r in requests))

    # ----- tables ------------------------------------------------------------------
    def to_frame(self, zone: Zone) -> pd.DataFrame:
        """The requests in the file schema (stop ids, not indices)."""
        import pandas as pd

        ids = np.asarray(zone.stop_id, dtype=object)
        rules = ({"t_booked": self.t_booked.astype(np.float64),
                  "t_cancel": self.t_cancel.astype(np.float64),
                  "no_show": self.no_show.astype(bool)} if self.has_rules else {})
        return pd.DataFrame({
            "request_id": list(self.request_id),
            "user_id": list(self.user_id),
            "passengers": self.passengers.astype(np.int64),
            "pickup_stop": list(ids[self.pickup]),
            "dropoff_stop": list(ids[self.dropoff]),
            "t_request": self.t_request.astype(np.float64),
            "day": [self.day or ""] * len(self),
            "kind": list(self.kind),
            "source_day": list(self.source_day),
            **({"wheelchair": self.wheelchair.astype(bool)} if self.wheelchair.any() else {}),
            **rules,
        })
