"""Pickup promises (docs/operating-rules.md "Promises and rejection"): each trip's promise
is the one the scenario gives it (with quotes: its quote plus the slack, within the cap), a
rejected request had one (with quotes: was never quoted; with shifts: none is needed), and
a served rider was picked up by it, or later only by the delays its planner could not
know: the response delays its vehicle's driver drew, and the no-show waits its vehicle
made, between the assignment and the pickup."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from microtransit.audit._context import AuditContext
from microtransit.audit.tolerances import RIDE_TOL_S, TOL


def expected_promises(trips: pd.DataFrame, ctx: AuditContext) -> np.ndarray:
    """Each trip's promised latest pickup under the scenario (+inf: none), from its
    ``t_request`` and ``t_booked``."""
    p = ctx.scenario.dispatch
    tr = trips["t_request"].to_numpy(dtype=float)
    booked = trips["t_booked"].to_numpy(dtype=float) if "t_booked" in trips.columns \
        else np.full(len(trips), np.nan)
    with np.errstate(invalid="ignore"):
        prebooked = np.isfinite(booked) & (booked < tr)
    by = tr + p.max_wait_s if p.max_wait_s > 0 else np.full(len(trips), np.inf)
    if p.prebook_window_s > 0:
        by = np.where(prebooked, tr + p.prebook_window_s, by)
    if p.quote == "at-request" and "quoted_pickup" in trips.columns:
        q = trips["quoted_pickup"].to_numpy(dtype=float)
        with np.errstate(invalid="ignore"):
            by = np.where(np.isfinite(q), np.minimum(q + p.quote_slack_s, by), by)
    return by


def check_quotes(trips: pd.DataFrame) -> list[str]:
    """With quotes: a quote is not before its request nor its decision, every request
    that was served (or assigned) was quoted, and a rejected one never was."""
    out = []
    q = trips["quoted_pickup"].to_numpy(dtype=float)
    tr = trips["t_request"].to_numpy(dtype=float)
    ta = trips["t_assigned"].to_numpy(dtype=float)
    status = trips["status"].to_numpy()
    for k, rid in enumerate(trips["request_id"]):
        if status[k] == "rejected":
            if np.isfinite(q[k]):
                out.append(f"request {rid}: rejected, but quoted a pickup at {q[k]:.1f}")
            continue
        if np.isfinite(ta[k]) and not np.isfinite(q[k]):
            out.append(f"request {rid}: assigned at {ta[k]:.1f} without a quote")
        if np.isfinite(q[k]) and (q[k] < tr[k] - TOL or q[k] < ta[k] - TOL):
            out.append(f"request {rid}: quoted pickup {q[k]:.1f} before its request "
                       f"{tr[k]:.1f} or its decision {ta[k]:.1f}")
    return out


def check_promises(ctx: AuditContext) -> list[str]:
    """Promises as configured, given or refused at once, and kept."""
    trips = ctx.trips
    if "promised_pickup_by" not in trips.columns:
        return []
    quotes = ctx.scenario.dispatch.quote == "at-request"
    # with shifts a request no shift can serve is rejected without a promise
    shifts = any(g.shifts for g in ctx.scenario.fleet_groups)
    out = check_quotes(trips) if quotes and "quoted_pickup" in trips.columns else []
    want = expected_promises(trips, ctx)
    got = trips["promised_pickup_by"].to_numpy(dtype=float)
    status = trips["status"].to_numpy() if "status" in trips.columns \
        else np.full(len(trips), "served")
    unforeseen = _unforeseen_delays(ctx)
    rows: list[Any] = ctx.trip_rows
    for k, row in enumerate(rows):
        rid = row.request_id
        w, g = want[k], got[k]
        if np.isfinite(w) != np.isfinite(g) or (np.isfinite(w) and abs(w - g) > TOL):
            out.append(f"request {rid}: promised_pickup_by {g}, the scenario promises {w}")
            continue
        if status[k] == "rejected":
            if not np.isfinite(w) and not quotes and not shifts:
                out.append(f"request {rid}: rejected, but it had no promise to refuse")
            if row.vehicle_id >= 0 or np.isfinite(row.t_assigned):
                out.append(f"request {rid}: rejected, but assigned to vehicle "
                           f"{row.vehicle_id} at {row.t_assigned}")
            continue
        if not np.isfinite(w) or not np.isfinite(row.t_pickup):
            continue
        late = float(row.t_pickup) - w
        if late <= RIDE_TOL_S:
            continue
        allowed = unforeseen(int(row.vehicle_id), float(row.t_assigned), float(row.t_pickup))
        if late > allowed + RIDE_TOL_S:
            out.append(f"request {rid}: picked up at {row.t_pickup:.1f}, {late:.1f} s after "
                       f"its promise {w:.1f}; its vehicle's unforeseen delays (response, "
                       f"no-show waits) since its assignment: {allowed:.1f} s")
    return out


def _unforeseen_delays(ctx: AuditContext):  # type: ignore[no-untyped-def]
    """``f(vehicle, t0, t1)``: the response delays drawn for the vehicle in ``[t0, t1]``
    (with what was left after ``t0`` of one drawn before) and the no-show waits it made
    then, in seconds."""
    responses, trips = ctx.responses, ctx.trips
    wait = ctx.scenario.dispatch.no_show_wait_s
    draws = {int(v): g for v, g in responses.groupby("vehicle_id")} if len(responses) else {}
    shows: dict[int, np.ndarray] = {}
    if "t_no_show" in trips.columns:
        ns = trips[np.isfinite(trips["t_no_show"].to_numpy(dtype=float))]
        shows = {int(v): g["t_no_show"].to_numpy(dtype=float) for v, g in ns.groupby("vehicle_id")}

    def within(vid: int, t0: float, t1: float) -> float:
        total = 0.0
        g = draws.get(vid)
        if g is not None:
            # a delay drawn in [t0, t1], or the rest after t0 of one drawn before t0 that
            # the driver had not yet responded to then (the planner knows neither)
            t = g["t"].to_numpy(dtype=float)
            end = t + g["delay_s"].to_numpy(dtype=float)
            live = (t <= t1 + TOL) & (end >= t0 - TOL)
            total += float((end[live] - np.maximum(t[live], t0)).sum())
        s = shows.get(vid)
        if s is not None:
            total += wait * int(((s >= t0 - TOL) & (s <= t1 + TOL)).sum())
        return total

    return within
