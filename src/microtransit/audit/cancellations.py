"""Cancellations (docs/operating-rules.md "Cancellations and no-shows"): a rider who
cancelled is never picked up at or after ``t_cancel``; a trip is ``cancelled`` only when its
rider cancelled, and the trips carry the cancellation the day's requests give."""

from __future__ import annotations

from typing import Any

import numpy as np

from microtransit.audit._context import AuditContext, times_as_demanded
from microtransit.audit.tolerances import TOL


def check_cancellations(ctx: AuditContext) -> list[str]:
    """No pickup at or after ``t_cancel``; ``cancelled`` rows have one."""
    trips, demand = ctx.trips, ctx.demand
    if "t_cancel" not in trips.columns:
        return []
    out = times_as_demanded(trips, demand, "t_cancel")
    rows: list[Any] = ctx.trip_rows
    for row in rows:
        rid = str(row.request_id)
        c = float(row.t_cancel)
        if row.status == "cancelled" and not np.isfinite(c):
            out.append(f"request {rid}: cancelled, but its rider never cancelled")
        if np.isfinite(c) and np.isfinite(row.t_pickup) and row.t_pickup >= c - TOL:
            out.append(f"request {rid}: picked up at {row.t_pickup:.1f}, after its rider "
                       f"cancelled at {c:.1f}")
    return out
