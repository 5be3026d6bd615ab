"""Fastest paths recomputed from a zone's raw data, and the pieces a planned leg is made of
(docs/design.md §2, §6): the audit's own road model, independent of ``Zone.leg``."""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from microtransit._types import FloatArray, IntArray
from microtransit.audit.tolerances import TOL, TOL_DEG
from microtransit.zone.model import Zone

_PathCaches = tuple[dict[int, tuple[FloatArray, FloatArray]], dict[int, FloatArray],
                    dict[int, FloatArray]]
_PATHS: weakref.WeakKeyDictionary[Zone, _PathCaches] = weakref.WeakKeyDictionary()


def _shared_paths(zone: Zone) -> _PathCaches:
    """The fastest-path caches of ``zone`` (from a node, longest from a node, to a stop),
    kept while the zone object lives. Their values depend on the zone's raw graph only."""
    caches = _PATHS.get(zone)
    if caches is None:
        caches = _PATHS.setdefault(zone, ({}, {}, {}))
    return caches


def _frozen(a: FloatArray) -> FloatArray:
    """``a`` made read-only: a shared path array is never changed by one audit for the
    next."""
    a.flags.writeable = False
    return a


class Roads:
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
        # the paths are the zone's alone: every audit of this zone object in this process
        # (a sweep worker audits hundreds of runs of one zone) shares them
        self._from, self._lmax, self._to = _shared_paths(zone)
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
        """Congested seconds of a path of ``f`` free-flow seconds (``a + b * f``)."""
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
            self._from[u] = (_frozen(d), _frozen(lmin))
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
            self._lmax[u] = _frozen(lmax)
        return self._lmax[u]

    def _tight(self, d: FloatArray) -> np.ndarray:
        dt, dh = d[self.tail], d[self.head]
        ok = np.isfinite(dt) & np.isfinite(dh)
        return ok & (np.abs(dt + self.ff - dh) <= 1e-9 * np.maximum(1.0, dh))

    def to_stop(self, k: int) -> FloatArray:
        """Free-flow seconds from every node to stop ``k``."""
        if k not in self._to:
            self._to[k] = _frozen(np.asarray(dijkstra(self.rev, directed=True,
                                                      indices=int(self.node[k])),
                                             dtype=np.float64))
        return self._to[k]

    def stop_times(self, i: int, js: IntArray) -> FloatArray:
        """Congested seconds of the fastest paths from stop ``i`` to the stops ``js``."""
        if self.graph:
            f = self.from_node(int(self.node[i]))[0][self.node[js]]
        else:
            f = np.asarray(self.zone.ff_s[i, js], dtype=np.float64)
        return np.where(f > 0, self.a + self.b * f, 0.0)

    # ----- pieces of a planned leg -------------------------------------------------------
    def from_stop(self, i: int, k: int) -> list[Piece]:
        """The plan of a leg from stop ``i`` to stop ``k``."""
        if self.graph:
            u = int(self.node[i])
            f = float(self.from_node(u)[0][self.node[k]])
            return [PathPiece(u, k, self.scale(f))]
        z = self.zone
        return [LinePiece(float(z.stop_lat[i]), float(z.stop_lon[i]), i, k,
                      self.congested(float(z.ff_s[i, k])), float(z.dist_m[i, k]))]

    def onward(self, start: int, k: int) -> list[Piece]:
        """From a road node (graph) or a stop (matrix) on to stop ``k``."""
        if self.graph:
            f = float(self.from_node(start)[0][self.node[k]])
            return [PathPiece(start, k, self.scale(f))]
        return self.from_stop(start, k) if start != k else []


class Piece:
    """Part of a planned leg: its congested duration, length range and where it ends."""

    end_stop: int = -1

    def duration(self, roads: Roads) -> float:
        """Congested seconds of this piece."""
        raise NotImplementedError

    def length(self, roads: Roads) -> tuple[float, float]:
        """Metres of this piece: the shortest and longest length of its fastest paths."""
        raise NotImplementedError

    def cuts(self, roads: Roads, x: float, lat: float, lon: float) -> list[Cut]:
        """Where the vehicle can be ``x`` seconds into this piece, matching ``(lat, lon)``."""
        raise NotImplementedError


@dataclass(frozen=True)
class Cut:
    """A position on a piece: length done on the piece, what is left, the turn-off option."""

    lat: float
    lon: float
    done_m: tuple[float, float]
    rest: list[Piece]
    turn: list[Piece]  # to the next road node (graph) or back to the stop just left (matrix)
    turn_to: int  # that node or stop, -1 when there is no turn-off


