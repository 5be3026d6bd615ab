"""Legs (docs/design.md §2, §6): each vehicle's legs continuous in time and place, each on
a fastest path of the raw graph in time and length, cut legs ending on their path and
re-routes taking the faster way on; human drivers' legs never cut (rules 5 and 6 of
:mod:`microtransit.audit`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from microtransit.audit._context import AuditContext
from microtransit.audit.roads import Cut, PathPiece, Piece, Roads
from microtransit.audit.tolerances import TOL, TOL_DEG, TOL_M


def check_legs(ctx: AuditContext) -> list[str]:
    """Every vehicle's legs, in time order (rules 5 and 6)."""
    out: list[str] = []
    for vid, legs in ctx.leg_rows.items():
        out += _check_vehicle_legs(ctx.roads, vid, legs, human=not ctx.scenario.reroute)
    return out


def _plan_time(roads: Roads, plan: Sequence[Piece]) -> float:
    return float(sum(p.duration(roads) for p in plan))


def _plan_length(roads: Roads, plan: Sequence[Piece]) -> tuple[float, float]:
    lo = hi = 0.0
    for p in plan:
        a, b = p.length(roads)
        lo, hi = lo + a, hi + b
    return lo, hi


def _piece_range(roads: Roads, p: Piece) -> tuple[float, float]:
    """The length range of a piece over every fastest path (ties of unequal length)."""
    lo, hi = p.length(roads)
    if isinstance(p, PathPiece):
        hi = float(roads.lmax_from(p.a)[roads.node[p.k]])
    return lo, hi


def _length_ok(roads: Roads, plan: Sequence[Piece], got: float) -> bool:
    lo, hi = _plan_length(roads, plan)
    if lo - TOL_M <= got <= hi + TOL_M:
        return True
    # ties between fastest paths of different lengths: widen with the longest ones
    roads.ties = True
    try:
        hi = sum(_piece_range(roads, p)[1] for p in plan)
    finally:
        roads.ties = False
    return lo - TOL_M <= got <= hi + TOL_M


def _cuts(roads: Roads, plan: Sequence[Piece], e: float, lat: float,
          lon: float) -> list[tuple[Cut, list[Piece], tuple[float, float]]]:
    """Every position ``e`` seconds into ``plan`` at ``(lat, lon)``, with the plan's rest."""
    out = []
    t0 = 0.0
    before = (0.0, 0.0)
    for n, p in enumerate(plan):
        dur = p.duration(roads)
        if t0 - TOL <= e <= t0 + dur + TOL:
            for c in p.cuts(roads, min(max(e - t0, 0.0), dur), lat, lon):
                done = (before[0] + c.done_m[0], before[1] + c.done_m[1])
                out.append((c, list(c.rest) + list(plan[n + 1:]), done))
        t0 += dur
        a, b = _piece_range(roads, p)
        before = (before[0] + a, before[1] + b)
    return out


def _reroutes(roads: Roads, cut: Cut, rest: list[Piece], k: int) -> list[list[Piece]]:
    """The plans from a cut position to stop ``k``: the faster of carrying on and turning."""
    end = rest[-1].end_stop if rest else -1
    options: list[list[Piece]] = []
    carry = list(rest)
    if end != k:
        carry += roads.onward(int(roads.node[end]) if roads.graph else end, k)
    options.append(carry)
    if cut.turn_to >= 0:
        options.append(list(cut.turn) + roads.onward(cut.turn_to, k))
    times = [_plan_time(roads, o) for o in options]
    best = min(times)
    return [o for o, t in zip(options, times, strict=True) if t <= best + TOL]


def _cut_candidates(roads: Roads, plans: list[list[Piece]], row: Any,
                    elapsed: float) -> list[tuple[Cut, list[Piece]]]:
    """The positions of the plans that match a cut leg's end, with the rest of each plan."""
    found: list[tuple[Cut, list[Piece]]] = []
    for plan in plans:
        if elapsed > _plan_time(roads, plan) + TOL:
            continue
        for cut, rest, done in _cuts(roads, plan, elapsed, float(row.to_lat),
                                     float(row.to_lon)):
            if done[0] - TOL_M <= row.distance_m <= done[1] + TOL_M:
                found.append((cut, rest))
    return found


