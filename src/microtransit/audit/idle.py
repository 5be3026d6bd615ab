"""Idle stops (rules 8 and 9 of :mod:`microtransit.audit`, docs/design.md §2, §8): the SFL IV
idle stops recomputed per shift from the day's requests and the engine's claimed schedule
checked against them; no vehicle waiting long at a stop that is not an idle stop, and every
vehicle ending the day at one."""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise
from typing import Any

import numpy as np
import pandas as pd

from microtransit._types import IntArray
from microtransit.audit._context import AuditContext, Stand, records, union_spans
from microtransit.audit.roads import Roads
from microtransit.audit.tolerances import TOL
from microtransit.config import Scenario
from microtransit.zone.model import Zone

SHIFT_SPLIT_S = 13 * 3600.0  # docs/design.md §8: the paper's shift change


def _shifts(start: float, end: float) -> list[tuple[float, float]]:
    """docs/design.md §8: split at 13:00 when it falls strictly inside the service hours."""
    if start < SHIFT_SPLIT_S < end:
        return [(start, SHIFT_SPLIT_S), (SHIFT_SPLIT_S, end)]
    return [(start, end)]


def _shift_rule(zone: Zone, trips: pd.DataFrame, scenario: Scenario, roads: Roads,
                ) -> list[tuple[float, list[tuple[int, int, float]], IntArray]]:
    """Per shift: its start, every candidate stop's ``(stop, count, closeness)`` and the
    idle stops the rule picks (docs/design.md §8)."""
    n_idle = len(zone.idle_stops)
    windows = _shifts(*scenario.service_window)
    pick = np.array([zone.stop_index[s] for s in trips["pickup_stop"]], dtype=np.int64)
    tr = trips["t_request"].to_numpy(dtype=np.float64)
    out = []
    for k, (start, end) in enumerate(windows):
        last = k == len(windows) - 1
        mine = pick[(tr >= start) & ((tr <= end) if last else (tr < end))]
        values, counts = np.unique(mine, return_counts=True)
        close = np.array([roads.stop_times(int(s), mine).sum() for s in values])
        keyed = sorted(zip(values.tolist(), counts.tolist(), close.tolist(), strict=True),
                       key=lambda x: (-x[1], round(x[2], 6), x[0]))
        chosen = [s for s, _, _ in keyed[:n_idle]]
        for s in zone.idle_stops:
            if len(chosen) == n_idle:
                break
            if int(s) not in chosen:
                chosen.append(int(s))
        out.append((start, keyed, np.array(chosen, dtype=np.int64)))
    return out


def _idle_schedule(zone: Zone, trips: pd.DataFrame, scenario: Scenario,
                   roads: Roads) -> list[tuple[float, set[int]]]:
    if not scenario.moving_idle_stops:
        return [(scenario.service_window[0], {int(s) for s in zone.idle_stops})]
    return [(start, {int(s) for s in chosen})
            for start, _, chosen in _shift_rule(zone, trips, scenario, roads)]


def check_claimed_schedule(ctx: AuditContext) -> list[str]:
    """SFL IV: the engine's claimed idle-stop schedule, when given, an optimal choice under
    the rule (rule 8)."""
    claimed = ctx.idle_schedule
    if claimed is None or not ctx.scenario.moving_idle_stops:
        return []
    day_end = ctx.day_end
    rule = _shift_rule(ctx.zone, ctx.trips, ctx.scenario, ctx.roads)
    # a shift that starts after the day is over (every vehicle parked) never takes effect
    due = sum(1 for start, _, _ in rule if start < day_end - TOL)
    if not due <= len(claimed) <= len(rule):
        return [f"SFL IV: {len(claimed)} idle-stop changes, the day has {len(rule)} shift(s), "
                f"{due} of them before the day ended"]
    out = []
    for (t, stops), (start, keyed, chosen) in zip(claimed, rule[:len(claimed)], strict=True):
        got = [int(s) for s in stops]
        if abs(t - start) > TOL:
            out.append(f"SFL IV: idle stops changed at {t:.1f}, the shift starts at {start:.1f}")
        if got == chosen.tolist():
            continue
        # equally good under the rule (a tie in closeness within rounding) is still right
        key = {s: (c, cl) for s, c, cl in keyed}
        same = len(got) == len(chosen) == len(set(got)) and all(
            _tied(key, a, b) for a, b in zip(got, chosen.tolist(), strict=True))
        if not same:
            out.append(f"SFL IV shift at {start:.1f}: idle stops {got}, the day's demand gives "
                       f"{chosen.tolist()}")
    return out