@dataclass(frozen=True)
class PathPiece(Piece):
    """Graph: a fastest path from node ``a`` to stop ``k``, ``scale`` congested s per ff s."""

    a: int
    k: int
    scale: float

    @property
    def end_stop(self) -> int:  # type: ignore[override]
        """The stop this piece ends at."""
        return self.k

    def duration(self, roads: Roads) -> float:
        """Congested seconds of this piece."""
        return self.scale * float(roads.from_node(self.a)[0][roads.node[self.k]])

    def length(self, roads: Roads) -> tuple[float, float]:
        """Metres of this piece: the shortest and longest length of its fastest paths."""
        j = roads.node[self.k]
        lo = float(roads.from_node(self.a)[1][j])
        return lo, lo  # the upper end is looked up only when needed (see _length_ok)

    def cuts(self, roads: Roads, x: float, lat: float, lon: float) -> list[Cut]:
        """Where the vehicle can be ``x`` seconds into this piece, matching ``(lat, lon)``."""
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
            edge = EdgePiece(int(e), w, self.scale)
            done = (float(lmin[t[e]]) + w * roads.len[e], float(lmax[t[e]]) + w * roads.len[e])
            out.append(Cut(float(plat), float(plon), done,
                            [edge, PathPiece(int(h[e]), self.k, self.scale)], [edge], int(h[e])))
        return out


@dataclass(frozen=True)
class EdgePiece(Piece):
    """Graph: the rest of edge ``e`` from fraction ``w`` on, at ``scale``."""

    e: int
    w: float
    scale: float

    def duration(self, roads: Roads) -> float:
        """Congested seconds of this piece."""
        return self.scale * (1.0 - self.w) * float(roads.ff[self.e])

    def length(self, roads: Roads) -> tuple[float, float]:
        """Metres of this piece: the shortest and longest length of its fastest paths."""
        m = (1.0 - self.w) * float(roads.len[self.e])
        return m, m

    def cuts(self, roads: Roads, x: float, lat: float, lon: float) -> list[Cut]:
        """Where the vehicle can be ``x`` seconds into this piece, matching ``(lat, lon)``."""
        full = self.scale * float(roads.ff[self.e])
        w = min(1.0, self.w + x / full) if full > 0 else 1.0
        u, v = roads.tail[self.e], roads.head[self.e]
        plat = roads.lat[u] + w * (roads.lat[v] - roads.lat[u])
        plon = roads.lon[u] + w * (roads.lon[v] - roads.lon[u])
        if abs(plat - lat) > TOL_DEG or abs(plon - lon) > TOL_DEG:
            return []
        edge = EdgePiece(self.e, w, self.scale)
        m = (w - self.w) * float(roads.len[self.e])
        return [Cut(float(plat), float(plon), (m, m), [edge], [edge], int(v))]


@dataclass(frozen=True)
class LinePiece(Piece):
    """Matrix zone: straight from a point (stop ``start`` or a position, -1) to stop ``k``."""

    lat0: float
    lon0: float
    start: int
    k: int
    t: float
    m: float

    @property
    def end_stop(self) -> int:  # type: ignore[override]
        """The stop this piece ends at."""
        return self.k

    def duration(self, roads: Roads) -> float:
        """Congested seconds of this piece."""
        return self.t

    def length(self, roads: Roads) -> tuple[float, float]:
        """Metres of this piece: the shortest and longest length of its fastest paths."""
        return self.m, self.m

    def cuts(self, roads: Roads, x: float, lat: float, lon: float) -> list[Cut]:
        """Where the vehicle can be ``x`` seconds into this piece, matching ``(lat, lon)``."""
        z = roads.zone
        w = min(1.0, max(0.0, x / self.t)) if self.t > 0 else 1.0
        plat = self.lat0 + w * (float(z.stop_lat[self.k]) - self.lat0)
        plon = self.lon0 + w * (float(z.stop_lon[self.k]) - self.lon0)
        if abs(plat - lat) > TOL_DEG or abs(plon - lon) > TOL_DEG:
            return []
        rest: list[Piece] = [LinePiece(plat, plon, -1, self.k, self.t - x, (1 - w) * self.m)]
        turn: list[Piece] = []
        if self.start >= 0:  # turn back to the stop just left
            turn = [LinePiece(plat, plon, -1, self.start, x, w * self.m)]
        return [Cut(plat, plon, (w * self.m, w * self.m), rest, turn,
                     self.start if self.start >= 0 else -1)]


