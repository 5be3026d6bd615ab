"""Road-network algorithms: noding GDOT lines, road classes, joining, cropping, snapping.

Geometry is computed in a local equirectangular projection (metres east and north of a
reference point); over a zone of a few tens of kilometres its error is far below the
snapping tolerances used here.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from microtransit._types import FloatArray, IntArray
from microtransit.zone.io import ClassLines, RoadNetwork
from microtransit.zone.network import haversine_m
from microtransit.zone.params import ACCESS_CLASS, LOCAL_CLASS, ZoneParams

log = logging.getLogger("microtransit")

EARTH_R = 6_371_008.8


@dataclass(frozen=True)
class LocalProjection:
    """Metres east (x) and north (y) of ``(lat0, lon0)``."""

    lat0: float
    lon0: float

    def xy(self, lat: Any, lon: Any) -> tuple[FloatArray, FloatArray]:
        """Metres east and north of the origin, for arrays of latitudes and longitudes."""
        lat = np.asarray(lat, dtype=np.float64)
        lon = np.asarray(lon, dtype=np.float64)
        x = np.radians(lon - self.lon0) * EARTH_R * np.cos(np.radians(self.lat0))
        y = np.radians(lat - self.lat0) * EARTH_R
        return x, y

    def latlon(self, x: Any, y: Any) -> tuple[FloatArray, FloatArray]:
        """Latitudes and longitudes of points ``x`` metres east and ``y`` metres north (the
        inverse of :meth:`xy`)."""
        lat = self.lat0 + np.degrees(np.asarray(y) / EARTH_R)
        lon = self.lon0 + np.degrees(np.asarray(x) / (EARTH_R * np.cos(np.radians(self.lat0))))
        return np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)

    def geometry(self, geom: Any) -> Any:
        """A shapely geometry in lon/lat, projected."""
        def fn(coords: FloatArray) -> FloatArray:
            x, y = self.xy(coords[:, 1], coords[:, 0])
            return np.column_stack([x, y])
        return shapely.transform(geom, fn)


def _segments_tree(proj: LocalProjection, lat: FloatArray, lon: FloatArray, a: IntArray,
                   b: IntArray) -> tuple[shapely.STRtree, FloatArray, FloatArray]:
    x, y = proj.xy(lat, lon)
    coords = np.stack([np.column_stack([x[a], y[a]]), np.column_stack([x[b], y[b]])], axis=1)
    segs = shapely.linestrings(coords)
    return shapely.STRtree(segs), x, y


# --------------------------------------------------------------------------------------
def node_lines(lines: ClassLines, *, endpoint_join_m: float,
               proj: LocalProjection | None = None) -> RoadNetwork:
    """Turn class lines into a two-way graph that meets only at real junctions.

    Every vertex is a node; lines meet where they share a vertex (same coordinates to
    1e-7 degree, about 1 cm) and where the end of an arterial or collector line (class 3
    or more) that is no other line's vertex lies within ``endpoint_join_m`` of another
    arterial or collector (a T-junction drawn short of, or without a vertex on, the
    through line). Interstate and freeway ends join only at shared vertices. Lines that
    cross without a shared vertex (grade-separated interchanges) never meet.
    """
    if not lines.coords:
        raise ValueError("no lines")
    allc = np.concatenate(lines.coords)
    if proj is None:
        proj = LocalProjection(float(allc[:, 1].mean()), float(allc[:, 0].mean()))
    keys = np.round(allc * 1e7).astype(np.int64)
    uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    node_lon = uniq[:, 0] / 1e7
    node_lat = uniq[:, 1] / 1e7
    starts = np.cumsum([0] + [len(c) for c in lines.coords])
    line_nodes = [inverse[starts[k]:starts[k + 1]] for k in range(len(lines.coords))]
    # segments of every line
    seg_a = np.concatenate([ln[:-1] for ln in line_nodes])
    seg_b = np.concatenate([ln[1:] for ln in line_nodes])
    seg_line = np.concatenate([np.full(len(ln) - 1, k) for k, ln in enumerate(line_nodes)])
    # T-junctions: a line end that is no other line's vertex, near another line's segment.
    use = np.bincount(inverse, minlength=len(uniq))
    ends = np.array([[ln[0], k] for k, ln in enumerate(line_nodes)]
                    + [[ln[-1], k] for k, ln in enumerate(line_nodes)])
    lonely = ends[(use[ends[:, 0]] == 1) & (lines.f_system[ends[:, 1]] >= 3)]
    inserts: dict[int, list[tuple[float, int]]] = {}
    links: list[tuple[int, int, int]] = []
    if len(lonely) and endpoint_join_m > 0:
        tree, x, y = _segments_tree(proj, node_lat, node_lon, seg_a, seg_b)
        pts = shapely.points(x[lonely[:, 0]], y[lonely[:, 0]])
        hits = tree.query(pts, predicate="dwithin", distance=endpoint_join_m)
        best: dict[int, tuple[float, int]] = {}
        for p, s in zip(hits[0], hits[1], strict=True):
            if seg_line[s] == lonely[p, 1] or lines.f_system[seg_line[s]] < 3:
                continue
            d = float(shapely.distance(pts[p], tree.geometries[s]))
            if p not in best or d < best[p][0]:
                best[p] = (d, int(s))
        extra_lat: list[float] = []
        extra_lon: list[float] = []
        for p, (d, s) in sorted(best.items()):
            seg = tree.geometries[s]
            t = float(shapely.line_locate_point(seg, pts[p], normalized=True))
            end_node = int(lonely[p, 0])
            if d < 0.5:
                inserts.setdefault(s, []).append((t, end_node))
                continue
            # a new vertex on the through line, and a short link from the line's end
            q = shapely.line_interpolate_point(seg, t, normalized=True)
            qlat, qlon = proj.latlon(shapely.get_x(q), shapely.get_y(q))
            new_node = len(node_lat) + len(extra_lat)
            extra_lat.append(float(qlat))
            extra_lon.append(float(qlon))
            inserts.setdefault(s, []).append((t, new_node))
            links.append((end_node, new_node, int(lines.f_system[lonely[p, 1]])))
        node_lat = np.concatenate([node_lat, extra_lat])
        node_lon = np.concatenate([node_lon, extra_lon])
        log.info("GDOT noding: %d line ends joined to another line", len(best))
    tails: list[int] = []
    heads: list[int] = []
    for s in range(len(seg_a)):
        chain = [int(seg_a[s])]
        for _, node in sorted(inserts.get(s, [])):
            chain.append(node)
        chain.append(int(seg_b[s]))
        tails += chain[:-1]
        heads += chain[1:]
    t_arr = np.asarray(tails, dtype=np.int64)
    h_arr = np.asarray(heads, dtype=np.int64)
    line_class = np.empty(len(seg_a), dtype=np.int64)
    line_class[:] = lines.f_system[seg_line]
    cls_per_edge: list[int] = []
    for s in range(len(seg_a)):
        cls_per_edge += [int(line_class[s])] * (len(inserts.get(s, [])) + 1)
    cls = np.asarray(cls_per_edge, dtype=np.int8)
    if links:
        la = np.asarray(links, dtype=np.int64)
        t_arr = np.concatenate([t_arr, la[:, 0]])
        h_arr = np.concatenate([h_arr, la[:, 1]])
        cls = np.concatenate([cls, la[:, 2].astype(np.int8)])
    # two-way
    tail = np.concatenate([t_arr, h_arr])
    head = np.concatenate([h_arr, t_arr])
    cls = np.concatenate([cls, cls])
    length = haversine_m(node_lat[tail], node_lon[tail], node_lat[head], node_lon[head])
    return _finish(node_lat, node_lon, tail, head, length, cls)


def _finish(lat: FloatArray, lon: FloatArray, tail: IntArray, head: IntArray,
            length: FloatArray, cls: NDArray[np.int8]) -> RoadNetwork:
    """Drop self-loops; among parallel edges keep the shortest (then the higher class)."""
    keep = tail != head
    tail, head, length, cls = tail[keep], head[keep], length[keep], cls[keep]
    key = tail * len(lat) + head
    order = np.lexsort((cls, length, key))
    ks = key[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = ks[1:] != ks[:-1]
    sel = np.sort(order[first])
    return RoadNetwork(np.asarray(lat, np.float64), np.asarray(lon, np.float64),
                       tail[sel].astype(np.int64), head[sel].astype(np.int64),
                       np.asarray(length[sel], np.float64), cls[sel].astype(np.int8))


# --------------------------------------------------------------------------------------
def classify_edges(net: RoadNetwork, lines: ClassLines, params: ZoneParams,
                   proj: LocalProjection) -> RoadNetwork:
    """Give each edge the class of the GDOT line it runs along (else keep its class).

    An edge matches a line segment when the edge's midpoint lies within
    ``class_match_m`` of it and their directions differ by at most
    ``class_match_angle_deg``; the highest class (lowest code) among matches wins.
    """
    if not lines.coords:
        return net
    seg_xy = []
    seg_cls = []
    for c, f in zip(lines.coords, lines.f_system, strict=True):
        x, y = proj.xy(c[:, 1], c[:, 0])
        xy = np.column_stack([x, y])
        seg_xy.append(np.stack([xy[:-1], xy[1:]], axis=1))
        seg_cls.append(np.full(len(c) - 1, f))
    segs_arr = np.concatenate(seg_xy)
    cls_arr = np.concatenate(seg_cls)
    seg_len = np.linalg.norm(segs_arr[:, 1] - segs_arr[:, 0], axis=1)
    ok = seg_len > 0
    segs_arr, cls_arr, seg_len = segs_arr[ok], cls_arr[ok], seg_len[ok]
    tree = shapely.STRtree(shapely.linestrings(segs_arr))
    x, y = proj.xy(net.node_lat, net.node_lon)
    mx = (x[net.tail] + x[net.head]) / 2
    my = (y[net.tail] + y[net.head]) / 2
    dx, dy = x[net.head] - x[net.tail], y[net.head] - y[net.tail]
    elen = np.hypot(dx, dy)
    pts = shapely.points(mx, my)
    e_idx, s_idx = tree.query(pts, predicate="dwithin", distance=params.class_match_m)
    sdir = (segs_arr[s_idx, 1] - segs_arr[s_idx, 0]) / seg_len[s_idx, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        cosang = np.abs(dx[e_idx] * sdir[:, 0] + dy[e_idx] * sdir[:, 1]) / elen[e_idx]
    cos_min = np.cos(np.radians(params.class_match_angle_deg))
    good = (elen[e_idx] > 0) & (cosang >= cos_min)
    new_cls = net.road_class.astype(np.int64).copy()
    best = np.full(net.n_edges, 99, dtype=np.int64)
    np.minimum.at(best, e_idx[good], cls_arr[s_idx[good]])
    matched = best < 99
    new_cls[matched] = best[matched]
    log.info("road classes: %d of %d edges matched a GDOT line", int(matched.sum()), net.n_edges)
    return RoadNetwork(net.node_lat, net.node_lon, net.tail, net.head, net.length_m,
                       new_cls.astype(np.int8), net.speed_kmh)


def join_networks(base: RoadNetwork, extra: RoadNetwork, *, join_m: float,
                  proj: LocalProjection, min_class: int = 3) -> tuple[RoadNetwork, int]:
    """Union of two networks, connected where they meet.

    Each node of ``extra`` on a road of class ``min_class`` or lower (not a limited-access
    interstate or freeway, which meets other roads only at ramps) that lies within
    ``join_m`` of a node of ``base`` is joined to the nearest such node by a two-way link
    of its straight-line length at local class. Returns the network and the link count.
    """
    n0 = base.n_nodes
    x0, y0 = proj.xy(base.node_lat, base.node_lon)
    x1, y1 = proj.xy(extra.node_lat, extra.node_lon)
    eligible = np.zeros(extra.n_nodes, dtype=bool)
    eligible[extra.tail[extra.road_class >= min_class]] = True
    cand = np.flatnonzero(eligible)
    tree = shapely.STRtree(shapely.points(x0, y0))
    pts = shapely.points(x1[cand], y1[cand])
    idx, dist = tree.query_nearest(pts, max_distance=join_m, return_distance=True,
                                   all_matches=False)
    a = cand[idx[0]] + n0
    b = idx[1]
    lat = np.concatenate([base.node_lat, extra.node_lat])
    lon = np.concatenate([base.node_lon, extra.node_lon])
    tail = np.concatenate([base.tail, extra.tail + n0, a, b])
    head = np.concatenate([base.head, extra.head + n0, b, a])
    link_len = np.maximum(dist, 0.0)
    length = np.concatenate([base.length_m, extra.length_m, link_len, link_len])
    cls = np.concatenate([base.road_class, extra.road_class,
                          np.full(2 * len(a), LOCAL_CLASS, dtype=np.int8)])
    return _finish(lat, lon, tail, head, length, cls), len(a)


def crop(net: RoadNetwork, polygon_xy: Any, proj: LocalProjection, buffer_m: float
         ) -> RoadNetwork:
    """The network induced by the nodes within ``buffer_m`` of the (projected) polygon."""
    region = polygon_xy.buffer(buffer_m) if buffer_m > 0 else polygon_xy
    x, y = proj.xy(net.node_lat, net.node_lon)
    return induced(net, shapely.contains_xy(region, x, y))


def induced(net: RoadNetwork, mask: NDArray[np.bool_]) -> RoadNetwork:
    """The sub-network on the nodes of ``mask`` (renumbered in order)."""
    remap = np.full(net.n_nodes, -1, dtype=np.int64)
    remap[mask] = np.arange(int(mask.sum()))
    keep = mask[net.tail] & mask[net.head]
    speed = None if net.speed_kmh is None else net.speed_kmh[keep]
    return RoadNetwork(net.node_lat[mask], net.node_lon[mask], remap[net.tail[keep]],
                       remap[net.head[keep]], net.length_m[keep], net.road_class[keep], speed)


def largest_scc(net: RoadNetwork) -> RoadNetwork:
    """The network restricted to its largest strongly connected component."""
    if net.n_nodes == 0:
        return net
    m = csr_matrix((np.ones(net.n_edges), (net.tail, net.head)), shape=(net.n_nodes,) * 2)
    _, labels = connected_components(m, directed=True, connection="strong")
    big = np.bincount(labels).argmax()
    return induced(net, labels == big)


# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Snapped:
    """Stops placed on a network: ``stop_node[k]`` is stop ``k``'s own node."""

    network: RoadNetwork
    stop_node: IntArray
    snap_m: FloatArray  # straight-line distance from the stop to the road
    access_m: FloatArray  # access-link length (0 = the stop is on the road)


