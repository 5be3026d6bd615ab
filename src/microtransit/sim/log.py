"""The event log of a run, turned into the ``trips``, ``legs`` and ``epochs`` tables."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from microtransit.dispatch.types import DispatchStats, RequestTable
from microtransit.sim.vehicle import Drive
from microtransit.zone.model import Zone

LEG_COLUMNS = [
    "vehicle_id", "t_depart", "t_arrive", "from_stop", "to_stop", "from_lat", "from_lon",
    "to_lat", "to_lon", "distance_m", "onboard_passengers", "onboard_requests", "kind",
    "target_stop",
]
TRIP_COLUMNS = [
    "request_id", "user_id", "passengers", "pickup_stop", "dropoff_stop", "t_request",
    "t_assigned", "t_pickup", "t_dropoff", "vehicle_id", "direct_time_s", "status",
    "promised_pickup_by", "t_booked", "t_cancel", "no_show", "t_no_show",
]
#: What became of a request (``trips.status``): ridden to its drop-off, refused at its first
#: decision (no promise could be given), cancelled by the rider before pickup, or not there
#: when the vehicle came.
TRIP_STATUSES = ("served", "rejected", "cancelled", "no_show")
EPOCH_COLUMNS = [
    "epoch", "t", "pending", "columns", "lp_iterations", "cg_iterations", "solve_s",
    "objective", "status", "fallback_reason", "penalty_capped", "idle_moving", "relocations",
    "reassigned",
]


@dataclass
class EventLog:
    """Collects legs, stop visits and epoch statistics while a day is simulated."""

    zone: Zone
    n_requests: int
    legs: list[tuple[Any, ...]] = field(default_factory=list)
    epochs: list[tuple[Any, ...]] = field(default_factory=list)
    responses: list[tuple[int, float, float]] = field(default_factory=list)  # vid, t, delay

    def __post_init__(self) -> None:
        n = self.n_requests
        self.t_assigned = np.full(n, np.nan)
        self.t_pickup = np.full(n, np.nan)
        self.t_dropoff = np.full(n, np.nan)
        self.vehicle = np.full(n, -1, dtype=np.int64)
        # "" until the day decides otherwise; served rows are those dropped off
        self.status = np.full(n, "", dtype=object)
        # the request file's operating rules, and when a vehicle came for a no-show
        self.t_booked = np.full(n, np.nan)
        self.t_cancel = np.full(n, np.nan)
        self.no_show = np.zeros(n, dtype=bool)
        self.t_no_show = np.full(n, np.nan)
        # each request's quoted pickup (NaN: none), with dispatch.quote = "at-request" only
        self.quoted: np.ndarray | None = None

    def set_rules(self, t_booked: np.ndarray, t_cancel: np.ndarray,
                  no_show: np.ndarray) -> None:
        """The requests' ``t_booked``, ``t_cancel`` (NaN: none) and ``no_show`` columns."""
        self.t_booked = np.asarray(t_booked, dtype=np.float64).copy()
        self.t_cancel = np.asarray(t_cancel, dtype=np.float64).copy()
        self.no_show = np.asarray(no_show, dtype=bool).copy()

    def grow(self, n_requests: int) -> None:
        """Make room for requests added to a running day (their times NaN, vehicle -1)."""
        extra = n_requests - self.n_requests
        if extra <= 0:
            return
        self.t_assigned = np.concatenate([self.t_assigned, np.full(extra, np.nan)])
        self.t_pickup = np.concatenate([self.t_pickup, np.full(extra, np.nan)])
        self.t_dropoff = np.concatenate([self.t_dropoff, np.full(extra, np.nan)])
        self.vehicle = np.concatenate([self.vehicle, np.full(extra, -1, dtype=np.int64)])
        # the engine sets what it learns of them: booked ahead, cancelled, not there
        self.status = np.concatenate([self.status, np.full(extra, "", dtype=object)])
        self.t_booked = np.concatenate([self.t_booked, np.full(extra, np.nan)])
        self.t_cancel = np.concatenate([self.t_cancel, np.full(extra, np.nan)])
        self.no_show = np.concatenate([self.no_show, np.zeros(extra, dtype=bool)])
        self.t_no_show = np.concatenate([self.t_no_show, np.full(extra, np.nan)])
        if self.quoted is not None:
            self.quoted = np.concatenate([self.quoted, np.full(extra, np.nan)])
        self.n_requests = n_requests

    def leg(
        self,
        vid: int,
        drive: Drive,
        t_end: float,
        *,
        onboard_passengers: int,
        onboard_requests: int,
        cut: bool = False,
    ) -> None:
        """Record a driven leg; ``cut`` legs end at the vehicle's position at ``t_end``."""
        leg = drive.leg
        z = self.zone
        from_stop = z.stop_id[drive.from_stop] if drive.from_stop >= 0 else ""
        from_lat, from_lon = float(leg.lat[0]), float(leg.lon[0])
        if cut:
            pos = drive.position(t_end)
            to_stop, to_lat, to_lon, dist = "", pos.lat, pos.lon, pos.dist_done_m
        else:
            end = leg.end_stop
            to_stop, to_lat, to_lon, dist = (z.stop_id[end], float(leg.lat[-1]),
                                             float(leg.lon[-1]), leg.distance_m)
        self.legs.append((vid, drive.t0, t_end, from_stop, to_stop, from_lat, from_lon, to_lat,
                          to_lon, dist, onboard_passengers, onboard_requests, drive.kind,
                          z.stop_id[leg.end_stop]))

    def epoch(self, epoch: int, t: float, pending: int, stats: DispatchStats, *,
              idle_moving: int, relocations: int, reassigned: int = 0) -> None:
        """Record one row of the ``epochs`` table: the epoch's start ``t`` (seconds), the
        requests still pending after dispatch, the dispatcher's statistics, and the idle
        vehicles not at an idle stop (``V_idle_hat``) and relocations of the rebalancer."""
        self.epochs.append((epoch, t, pending, stats.columns, stats.lp_iterations,
                            stats.cg_iterations, stats.solve_s, stats.objective, stats.status,
                            stats.fallback_reason, stats.penalty_capped, idle_moving, relocations,
                            reassigned))

    # ----- tables ------------------------------------------------------------------------
    def legs_frame(self) -> pd.DataFrame:
        """The ``legs`` table (:data:`LEG_COLUMNS`): one row per driven leg, times in seconds
        since midnight, ``distance_m`` in metres."""
        df = pd.DataFrame(self.legs, columns=LEG_COLUMNS)
        return df.astype({"vehicle_id": "int64", "onboard_passengers": "int64",
                          "onboard_requests": "int64", "t_depart": "float64",
                          "t_arrive": "float64", "distance_m": "float64"})

    def epochs_frame(self) -> pd.DataFrame:
        """The ``epochs`` table (:data:`EPOCH_COLUMNS`): one row per epoch, ``solve_s`` in
        seconds of wall time."""
        df = pd.DataFrame(self.epochs, columns=EPOCH_COLUMNS)
        return df.astype({"epoch": "int64", "pending": "int64", "columns": "int64",
                          "lp_iterations": "int64", "cg_iterations": "int64",
                          "penalty_capped": "int64", "idle_moving": "int64",
                          "relocations": "int64", "reassigned": "int64", "objective": "float64",
                          "solve_s": "float64"})

    def trips_frame(self, requests: RequestTable, request_id: tuple[str, ...],
                    user_id: tuple[str, ...]) -> pd.DataFrame:
        """The ``trips`` table (:data:`TRIP_COLUMNS`): one row per request, in ``requests``
        order, stop ids as in the files; times in seconds since midnight (NaN when not
        reached), ``vehicle_id`` -1 when never assigned; ``status`` one of
        :data:`TRIP_STATUSES`, ``promised_pickup_by`` the promised latest pickup (NaN
        without a promise); ``t_booked``, ``t_cancel`` and ``no_show`` as in the request
        file (NaN, NaN, false when not given), ``t_no_show`` when the vehicle came for a
        rider who did not show up (NaN otherwise); with quotes, ``quoted_pickup`` (NaN for
        a request never quoted)."""
        z = self.zone
        status = np.where(np.isnan(self.t_dropoff), self.status, "served")
        promised = (np.full(len(self.t_pickup), np.nan) if requests.pickup_by is None
                    else np.asarray(requests.pickup_by, dtype=np.float64))
        df = pd.DataFrame({
            "request_id": list(request_id),
            "user_id": list(user_id),
            "passengers": requests.passengers.astype(np.int64),
            "pickup_stop": [z.stop_id[s] for s in requests.pickup],
            "dropoff_stop": [z.stop_id[s] for s in requests.dropoff],
            "t_request": requests.t_request.astype(np.float64),
            "t_assigned": self.t_assigned,
            "t_pickup": self.t_pickup,
            "t_dropoff": self.t_dropoff,
            "vehicle_id": self.vehicle,
            "direct_time_s": requests.direct_s.astype(np.float64),
            "status": pd.Series(status, dtype=object).astype(str),
            "promised_pickup_by": promised,
            "t_booked": self.t_booked,
            "t_cancel": self.t_cancel,
            "no_show": self.no_show,
            "t_no_show": self.t_no_show,
        })
        if self.quoted is not None:
            df["quoted_pickup"] = self.quoted
        return df
