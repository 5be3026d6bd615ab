"""Breaks (rule 10 of :mod:`microtransit.audit`, docs/operating-rules.md "Audit"): for every
shift a vehicle worked (any leg in it), it stood still at a stop, with no pickup or
drop-off, for each break's length from a start between the break's earliest and latest
start."""

from __future__ import annotations

from typing import Any

import numpy as np

from microtransit.audit._context import AuditContext
from microtransit.audit.fleet import fleet_specs
from microtransit.audit.tolerances import TOL


def check_breaks(ctx: AuditContext) -> list[str]:
    """Each break of a shift worked taken as configured: standing still at a stop, with no
    pickup or drop-off, its length from a start within [earliest, latest]."""
    if not ctx.scenario.fleet_groups:
        return []
    specs = fleet_specs(ctx)
    trips = ctx.trips
    out = []
    for sp in specs:
        if not sp.breaks:
            continue
        legs = ctx.by_vehicle.get(sp.vid)
        worked = [(s, e) for s, e in sp.shifts if legs is not None and (
            (legs["t_depart"] >= s - TOL) & (legs["t_depart"] <= e + TOL)).any()]
        mine = trips[trips["vehicle_id"] == sp.vid]
        events = np.sort(np.concatenate([mine["t_pickup"].to_numpy(dtype=float),
                                         mine["t_dropoff"].to_numpy(dtype=float)]))
        events = events[np.isfinite(events)]
        stands = ctx.stands.get(sp.vid, [])
        for b in sp.breaks:
            if not any(s <= b.earliest_s and b.latest_s <= e for s, e in worked):
                continue  # its shift was not worked
            if not _break_fits(stands, events, b.length_s, b.earliest_s, b.latest_s,
                               ctx.dwell_s):
                out.append(f"vehicle {sp.vid}: no break of {b.length_s:g} s starting within "
                           f"[{b.earliest_s:g}, {b.latest_s:g}] (standing at a stop, no "
                           "pickup or drop-off)")
    return out


def _break_fits(stands: list[Any], events: np.ndarray, length: float, earliest: float,
                latest: float, dwell: float) -> bool:
    """Whether some stand holds ``length`` seconds free of stop events (each occupying its
    dwell) starting within ``[earliest, latest]``."""
    for st in stands:
        # the free intervals of this stand: between its events' dwells
        inside = events[(events >= st.a - TOL) & (events <= st.b + TOL)]
        starts = [st.a, *(inside + dwell)]
        ends = [*inside, st.b]
        for a, e in zip(starts, ends, strict=True):
            t0 = max(a, earliest)
            if t0 <= latest + TOL and t0 + length <= e + TOL:
                return True
    return False