def snap_stops(net: RoadNetwork, lat: FloatArray, lon: FloatArray, params: ZoneParams,
               proj: LocalProjection) -> Snapped:
    """Put each stop on its own node at the nearest point of the nearest road.

    The edge there (both directions if two-way) is split at that point. A stop farther
    than ``snap_tolerance_m`` from every road keeps its own coordinates and gets a
    two-way access link to that point, of length straight line x ``access_circuity``
    at local-street speed (class 0). Several stops on one edge split it into a chain.
    """
    lat = np.asarray(lat, dtype=np.float64)
    lon = np.asarray(lon, dtype=np.float64)
    n_stops = len(lat)
    if n_stops == 0:
        return Snapped(net, np.zeros(0, np.int64), np.zeros(0), np.zeros(0))
    # undirected segments
    lo = np.minimum(net.tail, net.head)
    hi = np.maximum(net.tail, net.head)
    pair_key = lo * net.n_nodes + hi
    pairs, pair_of_edge = np.unique(pair_key, return_inverse=True)
    pa, pb = pairs // net.n_nodes, pairs % net.n_nodes
    tree, x, y = _segments_tree(proj, net.node_lat, net.node_lon, pa, pb)
    sx, sy = proj.xy(lat, lon)
    pts = shapely.points(sx, sy)
    idx, dist = tree.query_nearest(pts, return_distance=True, all_matches=False)
    seg_of_stop = np.empty(n_stops, dtype=np.int64)
    seg_of_stop[idx[0]] = idx[1]
    d_of_stop = np.empty(n_stops)
    d_of_stop[idx[0]] = dist
    segs = tree.geometries[seg_of_stop]
    t = np.asarray(shapely.line_locate_point(segs, pts, normalized=True), dtype=np.float64)
    # fraction from pa to pb; the snapped point
    px = x[pa[seg_of_stop]] + t * (x[pb[seg_of_stop]] - x[pa[seg_of_stop]])
    py = y[pa[seg_of_stop]] + t * (y[pb[seg_of_stop]] - y[pa[seg_of_stop]])
    plat, plon = proj.latlon(px, py)
    n0 = net.n_nodes
    split_node = n0 + np.arange(n_stops)  # node at the snapped point
    new_lat = [plat]
    new_lon = [plon]
    off = d_of_stop > params.snap_tolerance_m
    n_off = int(off.sum())
    stop_node = split_node.copy()
    stop_node[off] = n0 + n_stops + np.arange(n_off)
    new_lat.append(lat[off])
    new_lon.append(lon[off])
    # rebuild edges: split every directed edge of a segment that carries stops
    by_seg: dict[int, list[tuple[float, int]]] = {}
    for k in range(n_stops):
        by_seg.setdefault(int(seg_of_stop[k]), []).append((float(t[k]), int(split_node[k])))
    split_edge = np.isin(pair_of_edge, np.fromiter(by_seg, dtype=np.int64))
    tails = [net.tail[~split_edge]]
    heads = [net.head[~split_edge]]
    lens = [net.length_m[~split_edge]]
    clss = [net.road_class[~split_edge]]
    own_speed = net.speeds_kmh()
    speeds = [own_speed[~split_edge]]
    for e in np.flatnonzero(split_edge):
        s = int(pair_of_edge[e])
        u, v, length = int(net.tail[e]), int(net.head[e]), float(net.length_m[e])
        forward = u == pa[s]
        items = sorted(by_seg[s]) if forward else sorted((1 - tt, nd) for tt, nd in by_seg[s])
        chain = [u] + [nd for _, nd in items] + [v]
        fr = np.array([0.0] + [tt for tt, _ in items] + [1.0])
        tails.append(np.asarray(chain[:-1], dtype=np.int64))
        heads.append(np.asarray(chain[1:], dtype=np.int64))
        lens.append(np.diff(fr) * length)
        clss.append(np.full(len(chain) - 1, net.road_class[e], dtype=np.int8))
        speeds.append(np.full(len(chain) - 1, own_speed[e]))
    access = np.zeros(n_stops)
    access[off] = d_of_stop[off] * params.access_circuity
    a, b = split_node[off], stop_node[off]
    tails += [a, b]
    heads += [b, a]
    lens += [access[off], access[off]]
    clss += [np.full(2 * n_off, ACCESS_CLASS, dtype=np.int8)]
    speeds += [np.full(2 * n_off, np.nan)]  # access links: local-street speed
    out = RoadNetwork(np.concatenate([net.node_lat, *new_lat]),
                      np.concatenate([net.node_lon, *new_lon]),
                      np.concatenate(tails).astype(np.int64),
                      np.concatenate(heads).astype(np.int64),
                      np.concatenate(lens).astype(np.float64),
                      np.concatenate(clss).astype(np.int8),
                      None if net.speed_kmh is None else np.concatenate(speeds))
    return Snapped(out, stop_node, d_of_stop, access)