def _check_vehicle_legs(roads: Roads, vid: int, legs: Sequence[Any], *,
                        human: bool) -> list[str]:
    out: list[str] = []
    z = roads.zone
    prev = None
    # candidate (position, rest of the cut plan) pairs after a cut leg
    after_cut: list[tuple[Cut, list[Piece]]] = []
    for row in legs:
        where = f"vehicle {vid} leg at {row.t_depart:.1f}"
        out += _leg_continuity(row, prev, where, human=human)
        prev = row
        target = z.stop_index.get(row.target_stop)
        if target is None or (row.from_stop != "" and row.from_stop not in z.stop_index):
            out.append(f"{where}: unknown stop {row.from_stop!r} or {row.target_stop!r}")
            after_cut = []
            continue
        plans: list[list[Piece]]
        if row.from_stop != "":
            i = z.stop_index[row.from_stop]
            if abs(row.from_lat - z.stop_lat[i]) > TOL_DEG or \
                    abs(row.from_lon - z.stop_lon[i]) > TOL_DEG:
                out.append(f"{where}: does not start at the coordinates of {row.from_stop}")
            plans = [roads.from_stop(i, target)]
        elif after_cut:
            plans = [p for cut, rest in after_cut for p in _reroutes(roads, cut, rest, target)]
        else:
            out.append(f"{where}: starts at a position with no cut leg before it")
            after_cut = []
            continue
        if row.to_stop != "":
            out += _check_leg_to_stop(roads, row, target, plans, where)
            after_cut = []
        else:
            after_cut = _cut_leg_ends(roads, row, plans, where, out)
    return out


def _leg_continuity(row: Any, prev: Any, where: str, *, human: bool) -> list[str]:
    """Rules on a leg by itself and after the one before: no cut legs for human drivers,
    time running forward, one place at a time, no standing on the road."""
    out = []
    if human and (row.to_stop == "" or row.from_stop == ""):
        out.append(f"{where}: a human driver's leg cut mid-road (re-routed between stops)")
    if row.t_arrive < row.t_depart - TOL:
        out.append(f"{where}: arrives before it departs")
    if prev is not None:
        if row.t_depart < prev.t_arrive - TOL:
            out.append(f"{where}: departs before its previous leg arrived (two places)")
        if row.from_stop != prev.to_stop or abs(row.from_lat - prev.to_lat) > 1e-9 \
                or abs(row.from_lon - prev.to_lon) > 1e-9:
            out.append(f"{where}: starts where its previous leg did not end")
        if row.from_stop == "" and abs(row.t_depart - prev.t_arrive) > TOL:
            out.append(f"{where}: stood still in the middle of a road")
    return out


def _check_leg_to_stop(roads: Roads, row: Any, target: int, plans: list[list[Piece]],
                       where: str) -> list[str]:
    """A leg that ends at its target stop: there, and in the raw graph's time and length."""
    out = []
    z = roads.zone
    elapsed = row.t_arrive - row.t_depart
    if row.to_stop != row.target_stop:
        out.append(f"{where}: ends at {row.to_stop} but was heading for {row.target_stop}")
    if abs(row.to_lat - z.stop_lat[target]) > TOL_DEG or \
            abs(row.to_lon - z.stop_lon[target]) > TOL_DEG:
        out.append(f"{where}: does not end at the coordinates of {row.to_stop}")
    times = [_plan_time(roads, p) for p in plans]
    ok_t = [p for p, t in zip(plans, times, strict=True) if abs(elapsed - t) <= TOL]
    if not ok_t:
        out.append(f"{where}: took {elapsed:.3f} s, the raw graph says {times[0]:.3f} s")
    elif not any(_length_ok(roads, p, float(row.distance_m)) for p in ok_t):
        lo, _ = _plan_length(roads, ok_t[0])
        out.append(f"{where}: {row.distance_m:.1f} m, the raw graph says {lo:.1f} m")
    return out


def _cut_leg_ends(roads: Roads, row: Any, plans: list[list[Piece]], where: str,
                  out: list[str]) -> list[tuple[Cut, list[Piece]]]:
    """The positions on its path where a cut leg may have ended (a violation in ``out``
    when there is none)."""
    elapsed = row.t_arrive - row.t_depart
    found = _cut_candidates(roads, plans, row, elapsed)
    if not found:  # ties between fastest paths of unequal lengths, if any
        roads.ties = True
        try:
            found = _cut_candidates(roads, plans, row, elapsed)
        finally:
            roads.ties = False
    if not found:
        out.append(f"{where}: cut leg does not end on its path (the raw graph puts "
                   f"no position {elapsed:.1f} s and {row.distance_m:.1f} m along it "
                   f"at ({row.to_lat:.7f}, {row.to_lon:.7f}))")
    return found


