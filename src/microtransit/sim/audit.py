"""An independent check of a run's output tables.

It reads only ``trips`` and ``legs`` (and the zone), never the engine's state, and
rebuilds what must hold: every request picked up once and dropped off once, later, by
the same vehicle, which stood at those stops then; loads never above capacity and equal
to what the legs report; each vehicle's legs continuous in time and place; leg times and
distances equal to the zone's paths (cut legs included); no negative wait; idle vehicles
waiting only at idle stops.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

import numpy as np
import pandas as pd

from microtransit.errors import AuditError
from microtransit.zone.model import Position, Zone

TOL = 1e-6


@dataclass(frozen=True)
class AuditLimits:
    """What the audit allows: capacity, and how long a vehicle may stand at a non-idle stop."""

    capacity: int = 6
    dwell_s: float = 30.0
    epoch_s: float = 30.0
    max_response_s: float = 300.0
    park_anywhere: bool = False  # RebalanceParams.park == "anywhere": no idle-stop rule

    @property
    def max_stand_s(self) -> float:
        # a dwell, the epoch until the next decision, a driver's response, one more epoch
        return self.dwell_s + 2 * self.epoch_s + self.max_response_s


def audit_run(
    zone: Zone,
    trips: pd.DataFrame,
    legs: pd.DataFrame,
    *,
    limits: AuditLimits,
    idle_schedule: Sequence[tuple[float, Sequence[int]]],
) -> list[str]:
    """Return every violation found (empty when the run is sound)."""
    problems: list[str] = []
    problems += _check_trips(trips)
    by_vehicle = {int(v): g.sort_values(["t_depart", "t_arrive"], kind="stable")
                  for v, g in legs.groupby("vehicle_id")}
    for vid, g in by_vehicle.items():
        problems += _check_legs(zone, vid, g)
    problems += _check_stops_and_loads(trips, by_vehicle, limits)
    if not limits.park_anywhere:
        problems += _check_idle(zone, by_vehicle, trips, limits, idle_schedule)
    return problems


def assert_valid_run(zone: Zone, trips: pd.DataFrame, legs: pd.DataFrame, *,
                     limits: AuditLimits,
                     idle_schedule: Sequence[tuple[float, Sequence[int]]]) -> None:
    """Raise :class:`AuditError` listing the violations, if any."""
    problems = audit_run(zone, trips, legs, limits=limits, idle_schedule=idle_schedule)
    if problems:
        shown = "\n  ".join(problems[:20])
        more = f"\n  ... and {len(problems) - 20} more" if len(problems) > 20 else ""
        raise AuditError(f"run audit failed with {len(problems)} violation(s):\n  {shown}{more}")


def _check_trips(trips: pd.DataFrame) -> list[str]:
    out = []
    rows: list[Any] = list(trips.itertuples(index=False))
    for row in rows:
        rid = row.request_id
        if not np.isfinite(row.t_pickup) or not np.isfinite(row.t_dropoff):
            out.append(f"request {rid}: not picked up and dropped off")
            continue
        if row.vehicle_id < 0:
            out.append(f"request {rid}: no vehicle")
        if row.t_pickup < row.t_request - TOL:
            out.append(f"request {rid}: negative wait ({row.t_pickup - row.t_request:.1f} s)")
        if not row.t_dropoff > row.t_pickup:
            out.append(f"request {rid}: dropped off at {row.t_dropoff} not after pickup")
    if trips["request_id"].duplicated().any():
        out.append("a request id appears twice in trips")
    return out


def _check_legs(zone: Zone, vid: int, g: pd.DataFrame) -> list[str]:
    out = []
    prev = None
    prev_pos: Position | None = None
    legs: list[Any] = list(g.itertuples(index=False))
    for row in legs:
        where = f"vehicle {vid} leg at {row.t_depart:.1f}"
        if row.t_arrive < row.t_depart - TOL:
            out.append(f"{where}: arrives before it departs")
        if prev is not None:
            if row.t_depart < prev.t_arrive - TOL:
                out.append(f"{where}: departs before its previous leg arrived (two places)")
            if row.from_stop != prev.to_stop or abs(row.from_lat - prev.to_lat) > 1e-9 \
                    or abs(row.from_lon - prev.to_lon) > 1e-9:
                out.append(f"{where}: starts where its previous leg did not end")
            if row.from_stop == "" and abs(row.t_depart - prev.t_arrive) > TOL:
                out.append(f"{where}: stood still in the middle of a road")
        target = zone.stop_index.get(row.target_stop)
        if target is None:
            out.append(f"{where}: unknown target stop {row.target_stop!r}")
            prev, prev_pos = row, None
            continue
        if row.from_stop != "":
            leg = zone.leg(zone.stop_index[row.from_stop], target)
        elif prev_pos is not None:
            leg = zone.leg_from(prev_pos, target)
        else:
            out.append(f"{where}: starts at a position with no cut leg before it")
            prev, prev_pos = row, None
            continue
        elapsed = row.t_arrive - row.t_depart
        if row.to_stop != "":
            if row.to_stop != row.target_stop:
                out.append(f"{where}: ends at {row.to_stop} but was heading for {row.target_stop}")
            if abs(elapsed - leg.duration_s) > TOL:
                out.append(f"{where}: took {elapsed:.3f} s, the zone says {leg.duration_s:.3f} s")
            if abs(row.distance_m - leg.distance_m) > 1e-3:
                out.append(f"{where}: {row.distance_m:.1f} m, the zone says {leg.distance_m:.1f} m")
            prev_pos = None
        else:
            if elapsed > leg.duration_s + TOL:
                out.append(f"{where}: cut leg longer than its path")
            pos = leg.position(elapsed)
            if abs(row.distance_m - pos.dist_done_m) > 1e-3 or abs(row.to_lat - pos.lat) > 1e-9 \
                    or abs(row.to_lon - pos.lon) > 1e-9:
                out.append(f"{where}: cut leg does not end on its path")
            prev_pos = pos
        prev = row
    return out


def _stand_intervals(g: pd.DataFrame) -> list[tuple[str, float, float]]:
    """(stop, from, to) for each time the vehicle stood at a stop between two legs."""
    rows: list[Any] = list(g.itertuples(index=False))
    out = []
    for a, b in pairwise(rows):
        if a.to_stop != "":
            out.append((a.to_stop, a.t_arrive, b.t_depart))
    if rows and rows[-1].to_stop != "":
        out.append((rows[-1].to_stop, rows[-1].t_arrive, np.inf))
    return out


def _check_stops_and_loads(trips: pd.DataFrame, by_vehicle: dict[int, pd.DataFrame],
                           limits: AuditLimits) -> list[str]:
    out = []
    for vid, tv in trips.groupby("vehicle_id"):
        vid = int(vid)
        g = by_vehicle.get(vid)
        stands = _stand_intervals(g) if g is not None else []
        first_stop = g.iloc[0]["from_stop"] if g is not None and len(g) else None
        first_t = g.iloc[0]["t_depart"] if g is not None and len(g) else np.inf
        trip_rows: list[Any] = list(tv.itertuples(index=False))
        for row in trip_rows:
            for stop, t in ((row.pickup_stop, row.t_pickup), (row.dropoff_stop, row.t_dropoff)):
                there = any(s == stop and a - TOL <= t <= b + TOL for s, a, b in stands) or (
                    stop == first_stop and t <= first_t + TOL)
                if not there:
                    out.append(
                        f"request {row.request_id}: vehicle {vid} was not at {stop} at {t:.1f}")
        if g is None:
            continue
        pick = tv["t_pickup"].to_numpy()
        drop = tv["t_dropoff"].to_numpy()
        pax = tv["passengers"].to_numpy()
        leg_rows: list[Any] = list(g.itertuples(index=False))
        for leg in leg_rows:
            on = (pick <= leg.t_depart + TOL) & (drop >= leg.t_arrive - TOL)
            load = int(pax[on].sum())
            if load > limits.capacity:
                out.append(f"vehicle {vid} leg at {leg.t_depart:.1f}: {load} persons on board")
            if load != leg.onboard_passengers or int(on.sum()) != leg.onboard_requests:
                out.append(f"vehicle {vid} leg at {leg.t_depart:.1f}: reports "
                           f"{leg.onboard_passengers} on board, trips say {load}")
    serving = set(trips["vehicle_id"].tolist())
    for vid, g in by_vehicle.items():
        if vid not in serving and (g["onboard_passengers"] > 0).any():
            out.append(f"vehicle {vid} carries passengers no trip names")
    return out


def _idle_set_at(idle_schedule: Sequence[tuple[float, Sequence[int]]], t: float) -> set[int]:
    current: set[int] = set()
    for start, stops in idle_schedule:
        if start <= t + TOL:
            current = set(int(s) for s in stops)
    return current


def _check_idle(zone: Zone, by_vehicle: dict[int, pd.DataFrame], trips: pd.DataFrame,
                limits: AuditLimits,
                idle_schedule: Sequence[tuple[float, Sequence[int]]]) -> list[str]:
    out = []
    for vid, g in by_vehicle.items():
        for stop, a, b in _stand_intervals(g):
            s = zone.stop_index[stop]
            if b - a <= limits.max_stand_s + TOL:
                continue
            if s in _idle_set_at(idle_schedule, a) or s in _idle_set_at(idle_schedule, b):
                continue
            if np.isinf(b):
                out.append(f"vehicle {vid} ends the day at {stop}, not an idle stop")
            else:
                out.append(f"vehicle {vid} stood {b - a:.0f} s at {stop}, not an idle stop")
    return out
