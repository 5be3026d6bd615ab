"""An independent check of a run's output tables (docs/simulation.md "Outputs and the audit").

The audit judges a run from its tables (``trips``, ``legs``, ``responses``), the zone's raw
data, the day's requests and the scenario, never from the engine's state or the engine's
own helpers: paths are recomputed from the zone's raw road edges (or, for a matrix-only
zone, its raw stop-to-stop matrices), not with ``Zone.leg``, and the SFL IV idle stops are
recomputed from the day's requests, not taken from the engine. The rules:

1. *Trips.* Every request of the day's demand is in ``trips`` exactly once, with the
   demand's user, stops, request time and group size, and nothing else is; each is picked
   up once and dropped off once, later, by a vehicle; no negative wait; ``t_request <=
   t_assigned <= t_pickup``, with ``t_assigned`` an epoch boundary (docs/design.md §1).
2. *Ride limits* (docs/design.md §5). ``direct_time_s`` is the congested fastest path
   from the pickup to the drop-off stop, recomputed from the raw graph (or matrices), and
   every ride (``t_dropoff - t_pickup``) lasts at most ``max(ride_factor * direct,
   direct + ride_slack_s)`` of that recomputed direct time. The engine's ride allowance (a
   planned rider may keep the ride the current plan gives it) never lets a ride past
   this limit: the engine carries out its plans exactly as they were evaluated, so the
   allowance exceeds the limit only after a dispatcher returned a plan beyond it
   (docs/simulation.md "Outputs and the audit").
3. *Stops and loads.* The vehicle stood at the pickup and drop-off stop at those times;
   loads never exceed the capacity and equal what the legs report.
4. *Dwell* (docs/design.md §4). After every pickup or drop-off the vehicle stands at
   least ``dwell_s`` at that stop. Events at one stop while the vehicle stands there share
   that dwell, so the rule is: each stop event at time ``t`` of a stand that ends at ``b``
   (the next departure) has ``b >= t + dwell_s``.
5. *Legs* (docs/design.md §2, §6). Each vehicle's legs are continuous in time and place.
   A leg from a stop takes the fastest free-flow path of the raw graph, congested as
   ``a + b * f``, and its distance lies between the shortest and the longest fastest
   path's (equal unless fastest paths tie); a cut leg ends where
   that path puts the vehicle after the elapsed time (positions interpolated along edges
   in proportion to time); a leg from a position (a re-route) takes the faster of
   "carry on along the cut leg, then onward" and "on to the next road node, then any
   fastest path" (matrix zones: "turn back to the stop just left, then onward").
6. *Human drivers* (SFL I, II): no leg is ever cut or starts mid-road.
7. *Response delays* (docs/design.md §6). SFL I: every delay is a member of the set ``D``;
   it is drawn for an idle vehicle (nobody on board, no assigned request outstanding)
   standing at a stop or driving to an idle stop (a relocation leg, never a service one);
   the vehicle leaves the stop where it responds no earlier than ``t + delay`` of the last
   draw; and a vehicle that stood idle at a stop does not leave it without a draw. SFL
   II-IV: no response delay at all.
8. *SFL IV idle stops* (docs/design.md §8): recomputed per shift from the day's requests
   (the most frequent pickup stops, ties by total travel time to the shift's pickups, then
   stop index, filled from the zone's idle stops); an engine schedule, when given, must
   be an optimal choice under that rule.
9. *Idle vehicles only at idle stops* (docs/design.md §2): at a stop that is not an idle
   stop (of the recomputed schedule) no vehicle stands longer than a dwell, two epochs and
   the largest response delay without a pickup or drop-off there (from its arrival, from
   each such stop event, to its departure: a shuttle serving riders who keep arriving at a
   stop is working, not waiting), and every vehicle ends the day at an idle stop; off with
   ``park = "anywhere"``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

import numpy as np
import pandas as pd
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from microtransit._types import FloatArray, IntArray
from microtransit.config import Scenario
from microtransit.demand.model import Demand
from microtransit.demand.response import scenario_response_times
from microtransit.errors import AuditError
from microtransit.zone.model import Zone

TOL = 1e-6  # seconds
TOL_M = 1e-3  # metres
TOL_DEG = 1e-9  # degrees of latitude or longitude (about 0.1 mm)
# ride limits: float round-off, and the dispatchers' 1e-6 s slack on each re-plan of a ride
RIDE_TOL_S = 1e-3
SHIFT_SPLIT_S = 13 * 3600.0  # docs/design.md §8: the paper's shift change


def audit_run(
    zone: Zone,
    trips: pd.DataFrame,
    legs: pd.DataFrame,
    *,
    scenario: Scenario,
    demand: Demand,
    responses: pd.DataFrame | None = None,
    response_times: FloatArray | None = None,
    idle_schedule: Sequence[tuple[float, Sequence[int]]] | None = None,
) -> list[str]:
    """Return every violation found (empty when the run is sound).

    Parameters
    ----------
    zone, scenario
        What was simulated: the raw graph or matrices, SFL, dwell, capacity, epoch, park rule.
    demand
        The day's requests: each must be in ``trips`` once, as asked, and served.
    trips, legs
        The run's tables (docs/simulation.md "Outputs and the audit").
    responses
        The drawn response delays: columns ``vehicle_id, t, delay_s`` (none = empty).
    response_times
        The set ``D`` of SFL I; ``None`` takes the scenario's (shipped default or its file).
    idle_schedule
        The engine's claimed ``(t, idle stops)`` schedule, checked against the recomputed
        one when given (it is never trusted for the other rules).
    """
    if responses is None:
        responses = pd.DataFrame({"vehicle_id": pd.Series(dtype="int64"),
                                  "t": pd.Series(dtype="float64"),
                                  "delay_s": pd.Series(dtype="float64")})
    if scenario.response_delay and response_times is None:
        response_times = scenario_response_times(scenario)
    d_set = np.asarray(response_times if response_times is not None else [], dtype=np.float64)
    ctx = _Context(zone, scenario, d_set)
    problems: list[str] = []
    problems += _check_demand(trips, demand, zone)
    problems += _check_trips(trips, ctx)
    roads = _Roads(zone)
    problems += _check_rides(trips, ctx, roads)
    by_vehicle = {int(v): g.sort_values(["t_depart", "t_arrive"], kind="stable")
                  for v, g in legs.groupby("vehicle_id")}
    for vid, g in by_vehicle.items():
        problems += _check_legs(roads, vid, g, human=not scenario.reroute)
    stands = {vid: _stands(g) for vid, g in by_vehicle.items()}
    problems += _check_stops_and_loads(trips, by_vehicle, stands, ctx)
    problems += _check_responses(trips, by_vehicle, stands, responses, ctx)
    schedule = _idle_schedule(zone, trips, scenario, roads)
    day_end = float(legs["t_arrive"].max()) if len(legs) else scenario.service_window[0]
    if idle_schedule is not None and scenario.moving_idle_stops:
        problems += _check_claimed_schedule(zone, trips, scenario, roads, idle_schedule,
                                            day_end)
    if scenario.rebalance.park != "anywhere":
        problems += _check_idle(zone, trips, stands, ctx, schedule, day_end)
    return problems


def assert_valid_run(
    zone: Zone,
    trips: pd.DataFrame,
    legs: pd.DataFrame,
    *,
    scenario: Scenario,
    demand: Demand,
    responses: pd.DataFrame | None = None,
    response_times: FloatArray | None = None,
    idle_schedule: Sequence[tuple[float, Sequence[int]]] | None = None,
) -> None:
    """Raise :class:`AuditError` listing the violations, if any (see :func:`audit_run`)."""
    problems = audit_run(zone, trips, legs, scenario=scenario, demand=demand,
                         responses=responses, response_times=response_times,
                         idle_schedule=idle_schedule)
    if problems:
        raise AuditError(audit_message(problems), violations=problems)


def audit_message(problems: Sequence[str], *, shown: int = 20) -> str:
    """The violations as one message: their count, then the first ``shown`` of them."""
    lines = "\n  ".join(problems[:shown])
    more = f"\n  ... and {len(problems) - shown} more" if len(problems) > shown else ""
    return f"run audit failed with {len(problems)} violation(s):\n  {lines}{more}"


@dataclass(frozen=True)
class _Context:
    zone: Zone
    scenario: Scenario
    response_times: FloatArray

    @property
    def dwell_s(self) -> float:
        return self.scenario.dispatch.dwell_s

    @property
    def max_stand_s(self) -> float:
        # a dwell, the epoch until the next decision, a driver's response, one more epoch
        d_max = float(self.response_times.max()) if len(self.response_times) else 0.0
        return self.dwell_s + 2 * self.scenario.dispatch.epoch_s + d_max


# ----- the day's demand ----------------------------------------------------------------------
def _check_demand(trips: pd.DataFrame, demand: Demand, zone: Zone) -> list[str]:
    """Every request of the demand in ``trips`` exactly once, as it was asked; nothing else."""
    out = []
    rows: dict[str, list[Any]] = {}
    for row in trips.itertuples(index=False):
        rows.setdefault(str(row.request_id), []).append(row)
    asked = set(demand.request_id)
    for n, rid in enumerate(demand.request_id):
        found = rows.get(rid, [])
        if not found:
            out.append(f"request {rid}: in the day's demand but not in trips")
            continue
        if len(found) > 1:
            out.append(f"request {rid}: {len(found)} rows in trips, one expected")
        row = found[0]
        want = {"user_id": demand.user_id[n],
                "pickup_stop": zone.stop_id[int(demand.pickup[n])],
                "dropoff_stop": zone.stop_id[int(demand.dropoff[n])],
                "passengers": int(demand.passengers[n])}
        for field, value in want.items():
            got = getattr(row, field)
            if str(got) != str(value):
                out.append(f"request {rid}: trips say {field} {got}, the demand {value}")
        t = float(demand.t_request[n])
        if not abs(float(row.t_request) - t) <= TOL:
            out.append(f"request {rid}: trips say t_request {float(row.t_request):.3f}, "
                       f"the demand {t:.3f}")
    for rid in rows:
        if rid not in asked:
            out.append(f"request {rid}: in trips but not in the day's demand")
    return out


# ----- ride limits ---------------------------------------------------------------------------
def _check_rides(trips: pd.DataFrame, ctx: _Context, roads: _Roads) -> list[str]:
    """``direct_time_s`` as the raw graph gives it, and every ride within its limit."""
    out = []
    p = ctx.scenario.dispatch
    index = ctx.zone.stop_index
    for row in trips.itertuples(index=False):
        rid = row.request_id
        i, j = index.get(row.pickup_stop), index.get(row.dropoff_stop)
        if i is None or j is None:
            out.append(f"request {rid}: stop {row.pickup_stop if i is None else row.dropoff_stop}"
                       " is not a stop of the zone")
            continue
        direct = float(roads.stop_times(int(i), np.array([j], dtype=np.int64))[0])
        if not abs(float(row.direct_time_s) - direct) <= TOL * max(1.0, direct):
            out.append(f"request {rid}: direct_time_s {float(row.direct_time_s):.3f} s, the "
                       f"raw graph says {direct:.3f} s")
        if not (np.isfinite(row.t_pickup) and np.isfinite(row.t_dropoff)):
            continue
        limit = max(p.ride_factor * direct, direct + p.ride_slack_s)
        ride = float(row.t_dropoff - row.t_pickup)
        if ride > limit + RIDE_TOL_S:
            out.append(f"request {rid}: on board {ride:.1f} s, above its ride limit "
                       f"{limit:.1f} s (max({p.ride_factor:g} x direct {direct:.1f} s, "
                       f"direct + {p.ride_slack_s:g} s))")
    return out


# ----- trips ---------------------------------------------------------------------------------
def _check_trips(trips: pd.DataFrame, ctx: _Context) -> list[str]:
    out = []
    sc = ctx.scenario
    epoch_s = sc.dispatch.epoch_s
    rows: list[Any] = list(trips.itertuples(index=False))
    for row in rows:
        rid = row.request_id
        if not np.isfinite(row.t_pickup) or not np.isfinite(row.t_dropoff):
            out.append(f"request {rid}: not picked up and dropped off")
            continue
        if row.vehicle_id < 0:
            out.append(f"request {rid}: no vehicle")
        if row.t_pickup < row.t_request - TOL:
            out.append(f"request {rid}: negative wait ({row.t_pickup - row.t_request:.1f} s)")
        if not row.t_dropoff > row.t_pickup:
            out.append(f"request {rid}: dropped off at {row.t_dropoff} not after pickup")
        if not np.isfinite(row.t_assigned):
            out.append(f"request {rid}: picked up but never assigned")
            continue
        if row.t_assigned < row.t_request - TOL:
            out.append(f"request {rid}: assigned at {row.t_assigned:.1f}, before its request "
                       f"at {row.t_request:.1f}")
        if row.t_assigned > row.t_pickup + TOL:
            out.append(f"request {rid}: assigned at {row.t_assigned:.1f}, after its pickup "
                       f"at {row.t_pickup:.1f}")
        k = (row.t_assigned - sc.service_window[0]) / epoch_s
        if abs(k - round(k)) * epoch_s > TOL:
            out.append(f"request {rid}: assigned at {row.t_assigned:.3f}, not an epoch boundary")
    if trips["request_id"].duplicated().any():
        out.append("a request id appears twice in trips")
    return out


# ----- paths recomputed from the raw graph ---------------------------------------------------
class _Roads:
    """Fastest paths recomputed from the zone's raw data, independently of ``Zone.leg``.

    A zone with a road graph: free-flow Dijkstra on its raw edge arrays (scipy), with the
    length range over all fastest paths (ties). A matrix-only zone: its raw matrices.
    Congestion is the zone's rule ``a + b * f`` for ``f > 0`` (docs/design.md §2).
    """

    def __init__(self, zone: Zone) -> None:
        self.zone = zone
        self.a, self.b = float(zone.congestion_a_s), float(zone.congestion_b)
        g = zone.graph
        self.graph = g is not None and zone.stop_node is not None
        self._from: dict[int, tuple[FloatArray, FloatArray]] = {}
        self._lmax: dict[int, FloatArray] = {}
        self._to: dict[int, FloatArray] = {}
        self.ties = False  # fastest paths of unequal lengths taken into account
        if g is None or zone.stop_node is None:
            return
        n = g.n_nodes
        # one edge per ordered pair, the fastest (then shortest); csgraph would add duplicates
        key = g.tail.astype(np.int64) * n + g.head
        order = np.lexsort((g.length_m, g.time_s, key))
        first = np.ones(len(order), dtype=bool)
        first[1:] = key[order][1:] != key[order][:-1]
        sel = order[first]
        self.tail = g.tail[sel].astype(np.int64)
        self.head = g.head[sel].astype(np.int64)
        # a zero weight would read as "no edge" in csgraph; keep it tiny but present
        self.ff = np.maximum(g.time_s[sel].astype(np.float64), 1e-9)
        self.len = g.length_m[sel].astype(np.float64)
        self.lat, self.lon = g.node_lat, g.node_lon
        self.node = np.asarray(zone.stop_node, dtype=np.int64)
        self.n = n
        self.fwd = csr_matrix((self.ff, (self.tail, self.head)), shape=(n, n))
        self.rev = csr_matrix((self.ff, (self.head, self.tail)), shape=(n, n))

    def congested(self, f: float) -> float:
        return self.a + self.b * f if f > 0 else 0.0

    def scale(self, f: float) -> float:
        """Congested seconds per free-flow second along a path of ``f`` free-flow seconds."""
        return self.congested(f) / f if f > 0 else 0.0

    def from_node(self, u: int) -> tuple[FloatArray, FloatArray]:
        """Free-flow seconds from node ``u`` to every node, and the shortest length of a
        fastest path."""
        if u not in self._from:
            d = np.asarray(dijkstra(self.fwd, directed=True, indices=u), dtype=np.float64)
            tight = self._tight(d)
            sub = csr_matrix((np.maximum(self.len[tight], 1e-12),
                              (self.tail[tight], self.head[tight])), shape=(self.n, self.n))
            lmin = np.asarray(dijkstra(sub, directed=True, indices=u), dtype=np.float64)
            self._from[u] = (d, lmin)
        return self._from[u]

    def lmax_from(self, u: int) -> FloatArray:
        """The longest length of a fastest path from node ``u``; with ``ties`` off (the
        first try, cheap), the shortest."""
        if not self.ties:
            return self.from_node(u)[1]
        if u not in self._lmax:
            d, _ = self.from_node(u)
            tight = self._tight(d)
            t, h, ln = self.tail[tight], self.head[tight], self.len[tight]
            lmax = np.full(self.n, -np.inf)
            lmax[u] = 0.0
            for _ in range(self.n):
                cand = lmax[t] + ln
                new = lmax.copy()
                np.maximum.at(new, h, cand)
                if np.array_equal(new, lmax):
                    break
                lmax = new
            self._lmax[u] = lmax
        return self._lmax[u]

    def _tight(self, d: FloatArray) -> np.ndarray:
        dt, dh = d[self.tail], d[self.head]
        ok = np.isfinite(dt) & np.isfinite(dh)
        return ok & (np.abs(dt + self.ff - dh) <= 1e-9 * np.maximum(1.0, dh))

    def to_stop(self, k: int) -> FloatArray:
        """Free-flow seconds from every node to stop ``k``."""
        if k not in self._to:
            self._to[k] = np.asarray(dijkstra(self.rev, directed=True,
                                              indices=int(self.node[k])), dtype=np.float64)
        return self._to[k]

    def stop_times(self, i: int, js: IntArray) -> FloatArray:
        """Congested seconds of the fastest paths from stop ``i`` to the stops ``js``."""
        if self.graph:
            f = self.from_node(int(self.node[i]))[0][self.node[js]]
        else:
            f = np.asarray(self.zone.ff_s[i, js], dtype=np.float64)
        return np.where(f > 0, self.a + self.b * f, 0.0)

    # ----- pieces of a planned leg -------------------------------------------------------
    def from_stop(self, i: int, k: int) -> list[_Piece]:
        """The plan of a leg from stop ``i`` to stop ``k``."""
        if self.graph:
            u = int(self.node[i])
            f = float(self.from_node(u)[0][self.node[k]])
            return [_Path(u, k, self.scale(f))]
        z = self.zone
        return [_Line(float(z.stop_lat[i]), float(z.stop_lon[i]), i, k,
                      self.congested(float(z.ff_s[i, k])), float(z.dist_m[i, k]))]

    def onward(self, start: int, k: int) -> list[_Piece]:
        """From a road node (graph) or a stop (matrix) on to stop ``k``."""
        if self.graph:
            f = float(self.from_node(start)[0][self.node[k]])
            return [_Path(start, k, self.scale(f))]
        return self.from_stop(start, k) if start != k else []


class _Piece:
    """Part of a planned leg: its congested duration, length range and where it ends."""

    end_stop: int = -1

    def duration(self, roads: _Roads) -> float:
        raise NotImplementedError

    def length(self, roads: _Roads) -> tuple[float, float]:
        raise NotImplementedError

    def cuts(self, roads: _Roads, x: float, lat: float, lon: float) -> list[_Cut]:
        """Where the vehicle can be ``x`` seconds into this piece, matching ``(lat, lon)``."""
        raise NotImplementedError


@dataclass(frozen=True)
class _Cut:
    """A position on a piece: length done on the piece, what is left, the turn-off option."""

    lat: float
    lon: float
    done_m: tuple[float, float]
    rest: list[_Piece]
    turn: list[_Piece]  # to the next road node (graph) or back to the stop just left (matrix)
    turn_to: int  # that node or stop, -1 when there is no turn-off


@dataclass(frozen=True)
class _Path(_Piece):
    """Graph: a fastest path from node ``a`` to stop ``k``, ``scale`` congested s per ff s."""

    a: int
    k: int
    scale: float

    @property
    def end_stop(self) -> int:  # type: ignore[override]
        return self.k

    def duration(self, roads: _Roads) -> float:
        return self.scale * float(roads.from_node(self.a)[0][roads.node[self.k]])

    def length(self, roads: _Roads) -> tuple[float, float]:
        j = roads.node[self.k]
        lo = float(roads.from_node(self.a)[1][j])
        return lo, lo  # the upper end is looked up only when needed (see _length_ok)

    def cuts(self, roads: _Roads, x: float, lat: float, lon: float) -> list[_Cut]:
        if self.scale <= 0:
            return []
        d, lmin = roads.from_node(self.a)
        to_k = roads.to_stop(self.k)
        total = d[roads.node[self.k]]
        xf = x / self.scale
        t, h, ff = roads.tail, roads.head, roads.ff
        on = (np.isfinite(d[t]) & np.isfinite(to_k[h])
              & (np.abs(d[t] + ff + to_k[h] - total) <= 1e-9 * max(1.0, total))
              & (d[t] <= xf + TOL) & (xf <= d[t] + ff + TOL))
        out = []
        lmax = None
        for e in np.flatnonzero(on):
            w = float(np.clip((xf - d[t[e]]) / ff[e], 0.0, 1.0))
            plat = roads.lat[t[e]] + w * (roads.lat[h[e]] - roads.lat[t[e]])
            plon = roads.lon[t[e]] + w * (roads.lon[h[e]] - roads.lon[t[e]])
            if abs(plat - lat) > TOL_DEG or abs(plon - lon) > TOL_DEG:
                continue
            if lmax is None:
                lmax = roads.lmax_from(self.a)
            edge = _Edge(int(e), w, self.scale)
            done = (float(lmin[t[e]]) + w * roads.len[e], float(lmax[t[e]]) + w * roads.len[e])
            out.append(_Cut(float(plat), float(plon), done,
                            [edge, _Path(int(h[e]), self.k, self.scale)], [edge], int(h[e])))
        return out


@dataclass(frozen=True)
class _Edge(_Piece):
    """Graph: the rest of edge ``e`` from fraction ``w`` on, at ``scale``."""

    e: int
    w: float
    scale: float

    def duration(self, roads: _Roads) -> float:
        return self.scale * (1.0 - self.w) * float(roads.ff[self.e])

    def length(self, roads: _Roads) -> tuple[float, float]:
        m = (1.0 - self.w) * float(roads.len[self.e])
        return m, m

    def cuts(self, roads: _Roads, x: float, lat: float, lon: float) -> list[_Cut]:
        full = self.scale * float(roads.ff[self.e])
        w = min(1.0, self.w + x / full) if full > 0 else 1.0
        u, v = roads.tail[self.e], roads.head[self.e]
        plat = roads.lat[u] + w * (roads.lat[v] - roads.lat[u])
        plon = roads.lon[u] + w * (roads.lon[v] - roads.lon[u])
        if abs(plat - lat) > TOL_DEG or abs(plon - lon) > TOL_DEG:
            return []
        edge = _Edge(self.e, w, self.scale)
        m = (w - self.w) * float(roads.len[self.e])
        return [_Cut(float(plat), float(plon), (m, m), [edge], [edge], int(v))]


@dataclass(frozen=True)
class _Line(_Piece):
    """Matrix zone: straight from a point (stop ``start`` or a position, -1) to stop ``k``."""

    lat0: float
    lon0: float
    start: int
    k: int
    t: float
    m: float

    @property
    def end_stop(self) -> int:  # type: ignore[override]
        return self.k

    def duration(self, roads: _Roads) -> float:
        return self.t

    def length(self, roads: _Roads) -> tuple[float, float]:
        return self.m, self.m

    def cuts(self, roads: _Roads, x: float, lat: float, lon: float) -> list[_Cut]:
        z = roads.zone
        w = min(1.0, max(0.0, x / self.t)) if self.t > 0 else 1.0
        plat = self.lat0 + w * (float(z.stop_lat[self.k]) - self.lat0)
        plon = self.lon0 + w * (float(z.stop_lon[self.k]) - self.lon0)
        if abs(plat - lat) > TOL_DEG or abs(plon - lon) > TOL_DEG:
            return []
        rest: list[_Piece] = [_Line(plat, plon, -1, self.k, self.t - x, (1 - w) * self.m)]
        turn: list[_Piece] = []
        if self.start >= 0:  # turn back to the stop just left
            turn = [_Line(plat, plon, -1, self.start, x, w * self.m)]
        return [_Cut(plat, plon, (w * self.m, w * self.m), rest, turn,
                     self.start if self.start >= 0 else -1)]


def _plan_time(roads: _Roads, plan: Sequence[_Piece]) -> float:
    return float(sum(p.duration(roads) for p in plan))


def _plan_length(roads: _Roads, plan: Sequence[_Piece]) -> tuple[float, float]:
    lo = hi = 0.0
    for p in plan:
        a, b = p.length(roads)
        lo, hi = lo + a, hi + b
    return lo, hi


def _piece_range(roads: _Roads, p: _Piece) -> tuple[float, float]:
    """The length range of a piece over every fastest path (ties of unequal length)."""
    lo, hi = p.length(roads)
    if isinstance(p, _Path):
        hi = float(roads.lmax_from(p.a)[roads.node[p.k]])
    return lo, hi


def _length_ok(roads: _Roads, plan: Sequence[_Piece], got: float) -> bool:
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


def _cuts(roads: _Roads, plan: Sequence[_Piece], e: float, lat: float,
          lon: float) -> list[tuple[_Cut, list[_Piece], tuple[float, float]]]:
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


def _reroutes(roads: _Roads, cut: _Cut, rest: list[_Piece], k: int) -> list[list[_Piece]]:
    """The plans from a cut position to stop ``k``: the faster of carrying on and turning."""
    end = rest[-1].end_stop if rest else -1
    options: list[list[_Piece]] = []
    carry = list(rest)
    if end != k:
        carry += roads.onward(int(roads.node[end]) if roads.graph else end, k)
    options.append(carry)
    if cut.turn_to >= 0:
        options.append(list(cut.turn) + roads.onward(cut.turn_to, k))
    times = [_plan_time(roads, o) for o in options]
    best = min(times)
    return [o for o, t in zip(options, times, strict=True) if t <= best + TOL]


def _cut_candidates(roads: _Roads, plans: list[list[_Piece]], row: Any,
                    elapsed: float) -> list[tuple[_Cut, list[_Piece]]]:
    """The positions of the plans that match a cut leg's end, with the rest of each plan."""
    found: list[tuple[_Cut, list[_Piece]]] = []
    for plan in plans:
        if elapsed > _plan_time(roads, plan) + TOL:
            continue
        for cut, rest, done in _cuts(roads, plan, elapsed, float(row.to_lat),
                                     float(row.to_lon)):
            if done[0] - TOL_M <= row.distance_m <= done[1] + TOL_M:
                found.append((cut, rest))
    return found


