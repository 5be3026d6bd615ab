"""Demand, trips and ride limits (rules 1 and 2 of :mod:`microtransit.audit`): every
request of the day once, as asked, served in order by a vehicle, and every ride within its
limit of the congested direct time recomputed from the raw graph (docs/design.md §1, §5),
or beyond it only by the no-show waits its vehicle made with the rider on board
(docs/operating-rules.md "Cancellations and no-shows")."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from microtransit.audit._context import AuditContext, union_spans
from microtransit.audit.tolerances import RIDE_TOL_S, TOL


def check_demand(ctx: AuditContext) -> list[str]:
    """Every request of the demand in ``trips`` exactly once, as it was asked; nothing else."""
    demand, zone = ctx.demand, ctx.zone
    out = []
    rows: dict[str, list[Any]] = {}
    for row in ctx.trip_rows:
        rows.setdefault(str(row.request_id), []).append(row)
    asked = set(demand.request_id)
    for n, rid in enumerate(demand.request_id):
        found = rows.get(rid, [])
        if not found:
            out.append(f"request {rid}: in the day's demand but not in trips")
            continue
        if len(found) > 1:
            out.append(f"request {rid}: {len(found)} rows in trips, one expected")
        row = found[0]
        want = {"user_id": demand.user_id[n],
                "pickup_stop": zone.stop_id[int(demand.pickup[n])],
                "dropoff_stop": zone.stop_id[int(demand.dropoff[n])],
                "passengers": int(demand.passengers[n])}
        for field, value in want.items():
            got = getattr(row, field)
            if str(got) != str(value):
                out.append(f"request {rid}: trips say {field} {got}, the demand {value}")
        t = float(demand.t_request[n])
        if not abs(float(row.t_request) - t) <= TOL:
            out.append(f"request {rid}: trips say t_request {float(row.t_request):.3f}, "
                       f"the demand {t:.3f}")
    for rid in rows:
        if rid not in asked:
            out.append(f"request {rid}: in trips but not in the day's demand")
    return out


#: what may become of a request (trips.status; docs/operating-rules.md "Outputs")
STATUSES = ("served", "rejected", "cancelled", "no_show")


def check_trips(ctx: AuditContext) -> list[str]:
    """Each served trip picked up once and dropped off later by a vehicle, assigned at an
    epoch boundary between its request (or its booking) and its pickup; a trip not served
    (rejected, cancelled, a no-show) has neither pickup nor drop-off."""
    trips = ctx.trips
    out = []
    sc = ctx.scenario
    epoch_s = sc.dispatch.epoch_s
    rows: list[Any] = ctx.trip_rows
    for row in rows:
        rid = row.request_id
        status = getattr(row, "status", "served")
        if status not in STATUSES:
            out.append(f"request {rid}: status {status!r}, not one of {', '.join(STATUSES)}")
            continue
        if status != "served":
            if np.isfinite(row.t_pickup) or np.isfinite(row.t_dropoff):
                out.append(f"request {rid}: {status}, but picked up at {row.t_pickup} and "
                           f"dropped off at {row.t_dropoff}")
            continue
        if not np.isfinite(row.t_pickup) or not np.isfinite(row.t_dropoff):
            out.append(f"request {rid}: not picked up and dropped off")
            continue
        if row.vehicle_id < 0:
            out.append(f"request {rid}: no vehicle")
        if row.t_pickup < row.t_request - TOL:
            out.append(f"request {rid}: negative wait ({row.t_pickup - row.t_request:.1f} s)")
        if not row.t_dropoff > row.t_pickup:
            out.append(f"request {rid}: dropped off at {row.t_dropoff} not after pickup")
        if not np.isfinite(row.t_assigned):
            out.append(f"request {rid}: picked up but never assigned")
            continue
        booked = float(getattr(row, "t_booked", np.nan))
        if not np.isfinite(booked) and row.t_assigned < row.t_request - TOL:
            # (a prebooked request's assignment is bounded by its booking: bookings.py)
            out.append(f"request {rid}: assigned at {row.t_assigned:.1f}, before its request "
                       f"at {row.t_request:.1f}")
        if row.t_assigned > row.t_pickup + TOL:
            out.append(f"request {rid}: assigned at {row.t_assigned:.1f}, after its pickup "
                       f"at {row.t_pickup:.1f}")
        k = (row.t_assigned - sc.service_window[0]) / epoch_s
        if abs(k - round(k)) * epoch_s > TOL:
            out.append(f"request {rid}: assigned at {row.t_assigned:.3f}, not an epoch boundary")
    if trips["request_id"].duplicated().any():
        out.append("a request id appears twice in trips")
    return out


def check_rides(ctx: AuditContext) -> list[str]:
    """``direct_time_s`` as the raw graph gives it, and every ride within its limit, or
    beyond it by at most :func:`no_show_delays` of its vehicle during the ride.

    The direct times are recomputed once per pickup stop for all its trips, and the
    limits compared as arrays; only the trips over their limit are visited one by one."""
    trips, roads = ctx.trips, ctx.roads
    p = ctx.scenario.dispatch
    index = ctx.zone.stop_index
    n = len(trips)
    rid = trips["request_id"].to_numpy(dtype=object)
    pu_stop = trips["pickup_stop"].to_numpy(dtype=object)
    do_stop = trips["dropoff_stop"].to_numpy(dtype=object)
    pu = np.array([index.get(s, -1) for s in pu_stop], dtype=np.int64)
    do = np.array([index.get(s, -1) for s in do_stop], dtype=np.int64)
    known = (pu >= 0) & (do >= 0)
    direct = np.full(n, np.nan)
    for i in np.unique(pu[known]):
        rows = np.flatnonzero(known & (pu == i))
        direct[rows] = roads.stop_times(int(i), do[rows])
    claimed = trips["direct_time_s"].to_numpy(dtype=np.float64)
    pick = trips["t_pickup"].to_numpy(dtype=np.float64)
    drop = trips["t_dropoff"].to_numpy(dtype=np.float64)
    with np.errstate(invalid="ignore"):
        wrong_direct = known & ~(np.abs(claimed - direct) <= TOL * np.maximum(1.0, direct))
        limit = np.maximum(p.ride_factor * direct, direct + p.ride_slack_s)
        ride = drop - pick
        too_long = known & np.isfinite(pick) & np.isfinite(drop) & (ride > limit + RIDE_TOL_S)
    vehicle = trips["vehicle_id"].to_numpy(dtype=np.int64)
    delays = no_show_delays(ctx) if too_long.any() else None
    out = []
    for k in np.flatnonzero(~known | wrong_direct | too_long):
        if not known[k]:
            stop = pu_stop[k] if pu[k] < 0 else do_stop[k]
            out.append(f"request {rid[k]}: stop {stop} is not a stop of the zone")
            continue
        d = float(direct[k])
        if wrong_direct[k]:
            out.append(f"request {rid[k]}: direct_time_s {float(claimed[k]):.3f} s, the "
                       f"raw graph says {d:.3f} s")
        if too_long[k]:
            assert delays is not None
            allowed = delays(int(vehicle[k]), float(pick[k]), float(drop[k]))
            if ride[k] > limit[k] + allowed + RIDE_TOL_S:
                waits = f" plus the no-show waits of its ride {allowed:.1f} s" \
                    if allowed > 0 else ""
                out.append(f"request {rid[k]}: on board {float(ride[k]):.1f} s, above its "
                           f"ride limit {float(limit[k]):.1f} s (max({p.ride_factor:g} x "
                           f"direct {d:.1f} s, direct + {p.ride_slack_s:g} s)){waits}")
    return out


def no_show_delays(ctx: AuditContext) -> Callable[[int, float, float], float]:
    """``f(vehicle, t0, t1)``: how long, within ``[t0, t1]``, the vehicle stood at a
    no-show's stop beyond the dwell its plan gave that pickup, in seconds.

    A plan counts a no-show as a pickup: it leaves the stop ``dwell_s`` after it; the
    vehicle instead waits ``no_show_wait_s`` from ``t_no_show`` (docs/operating-rules.md
    "Cancellations and no-shows"). The delay no planner could foresee is so the part of
    ``[t_no_show + dwell_s, t_no_show + no_show_wait_s]`` the vehicle really stood there
    (its stand in the legs); overlapping waits (two no-shows at one stop) count once.
    """
    trips = ctx.trips
    p = ctx.scenario.dispatch
    spans: dict[int, list[tuple[float, float]]] = {}
    if "t_no_show" in trips.columns and p.no_show_wait_s > p.dwell_s:
        t_ns = trips["t_no_show"].to_numpy(dtype=np.float64)
        for k in np.flatnonzero(np.isfinite(t_ns)):
            vid, t, stop = int(trips["vehicle_id"].iat[k]), float(t_ns[k]), \
                str(trips["pickup_stop"].iat[k])
            stood = [s.b for s in ctx.stands.get(vid, [])
                     if s.stop == stop and s.a - TOL <= t <= s.b + TOL]
            a, b = t + p.dwell_s, min(t + p.no_show_wait_s, max(stood, default=t))
            if b > a:
                spans.setdefault(vid, []).append((a, b))
    merged = {vid: union_spans(v) for vid, v in spans.items()}

    def within(vid: int, t0: float, t1: float) -> float:
        return sum(max(0.0, min(b, t1) - max(a, t0)) for a, b in merged.get(vid, ()))

    return within
