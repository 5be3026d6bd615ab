"""Prebooked rides (docs/operating-rules.md "Prebooked rides"): nothing is done for a
request before it is known (its ``t_booked``, else its ``t_request``), it is never picked up
before its ``t_request``, and the trips carry the booking the day's requests give."""

from __future__ import annotations

from typing import Any

import numpy as np

from microtransit.audit._context import AuditContext, times_as_demanded
from microtransit.audit.tolerances import TOL


def check_bookings(ctx: AuditContext) -> list[str]:
    """Assigned no earlier than booked; ``t_booked`` as the demand gives it."""
    trips, demand = ctx.trips, ctx.demand
    if "t_booked" not in trips.columns:
        return []
    out = times_as_demanded(trips, demand, "t_booked")
    rows: list[Any] = ctx.trip_rows
    for row in rows:
        rid = str(row.request_id)
        b = float(row.t_booked)
        if not np.isfinite(b):
            continue  # an immediate request: check_trips bounds it by t_request
        if b > row.t_request + TOL:
            out.append(f"request {rid}: booked at {b:.1f}, after its request time "
                       f"{row.t_request:.1f}")
        if np.isfinite(row.t_assigned) and row.t_assigned < b - TOL:
            out.append(f"request {rid}: assigned at {row.t_assigned:.1f}, before it was "
                       f"booked at {b:.1f}")
        if np.isfinite(row.t_pickup) and row.t_pickup < row.t_request - TOL:
            out.append(f"request {rid}: prebooked for {row.t_request:.1f} but picked up "
                       f"at {row.t_pickup:.1f}")
    return out