def farthest_point_stops(cand_x: FloatArray, cand_y: FloatArray, stop_x: FloatArray,
                         stop_y: FloatArray, k: int) -> IntArray:
    """Greedy max-gap placement: ``k`` candidates, each the one farthest from every stop so far.

    This is the farthest-point (Gonzalez) heuristic for the k-centre problem: it
    shrinks the largest distance from any road node to its nearest stop, a 2-approximation
    of the best possible. Ties go to the lowest candidate index (deterministic).
    """
    if k <= 0 or len(cand_x) == 0:
        return np.zeros(0, dtype=np.int64)
    if len(stop_x):
        tree = shapely.STRtree(shapely.points(stop_x, stop_y))
        _, d = tree.query_nearest(shapely.points(cand_x, cand_y), return_distance=True,
                                  all_matches=False)
        gap = np.asarray(d, dtype=np.float64)
    else:
        gap = np.full(len(cand_x), np.inf)
    chosen: list[int] = []
    for _ in range(min(k, len(cand_x))):
        c = int(np.argmax(gap))
        if not gap[c] > 0:
            break
        chosen.append(c)
        gap = np.minimum(gap, np.hypot(cand_x - cand_x[c], cand_y - cand_y[c]))
    return np.asarray(chosen, dtype=np.int64)
