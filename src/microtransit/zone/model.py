"""The built zone: stops, idle stops, travel times, and positions of moving vehicles.

A :class:`Zone` is immutable problem data. It answers what the simulator and the
dispatcher ask: the congested time and distance between stops, the road path of a stop
pair as a polyline, where a vehicle is after driving ``e`` seconds along a leg, and how
long it takes from that position to every stop (for re-routing, docs/design.md §6).

Congestion (docs/design.md §2): a free-flow time ``f > 0`` becomes ``a + b * f``. Along a
polyline the congested cumulative times are the free-flow ones scaled so that the leg
ends at its congested duration.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from microtransit._types import FloatArray, IntArray
from microtransit.zone.network import RoadGraph, StopTables

STOP_KINDS = ("station", "bus", "new")


@dataclass(frozen=True, eq=False)
class Leg:
    """A drivable polyline ending at a stop.

    ``stops[m]`` is the stop index at point ``m`` or -1; ``nodes[m]`` the road node or -1
    (a point that is a position mid-edge, or every point of a matrix-only zone).
    """

    lat: FloatArray
    lon: FloatArray
    cum_s: FloatArray
    cum_m: FloatArray
    nodes: IntArray
    stops: IntArray

    @property
    def duration_s(self) -> float:
        """Congested seconds to drive the whole leg."""
        return float(self.cum_s[-1])

    @property
    def distance_m(self) -> float:
        """Metres of the whole leg."""
        return float(self.cum_m[-1])

    @property
    def end_stop(self) -> int:
        """The stop the leg ends at (every leg ends at a stop)."""
        return int(self.stops[-1])

    def position(self, elapsed_s: float) -> Position:
        """Where a vehicle is after driving ``elapsed_s`` seconds along this leg."""
        e = float(min(max(elapsed_s, 0.0), self.duration_s))
        m = int(np.searchsorted(self.cum_s, e, side="right"))  # first point strictly ahead
        if m >= len(self.cum_s):
            return Position(self, e, float(self.lat[-1]), float(self.lon[-1]),
                            self.distance_m, len(self.cum_s) - 1)
        t0, t1 = self.cum_s[m - 1], self.cum_s[m]
        w = 0.0 if t1 <= t0 else (e - t0) / (t1 - t0)
        lat = self.lat[m - 1] + w * (self.lat[m] - self.lat[m - 1])
        lon = self.lon[m - 1] + w * (self.lon[m] - self.lon[m - 1])
        dist = self.cum_m[m - 1] + w * (self.cum_m[m] - self.cum_m[m - 1])
        return Position(self, e, float(lat), float(lon), float(dist), m)


@dataclass(frozen=True, eq=False)
class Position:
    """A point on a leg: ``elapsed_s`` into it; ``ahead`` is the index of the next point."""

    leg: Leg
    elapsed_s: float
    lat: float
    lon: float
    dist_done_m: float
    ahead: int

    @property
    def at_end(self) -> bool:
        """Whether the position is the leg's end."""
        return self.elapsed_s >= self.leg.duration_s

    @property
    def remaining_s(self) -> float:
        """Seconds of driving left to the leg's end stop."""
        return self.leg.duration_s - self.elapsed_s


