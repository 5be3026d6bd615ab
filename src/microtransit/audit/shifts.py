"""Shifts (rule 10 of :mod:`microtransit.audit`, docs/operating-rules.md "Audit"): a vehicle
with shifts picks up and drops off only within one of them and starts no service leg outside
them (its drive back to its end stop may end after)."""

from __future__ import annotations

from typing import Any

import numpy as np

from microtransit.audit._context import AuditContext
from microtransit.audit.fleet import fleet_specs
from microtransit.audit.tolerances import TOL
from microtransit.fleet import VehicleSpec


def check_shifts(ctx: AuditContext) -> list[str]:
    """No pickup, drop-off or service leg of a vehicle outside its shifts."""
    if not ctx.scenario.fleet_groups:
        return []
    specs = fleet_specs(ctx)
    out = []

    def inside(sp: VehicleSpec, t: float) -> bool:
        return any(s - TOL <= t <= e + TOL for s, e in sp.shifts)

    rows: list[Any] = ctx.trip_rows
    for row in rows:
        vid = int(row.vehicle_id)
        if not 0 <= vid < len(specs) or not specs[vid].shifts:
            continue
        for what, t in (("pickup", row.t_pickup), ("drop-off", row.t_dropoff)):
            if np.isfinite(t) and not inside(specs[vid], float(t)):
                out.append(f"request {row.request_id}: {what} at {t:.1f} by vehicle {vid} "
                           f"outside its shifts {_shifts_text(specs[vid])}")
    for vid, legs in ctx.leg_rows.items():
        if not 0 <= vid < len(specs) or not specs[vid].shifts:
            continue
        for leg in legs:
            if leg.kind == "service" and not inside(specs[vid], float(leg.t_depart)):
                out.append(f"vehicle {vid}: service leg at {leg.t_depart:.1f} outside its "
                           f"shifts {_shifts_text(specs[vid])}")
    return out


def _shifts_text(sp: VehicleSpec) -> str:
    return ", ".join(f"[{s:g}, {e:g}]" for s, e in sp.shifts)
