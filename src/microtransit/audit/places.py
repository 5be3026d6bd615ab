"""Places per kind (rule 10 of :mod:`microtransit.audit`, docs/operating-rules.md "Audit"):
on every leg, the riders on board (from ``trips``) take no more seats and wheelchair places
than the vehicle's type has (a ``wheelchair`` rider takes one, its group's others seats).
Only with ``[[fleet]]`` groups (``fleet = N``: rule 3 checks the seats)."""

from __future__ import annotations

import numpy as np

from microtransit.audit._context import AuditContext
from microtransit.audit.fleet import fleet_specs
from microtransit.audit.tolerances import TOL


def check_places(ctx: AuditContext) -> list[str]:
    """Seats and wheelchair places on board never above the vehicle's."""
    if not ctx.scenario.fleet_groups:
        return []
    specs = fleet_specs(ctx)
    trips = ctx.trips
    wc = (trips["wheelchair"].to_numpy(dtype=bool) if "wheelchair" in trips
          else np.zeros(len(trips), dtype=bool))
    out = []
    for vid, legs in ctx.leg_rows.items():
        if not 0 <= vid < len(specs):
            out.append(f"vehicle {vid} is not in the fleet ({len(specs)} vehicles)")
            continue
        sp = specs[vid]
        mine = (trips["vehicle_id"] == vid).to_numpy()
        pick = trips["t_pickup"].to_numpy(dtype=float)[mine]
        drop = trips["t_dropoff"].to_numpy(dtype=float)[mine]
        pax = trips["passengers"].to_numpy(dtype=np.int64)[mine]
        w = wc[mine].astype(np.int64)
        for leg in legs:
            on = (pick <= leg.t_depart + TOL) & (drop >= leg.t_arrive - TOL)
            seats, places = int((pax - w)[on].sum()), int(w[on].sum())
            if seats > sp.seats or places > sp.wheelchair_places:
                out.append(f"vehicle {vid} ({sp.type}: {sp.seats} seats, "
                           f"{sp.wheelchair_places} wheelchair) leg at {leg.t_depart:.1f}: "
                           f"{seats} seat(s) and {places} wheelchair place(s) taken")
    return out