@dataclass(frozen=True, eq=False)
class Zone:
    """A service zone, built from a road network or given as a stop-to-stop matrix.

    Stops are referred to by their index ``0..n_stops-1`` everywhere inside the package;
    ``stop_id`` maps indices to the identifiers used in files.
    """

    name: str
    stop_id: tuple[str, ...]
    stop_name: tuple[str, ...]
    stop_lat: FloatArray
    stop_lon: FloatArray
    stop_kind: tuple[str, ...]  # "station" | "bus" | "new"
    idle_stops: IntArray
    ff_s: FloatArray  # free-flow stop-to-stop seconds
    dist_m: FloatArray  # metres along the fastest path
    congestion_a_s: float = 0.0
    congestion_b: float = 1.0
    graph: RoadGraph | None = None
    tables: StopTables | None = None
    stop_node: IntArray | None = None
    access_m: FloatArray | None = None  # access link length per stop (0 = on the network)
    polygon: Any = None  # shapely geometry, when the zone has one
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.stop_id)
        if self.ff_s.shape != (n, n) or self.dist_m.shape != (n, n):
            raise ValueError("ff_s and dist_m must be n_stops x n_stops")
        if len(set(self.stop_id)) != n:
            raise ValueError("stop ids must be unique")
        if not np.all(np.isfinite(self.ff_s)):
            raise ValueError("every stop must reach every stop")
        if len(self.idle_stops) == 0:
            raise ValueError("a zone needs at least one idle stop")

    # ----- stops -------------------------------------------------------------------
    @property
    def n_stops(self) -> int:
        """Number of stops."""
        return len(self.stop_id)

    @cached_property
    def stop_index(self) -> dict[str, int]:
        """Stop id -> stop index."""
        return {s: i for i, s in enumerate(self.stop_id)}

    @cached_property
    def time_s(self) -> FloatArray:
        """Congested stop-to-stop travel times, seconds."""
        return self.congested(self.ff_s)

    def congested(self, ff: FloatArray) -> FloatArray:
        """Congested seconds ``a + b * f`` of free-flow seconds ``ff`` (docs/design.md §2); a
        zero time (a stop to itself) stays zero."""
        ff = np.asarray(ff, dtype=np.float64)
        return np.where(ff > 0, self.congestion_a_s + self.congestion_b * ff, 0.0)

    @cached_property
    def nearest_idle(self) -> IntArray:
        """For every stop, the idle stop closest to it by travel time (``p_n^idle``)."""
        t = self.time_s[:, self.idle_stops]
        return np.asarray(self.idle_stops[np.argmin(t, axis=1)], dtype=np.int64)

    # ----- legs and positions ----------------------------------------------------------
    def leg(self, i: int, j: int) -> Leg:
        """The fastest path from stop ``i`` to stop ``j`` as a polyline."""
        key = (i, j)
        cache = self._leg_cache
        if key not in cache:
            cache[key] = self._build_leg(i, j)
        return cache[key]

    @cached_property
    def _leg_cache(self) -> dict[tuple[int, int], Leg]:
        return {}

    def _build_leg(self, i: int, j: int) -> Leg:
        total_s = float(self.time_s[i, j])
        if self.graph is None or self.tables is None or self.stop_node is None or i == j:
            lat = np.array([self.stop_lat[i], self.stop_lat[j]])
            lon = np.array([self.stop_lon[i], self.stop_lon[j]])
            return Leg(lat, lon, np.array([0.0, total_s]), np.array([0.0, self.dist_m[i, j]]),
                       np.full(2, -1, dtype=np.int64), np.array([i, j], dtype=np.int64))
        nodes = self._node_path(int(self.stop_node[i]), j)
        ff_left = self.tables.ff_to_stop[j, nodes]
        m_left = self.tables.dist_to_stop[j, nodes]
        ff_cum = ff_left[0] - ff_left
        scale = total_s / ff_cum[-1] if ff_cum[-1] > 0 else 0.0
        stops = np.full(len(nodes), -1, dtype=np.int64)
        stops[0], stops[-1] = i, j
        return Leg(self.graph.node_lat[nodes], self.graph.node_lon[nodes], ff_cum * scale,
                   m_left[0] - m_left, nodes, stops)

    def _node_path(self, start: int, j: int) -> IntArray:
        assert self.tables is not None
        assert self.stop_node is not None
        hop = self.tables.next_hop[j]
        target = int(self.stop_node[j])
        path = [start]
        u = start
        while u != target:
            u = int(hop[u])
            if u < 0 or len(path) > len(hop):
                raise RuntimeError(f"no road path to stop {self.stop_id[j]}")
            path.append(u)
        return np.asarray(path, dtype=np.int64)

    def times_from(self, pos: Position) -> FloatArray:
        """Congested seconds from a position to every stop (re-routing, docs/design.md §2, §6)."""
        return self._from_position(pos)[0]

    def dists_from(self, pos: Position) -> FloatArray:
        """Metres from a position to every stop, along the paths :meth:`times_from` uses."""
        return self._from_position(pos)[1]

    def _from_position(self, pos: Position) -> tuple[FloatArray, FloatArray]:
        leg = pos.leg
        end = leg.end_stop
        # Option 1: carry on to the leg's end stop, then onward.
        t = pos.remaining_s + self.time_s[end]
        d = (leg.distance_m - pos.dist_done_m) + self.dist_m[end]
        if pos.at_end:
            return t, d
        m = pos.ahead
        t_to_next = leg.cum_s[m] - pos.elapsed_s
        d_to_next = leg.cum_m[m] - pos.dist_done_m
        if leg.nodes[m] >= 0 and self.tables is not None:
            # Option 2: reach the next road node, then any fastest path from there.
            u = int(leg.nodes[m])
            t2 = t_to_next + self.congested(self.tables.ff_to_stop[:, u])
            d2 = d_to_next + self.tables.dist_to_stop[:, u]
            better = t2 < t
            t, d = np.where(better, t2, t), np.where(better, d2, d)
        elif leg.nodes[m] < 0 and leg.stops[m - 1] >= 0:
            # Matrix-only zone: turn back to the stop just left, then onward.
            back = int(leg.stops[m - 1])
            t2 = (pos.elapsed_s - leg.cum_s[m - 1]) + self.time_s[back]
            d2 = (pos.dist_done_m - leg.cum_m[m - 1]) + self.dist_m[back]
            better = t2 < t
            t, d = np.where(better, t2, t), np.where(better, d2, d)
        t = np.asarray(t, dtype=np.float64)
        d = np.asarray(d, dtype=np.float64)
        return t, d

    def leg_from(self, pos: Position, k: int) -> Leg:
        """The path from a position to stop ``k``, the one :meth:`times_from` costs."""
        leg = pos.leg
        end = leg.end_stop
        t_all, _ = self._from_position(pos)
        carry_on_t = pos.remaining_s + self.time_s[end, k]
        head_lat, head_lon = np.array([pos.lat]), np.array([pos.lon])
        if pos.at_end or t_all[k] >= carry_on_t:
            rest = slice(pos.ahead, None) if not pos.at_end else slice(len(leg.lat) - 1, None)
            lat = np.concatenate([head_lat, leg.lat[rest]])
            lon = np.concatenate([head_lon, leg.lon[rest]])
            cum_s = np.concatenate([[0.0], leg.cum_s[rest] - pos.elapsed_s])
            cum_m = np.concatenate([[0.0], leg.cum_m[rest] - pos.dist_done_m])
            nodes = np.concatenate([[-1], leg.nodes[rest]])
            stops = np.concatenate([[-1], leg.stops[rest]])
            if end != k:
                onward = self.leg(end, k)
                lat = np.concatenate([lat, onward.lat[1:]])
                lon = np.concatenate([lon, onward.lon[1:]])
                cum_s = np.concatenate([cum_s, cum_s[-1] + onward.cum_s[1:]])
                cum_m = np.concatenate([cum_m, cum_m[-1] + onward.cum_m[1:]])
                nodes = np.concatenate([nodes, onward.nodes[1:]])
                stops = np.concatenate([stops, onward.stops[1:]])
            return Leg(lat, lon, cum_s, cum_m, nodes.astype(np.int64), stops.astype(np.int64))
        m = pos.ahead
        t0 = leg.cum_s[m] - pos.elapsed_s
        d0 = leg.cum_m[m] - pos.dist_done_m
        if leg.nodes[m] >= 0 and self.tables is not None and self.stop_node is not None:
            u = int(leg.nodes[m])
            nodes = self._node_path(u, k)
            ff_left = self.tables.ff_to_stop[k, nodes]
            m_left = self.tables.dist_to_stop[k, nodes]
            ff_total = ff_left[0]
            congested_total = float(self.congested(np.array([ff_total]))[0])
            scale = congested_total / ff_total if ff_total > 0 else 0.0
            cum_s = np.concatenate([[0.0], t0 + (ff_total - ff_left) * scale])
            cum_m = np.concatenate([[0.0], d0 + (m_left[0] - m_left)])
            stops = np.full(len(nodes) + 1, -1, dtype=np.int64)
            stops[-1] = k
            return Leg(np.concatenate([head_lat, self.graph.node_lat[nodes]]),  # type: ignore[union-attr]
                       np.concatenate([head_lon, self.graph.node_lon[nodes]]),  # type: ignore[union-attr]
                       cum_s, cum_m, np.concatenate([[-1], nodes]).astype(np.int64), stops)
        back = int(leg.stops[m - 1])
        tb = pos.elapsed_s - leg.cum_s[m - 1]
        db = pos.dist_done_m - leg.cum_m[m - 1]
        lat = np.array([pos.lat, self.stop_lat[back], self.stop_lat[k]])
        lon = np.array([pos.lon, self.stop_lon[back], self.stop_lon[k]])
        return Leg(lat, lon, np.array([0.0, tb, tb + self.time_s[back, k]]),
                   np.array([0.0, db, db + self.dist_m[back, k]]),
                   np.full(3, -1, dtype=np.int64), np.array([-1, back, k], dtype=np.int64))

    # ----- summary -------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """Counts and travel-time statistics, as ``zone show`` prints them."""
        off = ~np.eye(self.n_stops, dtype=bool)
        kinds = np.asarray(self.stop_kind)
        out: dict[str, Any] = {
            "zone": self.name,
            "stops": self.n_stops,
            "existing_stops": int(np.sum(kinds != "new")),
            "stations": int(np.sum(kinds == "station")),
            "new_stops": int(np.sum(kinds == "new")),
            "idle_stops": len(self.idle_stops),
            "mean_stop_time_s": float(self.time_s[off].mean()) if self.n_stops > 1 else 0.0,
            "max_stop_time_s": float(self.time_s.max()),
            "access_links": int(np.sum(self.access_m > 0)) if self.access_m is not None else 0,
        }
        if self.graph is not None:
            out["network_nodes"] = self.graph.n_nodes
            out["network_edges"] = self.graph.n_edges
            out["network_km"] = float(self.graph.length_m.sum() / 1000.0)
        return out
