"""Stops, loads and dwell (rules 3 and 4 of :mod:`microtransit.audit`, docs/design.md §4):
the vehicle stood at each pickup and drop-off stop at those times and at least a dwell after
each (events at one stop while the vehicle stands there share that dwell); loads never
exceed the capacity and equal what the legs report."""

from __future__ import annotations

from typing import Any

import numpy as np

from microtransit.audit._context import AuditContext
from microtransit.audit.tolerances import TOL


def check_stops_and_loads(ctx: AuditContext) -> list[str]:
    """Each pickup and drop-off where the vehicle stood, followed by a dwell there; loads
    within the capacity and as the legs report them."""
    trips, by_vehicle, stands = ctx.trips, ctx.by_vehicle, ctx.stands
    out = []
    capacity = ctx.scenario.dispatch.capacity
    dwell = ctx.dwell_s
    for vid, tv in trips.groupby("vehicle_id"):
        vid = int(vid)
        g = by_vehicle.get(vid)
        sv = stands.get(vid, [])
        trip_rows: list[Any] = list(tv.itertuples(index=False))
        for row in trip_rows:
            for what, stop, t in (("pickup", row.pickup_stop, row.t_pickup),
                                  ("drop-off", row.dropoff_stop, row.t_dropoff)):
                if not np.isfinite(t):
                    continue
                there = [s for s in sv if s.stop == stop and s.a - TOL <= t <= s.b + TOL]
                if not there:
                    out.append(
                        f"request {row.request_id}: vehicle {vid} was not at {stop} at {t:.1f}")
                elif all(s.b < t + dwell - TOL for s in there):
                    out.append(f"request {row.request_id}: {what} at {stop} at {t:.1f}, but "
                               f"vehicle {vid} left {there[0].b - t:.1f} s later (dwell "
                               f"{dwell:g} s)")
        if g is None:
            continue
        pick = tv["t_pickup"].to_numpy()
        drop = tv["t_dropoff"].to_numpy()
        pax = tv["passengers"].to_numpy()
        leg_rows: list[Any] = list(g.itertuples(index=False))
        for leg in leg_rows:
            on = (pick <= leg.t_depart + TOL) & (drop >= leg.t_arrive - TOL)
            load = int(pax[on].sum())
            # with fleet groups each vehicle has its own places (rule 10, audit/fleet.py)
            if load > capacity and not ctx.scenario.fleet_groups:
                out.append(f"vehicle {vid} leg at {leg.t_depart:.1f}: {load} persons on board")
            if load != leg.onboard_passengers or int(on.sum()) != leg.onboard_requests:
                out.append(f"vehicle {vid} leg at {leg.t_depart:.1f}: reports "
                           f"{leg.onboard_passengers} on board, trips say {load}")
    serving = set(trips["vehicle_id"].tolist())
    for vid, g in by_vehicle.items():
        if vid not in serving and (g["onboard_passengers"] > 0).any():
            out.append(f"vehicle {vid} carries passengers no trip names")
    return out