def _tied(key: dict[int, tuple[int, float]], a: int, b: int) -> bool:
    """Stops ``a`` and ``b`` rank equal under the SFL IV rule (count, then closeness)."""
    return a == b or (a in key and b in key and key[a][0] == key[b][0]
                      and abs(key[a][1] - key[b][1]) <= 1e-6)


def _idle_set_at(schedule: Sequence[tuple[float, set[int]]], t: float) -> set[int]:
    current: set[int] = set()
    for start, stops in schedule:
        if start <= t + TOL or not current:
            current = stops
    return current


def _stop_events(trips: pd.DataFrame,
                 by_vehicle: Sequence[tuple[int, pd.DataFrame]] | None = None,
                 ) -> dict[int, list[tuple[str, float]]]:
    """Each vehicle's pickups, drop-offs and no-shows (it came for a rider who was not
    there) as ``(stop, t)``, in time order. ``by_vehicle``: ``trips`` split by vehicle
    (:attr:`AuditContext.trips_by_vehicle`), when the caller has it."""
    out: dict[int, list[tuple[str, float]]] = {}
    groups = trips.groupby("vehicle_id") if by_vehicle is None else by_vehicle
    for vid, tv in groups:
        events = [(str(s), float(t)) for s, t in zip(tv["pickup_stop"], tv["t_pickup"],
                                                     strict=True) if np.isfinite(t)]
        events += [(str(s), float(t)) for s, t in zip(tv["dropoff_stop"], tv["t_dropoff"],
                                                      strict=True) if np.isfinite(t)]
        if "t_no_show" in tv.columns:
            events += [(str(s), float(t)) for s, t in zip(tv["pickup_stop"], tv["t_no_show"],
                                                          strict=True) if np.isfinite(t)]
        out[int(vid)] = sorted(events, key=lambda e: e[1])
    return out


def _work_spans(trips: pd.DataFrame, wait_s: float, *, reassigned: bool = False,
                rows: Sequence[Any] | None = None,
                ) -> dict[int, list[tuple[str, float, float]]]:
    """Each vehicle's waits at a stop that are work, not idling (docs/operating-rules.md):
    for a prebooked rider, from the assignment to the pickup (a vehicle early for a
    booked ride waits for it), or to the no-show, or to the cancellation (at the latest
    the request time); for a no-show, the ``no_show_wait_s`` it waited there.
    With ``reassigned`` (the engine re-assigns requests), a vehicle may have waited for a
    booked rider that another vehicle then picked up, which the tables do not record:
    under key -1, for any vehicle, each prebooked rider's stop from its booking to its
    request time. ``rows``: ``records(trips)``, when the caller has them."""
    out: dict[int, list[tuple[str, float, float]]] = {}
    if "t_booked" not in trips.columns:
        return out
    if rows is None:
        rows = records(trips)
    for row in rows:
        if reassigned and np.isfinite(row.t_booked) and row.t_booked < row.t_request:
            out.setdefault(-1, []).append((str(row.pickup_stop), float(row.t_booked),
                                           float(row.t_request)))
        vid = int(row.vehicle_id)
        if vid < 0:
            continue
        t_no_show = float(getattr(row, "t_no_show", np.nan))
        if np.isfinite(row.t_booked) and np.isfinite(row.t_assigned):
            end = row.t_pickup if np.isfinite(row.t_pickup) else t_no_show
            if row.status == "cancelled":
                end = min(float(row.t_request), float(row.t_cancel))
            if np.isfinite(end):
                out.setdefault(vid, []).append((str(row.pickup_stop), float(row.t_assigned),
                                                float(end)))
        if np.isfinite(t_no_show):
            out.setdefault(vid, []).append((str(row.pickup_stop), t_no_show,
                                            t_no_show + wait_s))
    return out