def _check_legs(roads: _Roads, vid: int, g: pd.DataFrame, *, human: bool) -> list[str]:
    out: list[str] = []
    z = roads.zone
    prev = None
    # candidate (position, rest of the cut plan) pairs after a cut leg
    after_cut: list[tuple[_Cut, list[_Piece]]] = []
    legs: list[Any] = list(g.itertuples(index=False))
    for row in legs:
        where = f"vehicle {vid} leg at {row.t_depart:.1f}"
        out += _leg_continuity(row, prev, where, human=human)
        prev = row
        target = z.stop_index.get(row.target_stop)
        if target is None or (row.from_stop != "" and row.from_stop not in z.stop_index):
            out.append(f"{where}: unknown stop {row.from_stop!r} or {row.target_stop!r}")
            after_cut = []
            continue
        plans: list[list[_Piece]]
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


def _check_leg_to_stop(roads: _Roads, row: Any, target: int, plans: list[list[_Piece]],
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


def _cut_leg_ends(roads: _Roads, row: Any, plans: list[list[_Piece]], where: str,
                  out: list[str]) -> list[tuple[_Cut, list[_Piece]]]:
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


# ----- stands, stops, loads and dwell --------------------------------------------------------
@dataclass(frozen=True)
class _Stand:
    stop: str
    a: float  # arrival (-inf: the start of the day)
    b: float  # departure (inf: the end of the day)


def _stands(g: pd.DataFrame) -> list[_Stand]:
    """Each time the vehicle stood at a stop: before its first leg, between legs, after."""
    rows: list[Any] = list(g.itertuples(index=False))
    out = []
    if rows and rows[0].from_stop != "":
        out.append(_Stand(rows[0].from_stop, -np.inf, float(rows[0].t_depart)))
    for a, b in pairwise(rows):
        if a.to_stop != "":
            out.append(_Stand(a.to_stop, float(a.t_arrive), float(b.t_depart)))
    if rows and rows[-1].to_stop != "":
        out.append(_Stand(rows[-1].to_stop, float(rows[-1].t_arrive), np.inf))
    return out


def _check_stops_and_loads(trips: pd.DataFrame, by_vehicle: dict[int, pd.DataFrame],
                           stands: dict[int, list[_Stand]], ctx: _Context) -> list[str]:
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
            if load > capacity:
                out.append(f"vehicle {vid} leg at {leg.t_depart:.1f}: {load} persons on board")
            if load != leg.onboard_passengers or int(on.sum()) != leg.onboard_requests:
                out.append(f"vehicle {vid} leg at {leg.t_depart:.1f}: reports "
                           f"{leg.onboard_passengers} on board, trips say {load}")
    serving = set(trips["vehicle_id"].tolist())
    for vid, g in by_vehicle.items():
        if vid not in serving and (g["onboard_passengers"] > 0).any():
            out.append(f"vehicle {vid} carries passengers no trip names")
    return out


# ----- response delays -----------------------------------------------------------------------
def _busy(tv: pd.DataFrame | None, t: float, *, planned: bool) -> bool:
    """Whether the vehicle had work at ``t``, before any plan applied at ``t``: somebody on
    board, or (``planned``) a request assigned earlier and not yet dropped off."""
    if tv is None or not len(tv):
        return False
    drop = tv["t_dropoff"].to_numpy()
    since = tv["t_assigned" if planned else "t_pickup"].to_numpy()
    return bool(np.any((since < t - TOL) & (drop > t + TOL)))


def _check_responses(trips: pd.DataFrame, by_vehicle: dict[int, pd.DataFrame],
                     stands: dict[int, list[_Stand]], responses: pd.DataFrame,
                     ctx: _Context) -> list[str]:
    sc = ctx.scenario
    if not sc.response_delay:
        if len(responses):
            return [f"{len(responses)} response delay(s) at SFL {sc.sfl}, which has none "
                    f"(first: vehicle {int(responses.iloc[0].vehicle_id)} at "
                    f"{float(responses.iloc[0].t):.1f})"]
        return []
    out = []
    d_set = np.sort(ctx.response_times)
    # With re-assignment a request can leave a vehicle unseen by the tables (trips name the
    # last vehicle only), so "assigned and not dropped off" is only evidence of work without it.
    planned = not sc.engine.reassigns(sc.sfl)
    by_trips = {int(v): g for v, g in trips.groupby("vehicle_id")}
    # each draw belongs to the stand the vehicle leaves after responding: the one it stands
    # in, or the one its relocation leg ends in (a driver told of work on the way)
    draws: dict[tuple[int, int], list[tuple[float, float]]] = {}
    rows: list[Any] = list(responses.itertuples(index=False))
    for r in rows:
        vid, t, d = int(r.vehicle_id), float(r.t), float(r.delay_s)
        k = int(np.searchsorted(d_set, d))
        near = [d_set[j] for j in (k - 1, k) if 0 <= j < len(d_set)]
        if not near or min(abs(x - d) for x in near) > 1e-9:
            out.append(f"vehicle {vid} response delay {d:g} s at {t:.1f} is not in the "
                       f"response-time set")
        if _busy(by_trips.get(vid), t, planned=planned):
            out.append(f"vehicle {vid} response delay at {t:.1f} while not idle")
        if vid not in by_vehicle:
            continue  # it never moved: it stood at its first stop all day
        n = _stand_of_draw(stands[vid], by_vehicle[vid], t)
        if n is None:
            out.append(f"vehicle {vid} response delay at {t:.1f} while driving in service")
            continue
        draws.setdefault((vid, n), []).append((t, d))
    for vid, sv in stands.items():
        out += _departures_after_draws(vid, sv, draws, by_trips.get(vid), planned=planned)
    return out


def _stand_of_draw(sv: list[_Stand], g: pd.DataFrame, t: float) -> int | None:
    """The stand a draw at ``t`` belongs to: the one the vehicle stands in, or the one its
    relocation leg ends in (a driver told of work on the way); None while in service."""
    n = next((n for n, st in enumerate(sv) if st.a - TOL <= t <= st.b + TOL), None)
    if n is not None:
        return n
    on = g[(g.t_depart < t - TOL) & (g.t_arrive > t + TOL)]
    if len(on) and (on.kind == "relocate").all():
        arrive = float(on.t_arrive.iloc[-1])
        return next((n for n, st in enumerate(sv) if abs(st.a - arrive) <= TOL), None)
    return None


def _departures_after_draws(vid: int, sv: list[_Stand],
                            draws: dict[tuple[int, int], list[tuple[float, float]]],
                            tv: pd.DataFrame | None, *, planned: bool) -> list[str]:
    """Each departure no earlier than the response to its stand's last draw; no departure
    after standing idle without a draw."""
    out = []
    for n, st in enumerate(sv):
        if not np.isfinite(st.b):
            continue
        mine = sorted(draws.get((vid, n), []))
        if mine:
            t, d = mine[-1]
            if st.b < t + d - TOL:
                out.append(f"vehicle {vid} left {st.stop} at {st.b:.1f}, before its "
                           f"response at {t:.1f} + {d:g} s")
        elif planned and not _busy(tv, st.a, planned=True):
            # it stood idle there, so it left on an instruction it had to respond to
            out.append(f"vehicle {vid} left {st.stop} at {st.b:.1f} after standing idle, "
                       "with no response delay")
    return out


# ----- idle stops ----------------------------------------------------------------------------
def _shifts(start: float, end: float) -> list[tuple[float, float]]:
    """docs/design.md §8: split at 13:00 when it falls strictly inside the service hours."""
    if start < SHIFT_SPLIT_S < end:
        return [(start, SHIFT_SPLIT_S), (SHIFT_SPLIT_S, end)]
    return [(start, end)]


def _shift_rule(zone: Zone, trips: pd.DataFrame, scenario: Scenario, roads: _Roads,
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
                   roads: _Roads) -> list[tuple[float, set[int]]]:
    if not scenario.moving_idle_stops:
        return [(scenario.service_window[0], {int(s) for s in zone.idle_stops})]
    return [(start, {int(s) for s in chosen})
            for start, _, chosen in _shift_rule(zone, trips, scenario, roads)]


def _check_claimed_schedule(zone: Zone, trips: pd.DataFrame, scenario: Scenario,
                            roads: _Roads, claimed: Sequence[tuple[float, Sequence[int]]],
                            day_end: float) -> list[str]:
    rule = _shift_rule(zone, trips, scenario, roads)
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


def _stop_events(trips: pd.DataFrame) -> dict[int, list[tuple[str, float]]]:
    """Each vehicle's pickups and drop-offs as ``(stop, t)``, in time order."""
    out: dict[int, list[tuple[str, float]]] = {}
    for vid, tv in trips.groupby("vehicle_id"):
        events = [(str(s), float(t)) for s, t in zip(tv["pickup_stop"], tv["t_pickup"],
                                                     strict=True) if np.isfinite(t)]
        events += [(str(s), float(t)) for s, t in zip(tv["dropoff_stop"], tv["t_dropoff"],
                                                      strict=True) if np.isfinite(t)]
        out[int(vid)] = sorted(events, key=lambda e: e[1])
    return out


def _longest_without_event(st: _Stand, events: list[tuple[str, float]]) -> float:
    """The longest time of stand ``st`` without a pickup or drop-off at its stop: between
    its arrival, its stop events and its departure."""
    marks = [st.a] + [t for s, t in events if s == st.stop and st.a - TOL <= t <= st.b + TOL]
    marks.append(st.b)
    return max(b - a for a, b in pairwise(marks))


def _check_idle(zone: Zone, trips: pd.DataFrame, stands: dict[int, list[_Stand]],
                ctx: _Context, schedule: Sequence[tuple[float, set[int]]],
                day_end: float) -> list[str]:
    out = []
    events = _stop_events(trips)
    for vid, sv in stands.items():
        for st in sv:
            s = zone.stop_index[st.stop]
            if np.isinf(st.b):
                # the day is over when every vehicle is parked at an idle stop then in force
                if s not in _idle_set_at(schedule, max(st.a, day_end)):
                    out.append(f"vehicle {vid} ends the day at {st.stop}, not an idle stop")
                continue
            if st.b - st.a <= ctx.max_stand_s + TOL:
                continue
            # a long stand is judged by its longest stretch without a stop event: a
            # vehicle picking up riders as they arrive stands long and never waits
            waited = _longest_without_event(st, events.get(vid, []))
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

