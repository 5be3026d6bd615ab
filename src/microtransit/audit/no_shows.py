"""No-shows (docs/operating-rules.md "Cancellations and no-shows"): a rider marked
``no_show`` never rides; a ``no_show`` trip names the vehicle that came, and that vehicle
stood at the pickup stop from ``t_no_show`` for at least ``no_show_wait_s``."""

from __future__ import annotations

from typing import Any

import numpy as np

from microtransit.audit._context import AuditContext
from microtransit.audit.tolerances import TOL


def check_no_shows(ctx: AuditContext) -> list[str]:
    """No-show riders never ride; each no-show waited ``no_show_wait_s`` at its stop."""
    trips, demand = ctx.trips, ctx.demand
    if "no_show" not in trips.columns:
        return []
    out = []
    wait = ctx.scenario.dispatch.no_show_wait_s
    absent = dict(zip(demand.request_id, demand.no_show.tolist(), strict=True))
    rows: list[Any] = ctx.trip_rows
    for row in rows:
        rid = str(row.request_id)
        flag = bool(row.no_show)
        if rid in absent and absent[rid] != flag:
            out.append(f"request {rid}: trips say no_show {flag}, the demand {absent[rid]}")
        if flag and np.isfinite(row.t_pickup):
            out.append(f"request {rid}: its rider did not show up, but was picked up at "
                       f"{row.t_pickup:.1f}")
        if row.status != "no_show":
            continue
        t = float(row.t_no_show)
        if not flag:
            out.append(f"request {rid}: a no-show, but its rider was there")
        if not np.isfinite(t) or row.vehicle_id < 0:
            out.append(f"request {rid}: a no-show without the time or vehicle that came")
            continue
        if t < row.t_request - TOL:
            out.append(f"request {rid}: the vehicle gave up on its rider at {t:.1f}, before "
                       f"the request time {row.t_request:.1f}")
        if int(row.vehicle_id) not in ctx.by_vehicle:
            continue  # it never moved: it stood at its first stop all day
        sv = ctx.stands[int(row.vehicle_id)]
        there = [s for s in sv if s.stop == row.pickup_stop and s.a - TOL <= t <= s.b + TOL]
        if not there:
            out.append(f"request {rid}: vehicle {row.vehicle_id} was not at "
                       f"{row.pickup_stop} at {t:.1f} for the no-show")
        elif max(s.b for s in there) < t + wait - TOL:
            out.append(f"request {rid}: vehicle {row.vehicle_id} left {row.pickup_stop} "
                       f"{max(s.b for s in there) - t:.1f} s after the no-show's time, "
                       f"before no_show_wait_s = {wait:g} s")
    return out