def _longest_without_event(st: Stand, events: list[tuple[str, float]],
                           work: Sequence[tuple[str, float, float]] = ()) -> float:
    """The longest time of stand ``st`` without a pickup or drop-off at its stop: between
    its arrival, its stop events and its departure, not counting the time ``work`` spans
    at its stop cover (waits for a booked rider, a no-show's wait)."""
    marks = [st.a] + [t for s, t in events if s == st.stop and st.a - TOL <= t <= st.b + TOL]
    marks.append(st.b)
    spans = [(a, b) for s, a, b in work if s == st.stop]

    def idle(a: float, b: float) -> float:
        covered = sum(max(0.0, min(b, y) - max(a, x)) for x, y in union_spans(spans))
        return (b - a) - covered

    return max(idle(a, b) for a, b in pairwise(marks))



def _depots(ctx: AuditContext) -> tuple[dict[int, set[str]], dict[int, bool]]:
    """Per vehicle of ``[[fleet]]`` groups: its configured start and end stops, and whether
    it has shifts."""
    stops: dict[int, set[str]] = {}
    shifted: dict[int, bool] = {}
    vid = 0
    for g in ctx.scenario.fleet_groups:
        given = {s for s in (g.start_stop, g.end_stop) if s is not None}
        for _ in range(g.count):
            stops[vid], shifted[vid] = given, bool(g.shifts)
            vid += 1
    return stops, shifted


def check_idle(ctx: AuditContext) -> list[str]:
    """No vehicle waits long at a stop that is not an idle stop, and every vehicle ends the
    day at one (rule 9); off with ``park = "anywhere"``."""
    if ctx.scenario.rebalance.park == "anywhere":
        return []
    zone, trips, stands, day_end = ctx.zone, ctx.trips, ctx.stands, ctx.day_end
    schedule = _idle_schedule(zone, trips, ctx.scenario, ctx.roads)
    out = []
    events = _stop_events(trips, ctx.trips_by_vehicle)
    depots, shifted = _depots(ctx)
    work = _work_spans(trips, ctx.scenario.dispatch.no_show_wait_s,
                       reassigned=ctx.scenario.engine.reassigns(ctx.scenario.sfl),
                       rows=ctx.trip_rows)
    anyone = work.get(-1, [])
    for vid, sv in stands.items():
        for st in sv:
            s = zone.stop_index[st.stop]
            if st.stop in depots.get(vid, ()) and (np.isinf(st.a) or shifted.get(vid)):
                # a vehicle starts the day at its start stop; with shifts it waits off
                # duty at its start or end stop
                continue
            if np.isinf(st.b):
                # the day is over when every vehicle is parked at an idle stop then in force
                if s not in _idle_set_at(schedule, max(st.a, day_end)):
                    out.append(f"vehicle {vid} ends the day at {st.stop}, not an idle stop")
                continue
            if st.b - st.a <= ctx.max_stand_s + TOL:
                continue
            # a long stand is judged by its longest stretch without a stop event: a
            # vehicle picking up riders as they arrive stands long and never waits
            waited = _longest_without_event(st, events.get(vid, []),
                                            [*work.get(vid, ()), *anyone])
            if waited <= ctx.max_stand_s + TOL:
                continue
            if s in _idle_set_at(schedule, st.a) or s in _idle_set_at(schedule, st.b):
                continue
            if np.isinf(st.a) and ctx.scenario.engine.fleet_start != "idle-stops":
                continue  # the fleet starts over all stops (docs/design.md §4)
            detail = "" if waited == st.b - st.a else \
                f" ({waited:.0f} s without a pickup or drop-off)"
            out.append(f"vehicle {vid} stood {st.b - st.a:.0f} s at {st.stop}{detail}, "
                       "not an idle stop")
    return out

