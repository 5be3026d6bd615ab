"""Fleet rules (rule 10 of :mod:`microtransit.audit`, docs/operating-rules.md "Audit"),
checked from the tables and the scenario's ``[[fleet]]`` groups alone:

- *places per kind*: on every leg, the riders on board (from ``trips``) take no more seats
  and wheelchair places (a ``wheelchair`` rider takes one, its group's others seats) than
  the vehicle's type has;
- *shifts*: a vehicle with shifts picks up and drops off only within one of them, and
  starts no service leg outside them (its drive back to the end stop may end after);
- *breaks*: for every shift it worked (any leg in it), a vehicle stood still at a stop,
  with no pickup or drop-off, for the break's length from some start between the break's
  earliest and latest start.

Without ``[[fleet]]`` groups none of these apply (``fleet = N`` shuttles of
``dispatch.capacity`` seats, all day: rule 3 checks their seats).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from microtransit.audit._context import AuditContext
from microtransit.audit.tolerances import TOL
from microtransit.fleet import VehicleSpec, vehicle_specs


def _specs(ctx: AuditContext) -> list[VehicleSpec]:
    sc = ctx.scenario
    return vehicle_specs(sc.fleet_groups, fleet=sc.fleet, seats=sc.dispatch.capacity,
                         stop_index=ctx.zone.stop_index, zone_name=ctx.zone.name)


def check_places(ctx: AuditContext) -> list[str]:
    """Seats and wheelchair places on board never above the vehicle's."""
    if not ctx.scenario.fleet_groups:
        return []
    specs = _specs(ctx)
    trips = ctx.trips
    wc = (trips["wheelchair"].to_numpy(dtype=bool) if "wheelchair" in trips
          else np.zeros(len(trips), dtype=bool))
    out = []
    for vid, g in ctx.by_vehicle.items():
        if not 0 <= vid < len(specs):
            out.append(f"vehicle {vid} is not in the fleet ({len(specs)} vehicles)")
            continue
        sp = specs[vid]
        mine = (trips["vehicle_id"] == vid).to_numpy()
        pick = trips["t_pickup"].to_numpy(dtype=float)[mine]
        drop = trips["t_dropoff"].to_numpy(dtype=float)[mine]
        pax = trips["passengers"].to_numpy(dtype=np.int64)[mine]
        w = wc[mine].astype(np.int64)
        legs: list[Any] = list(g.itertuples(index=False))
        for leg in legs:
            on = (pick <= leg.t_depart + TOL) & (drop >= leg.t_arrive - TOL)
            seats, places = int((pax - w)[on].sum()), int(w[on].sum())
            if seats > sp.seats or places > sp.wheelchair_places:
                out.append(f"vehicle {vid} ({sp.type}: {sp.seats} seats, "
                           f"{sp.wheelchair_places} wheelchair) leg at {leg.t_depart:.1f}: "
                           f"{seats} seat(s) and {places} wheelchair place(s) taken")
    return out


def check_shifts(ctx: AuditContext) -> list[str]:
    """No pickup, drop-off or service leg of a vehicle outside its shifts."""
    if not ctx.scenario.fleet_groups:
        return []
    specs = _specs(ctx)
    out = []

    def inside(sp: VehicleSpec, t: float) -> bool:
        return any(s - TOL <= t <= e + TOL for s, e in sp.shifts)

    rows: list[Any] = list(ctx.trips.itertuples(index=False))
    for row in rows:
        vid = int(row.vehicle_id)
        if not 0 <= vid < len(specs) or not specs[vid].shifts:
            continue
        for what, t in (("pickup", row.t_pickup), ("drop-off", row.t_dropoff)):
            if np.isfinite(t) and not inside(specs[vid], float(t)):
                out.append(f"request {row.request_id}: {what} at {t:.1f} by vehicle {vid} "
                           f"outside its shifts {_shifts_text(specs[vid])}")
    for vid, g in ctx.by_vehicle.items():
        if not 0 <= vid < len(specs) or not specs[vid].shifts:
            continue
        legs: list[Any] = list(g.itertuples(index=False))
        for leg in legs:
            if leg.kind == "service" and not inside(specs[vid], float(leg.t_depart)):
                out.append(f"vehicle {vid}: service leg at {leg.t_depart:.1f} outside its "
                           f"shifts {_shifts_text(specs[vid])}")
    return out


def _shifts_text(sp: VehicleSpec) -> str:
    return ", ".join(f"[{s:g}, {e:g}]" for s, e in sp.shifts)


def check_breaks(ctx: AuditContext) -> list[str]:
    """Each break of a shift worked taken as configured: standing still at a stop, with no
    pickup or drop-off, its length from a start within [earliest, latest]."""
    if not ctx.scenario.fleet_groups:
        return []
    specs = _specs(ctx)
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
