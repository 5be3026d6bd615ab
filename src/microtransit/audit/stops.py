"""Stops, loads and dwell (rules 3 and 4 of :mod:`microtransit.audit`, docs/design.md §4):
the vehicle stood at each pickup and drop-off stop at those times and at least a dwell after
each (events at one stop while the vehicle stands there share that dwell); loads never
exceed the capacity and equal what the legs report."""

from __future__ import annotations

import numpy as np
import pandas as pd

from microtransit.audit._context import AuditContext, Stand
from microtransit.audit.tolerances import TOL


def check_stops_and_loads(ctx: AuditContext) -> list[str]:
    """Each pickup and drop-off where the vehicle stood, followed by a dwell there; loads
    within the capacity and as the legs report them.

    Per vehicle, every stop event is matched against every stand, and every leg against
    every trip, as arrays; only the events and legs at fault are visited one by one."""
    trips, by_vehicle, stands = ctx.trips, ctx.by_vehicle, ctx.stands
    out: list[str] = []
    capacity = ctx.scenario.dispatch.capacity
    dwell = ctx.dwell_s
    for vid, tv in ctx.trips_by_vehicle:
        g = by_vehicle.get(vid)
        out += _events_at_stands(vid, tv, stands.get(vid, []), dwell)
        if g is not None:
            out += _loads(ctx, vid, tv, g, capacity)
    serving = set(trips["vehicle_id"].tolist())
    for vid, g in by_vehicle.items():
        if vid not in serving and (g["onboard_passengers"] > 0).any():
            out.append(f"vehicle {vid} carries passengers no trip names")
    return out


def _events_at_stands(vid: int, tv: pd.DataFrame, sv: list[Stand], dwell: float) -> list[str]:
    """Each pickup and drop-off (in trip order, the pickup first) at a stand of the
    vehicle at that stop and time, which lasts a dwell after it."""
    rid = tv["request_id"].to_numpy(dtype=object)
    # events in the order trip 0 pickup, trip 0 drop-off, trip 1 pickup, ...
    stop = np.column_stack([tv["pickup_stop"].to_numpy(dtype=object),
                            tv["dropoff_stop"].to_numpy(dtype=object)]).ravel()
    t = np.column_stack([tv["t_pickup"].to_numpy(dtype=np.float64),
                         tv["t_dropoff"].to_numpy(dtype=np.float64)]).ravel()
    s_stop = np.array([st.stop for st in sv], dtype=object)
    s_a = np.array([st.a for st in sv], dtype=np.float64)
    s_b = np.array([st.b for st in sv], dtype=np.float64)
    there = ((stop[:, None] == s_stop[None, :]) & (s_a[None, :] - TOL <= t[:, None])
             & (t[:, None] <= s_b[None, :] + TOL))
    nowhere = ~there.any(axis=1)
    short = ~nowhere & ~(there & ~(s_b[None, :] < t[:, None] + dwell - TOL)).any(axis=1)
    out = []
    for e in np.flatnonzero(np.isfinite(t) & (nowhere | short)):
        r, what = rid[e // 2], ("pickup", "drop-off")[e % 2]
        if nowhere[e]:
            out.append(f"request {r}: vehicle {vid} was not at {stop[e]} at {t[e]:.1f}")
        else:
            first = float(s_b[np.flatnonzero(there[e])[0]])
            out.append(f"request {r}: {what} at {stop[e]} at {t[e]:.1f}, but "
                       f"vehicle {vid} left {first - t[e]:.1f} s later (dwell "
                       f"{dwell:g} s)")
    return out


def _loads(ctx: AuditContext, vid: int, tv: pd.DataFrame, g: pd.DataFrame,
           capacity: int) -> list[str]:
    """Each leg's load within the capacity and as the leg reports it."""
    pick = tv["t_pickup"].to_numpy()
    drop = tv["t_dropoff"].to_numpy()
    pax = tv["passengers"].to_numpy()
    dep = g["t_depart"].to_numpy()
    arr = g["t_arrive"].to_numpy()
    on = (pick[None, :] <= dep[:, None] + TOL) & (drop[None, :] >= arr[:, None] - TOL)
    # a leg that reaches the pickup stop no later than the pickup is its approach, even
    # when it takes no time (a vehicle rerouted back to the stop it was just leaving,
    # SFL III): the rider boards after it
    approach = ((g["to_stop"].to_numpy()[:, None] == tv["pickup_stop"].to_numpy()[None, :])
                & (arr[:, None] <= pick[None, :] + TOL))
    on &= ~approach
    load = np.where(on, pax[None, :], 0).sum(axis=1)
    count = on.sum(axis=1)
    reported = g["onboard_passengers"].to_numpy()
    requests = g["onboard_requests"].to_numpy()
    # with fleet groups each vehicle has its own places (rule 10, audit/fleet.py)
    over = (load > capacity) & (not ctx.scenario.fleet_groups)
    wrong = (load != reported) | (count != requests)
    out = []
    for k in np.flatnonzero(over | wrong):
        if over[k]:
            out.append(f"vehicle {vid} leg at {dep[k]:.1f}: {int(load[k])} persons on board")
        if wrong[k]:
            out.append(f"vehicle {vid} leg at {dep[k]:.1f}: reports "
                       f"{reported[k]} on board, trips say {int(load[k])}")
    return out
