"""Build zones from raw data: stops, new virtual stops, idle stops, travel times.

The data and the rules for it are docs/design.md §13.

The recipe for a road-network zone (:func:`build_network_zone`):

1. crop the road network to the zone polygon plus ``crop_buffer_m`` (fastest paths
   between stops near the edge may leave the polygon) and keep its largest strongly
   connected part, so that every stop reaches every stop;
2. existing stops: the MARTA stops inside the polygon, each rail station (its parent
   and all its bays) merged into one stop at the parent station's position;
3. snap every existing stop to the nearest point of the nearest road, splitting the
   edge there; stops beyond ``snap_tolerance_m`` get an access link;
4. new virtual stops on road nodes inside the polygon, by the farthest-point rule (each
   new stop goes to the road node farthest from every stop so far), until the zone has
   its target total; nodes only on interstates and freeways are not candidates;
5. idle stops: for each hint, the stop nearest to it (distinct stops);
6. reverse Dijkstra from every stop (:func:`~microtransit.zone.assemble.zone_from_graph`).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from microtransit._types import FloatArray, IntArray
from microtransit.errors import InputError
from microtransit.zone.assemble import zone_from_graph, zone_from_matrix
from microtransit.zone.io import (
    MatrixInput,
    RoadNetwork,
    StopTable,
    ZoneSpec,
)
from microtransit.zone.model import Zone
from microtransit.zone.network import RoadGraph, haversine_m
from microtransit.zone.params import ACCESS_CLASS, ZoneParams
from microtransit.zone.roads import (
    LocalProjection,
    crop,
    farthest_point_stops,
    largest_scc,
    snap_stops,
)

log = logging.getLogger("microtransit")


@dataclass(frozen=True)
class ExistingStops:
    """Stops that exist before the zone is built (MARTA stops and merged stations)."""

    stop_id: tuple[str, ...]
    stop_name: tuple[str, ...]
    lat: FloatArray
    lon: FloatArray
    kind: tuple[str, ...]  # "station" | "bus"
    merged_bays: int = 0  # GTFS rows merged into station stops


def select_stops(stops: StopTable, polygon: Any, *, file: str | Path | None = None
                 ) -> ExistingStops:
    """The GTFS stops inside ``polygon`` (lon/lat), with rail stations merged.

    A station is inside when its parent or any of its bays is; it becomes one stop with
    the parent's id, name and position. Every other stop inside is a bus stop.
    """
    lat, lon = stops.lat, stops.lon
    inside = shapely.contains_xy(polygon, lon, lat)
    index = {s: k for k, s in enumerate(stops.stop_id)}
    parent_of = np.array([
        stops.parent_station[k] if stops.parent_station[k] in index
        else (stops.stop_id[k] if stops.location_type[k] == "1" else "")
        for k in range(len(lat))])
    is_station_part = parent_of != ""
    station_ids = sorted(set(parent_of[inside & is_station_part]))
    bus = np.flatnonzero(inside & ~is_station_part)
    ids: list[str] = []
    names: list[str] = []
    lats: list[float] = []
    lons: list[float] = []
    kinds: list[str] = []
    for sid in station_ids:
        k = index[sid]
        ids.append(str(sid))
        names.append(stops.stop_name[k])
        lats.append(float(lat[k]))
        lons.append(float(lon[k]))
        kinds.append("station")
    for k in map(int, bus):
        ids.append(stops.stop_id[k])
        names.append(stops.stop_name[k])
        lats.append(float(lat[k]))
        lons.append(float(lon[k]))
        kinds.append("bus")
    if not ids:
        raise InputError("the zone polygon contains no stops", file=file, field="stop_lat")
    merged = int(np.sum(inside & is_station_part))
    return ExistingStops(tuple(ids), tuple(names), np.asarray(lats), np.asarray(lons),
                         tuple(kinds), merged)


def nearest_distinct(lat: FloatArray, lon: FloatArray,
                     hints: Sequence[tuple[str, float, float]], k: int) -> IntArray:
    """For each of the first ``k`` hints, the nearest point not already taken."""
    chosen: list[int] = []
    for _, hlat, hlon in list(hints)[:k]:
        d = haversine_m(lat, lon, np.full(len(lat), hlat), np.full(len(lat), hlon))
        d[chosen] = np.inf
        chosen.append(int(np.argmin(d)))
    return np.asarray(chosen, dtype=np.int64)


def build_network_zone(
    name: str,
    network: RoadNetwork,
    spec: ZoneSpec,
    existing: ExistingStops,
    params: ZoneParams,
    *,
    meta: dict[str, Any] | None = None,
    network_report: dict[str, Any] | None = None,
    warn_far_stops: bool = False,
) -> Zone:
    """Build a zone on a road network by the recipe in the module docstring.

    Every existing stop farther than ``snap_tolerance_m`` from every road is logged, as a
    warning with ``warn_far_stops`` (an agency's own zone; the study zones' far stations
    are known and logged at info level). With ``network_report`` (an OSM extract's
    :class:`~microtransit.zone.osm.ExtractReport`), the zone's ``meta`` also records
    what cropping and the largest strongly connected part dropped (``network_report``),
    those far stops (``far_stops``) and the edges' speeds (``speed_km``: km of road by
    free-flow km/h).

    Raises
    ------
    InputError
        If the zone has no road inside its polygon or fewer stops than idle stops.
    """
    poly = spec.polygon
    c = poly.centroid
    proj = LocalProjection(float(c.y), float(c.x))
    poly_xy = proj.geometry(poly)
    cropped = crop(network, poly_xy, proj, params.crop_buffer_m)
    net = largest_scc(cropped)
    if net.n_edges == 0:
        raise InputError(f"zone {name!r}: no connected roads near the polygon")
    n_original = net.n_nodes
    snapped = snap_stops(net, existing.lat, existing.lon, params, proj)
    far = _far_stops(name, existing, snapped.snap_m, snapped.access_m, params,
                     level=logging.WARNING if warn_far_stops else logging.INFO)
    big = snapped.network
    # candidate road nodes for new stops: original nodes inside the polygon that touch a
    # road that is not limited access (classes 3..7)
    x, y = proj.xy(big.node_lat[:n_original], big.node_lon[:n_original])
    inside = shapely.contains_xy(poly_xy, x, y)
    ok_road = np.zeros(n_original, dtype=bool)
    usable = (big.road_class >= 3) | (big.road_class == ACCESS_CLASS)
    for ends in (big.tail, big.head):
        sel = usable & (ends < n_original)
        ok_road[ends[sel]] = True
    cand = np.flatnonzero(inside & ok_road)
    n_existing = len(existing.stop_id)
    n_new = max(spec.target_total - n_existing, 0)
    if n_existing > spec.target_total:
        log.warning("zone %s: %d existing stops exceed the target total %d; all kept",
                    name, n_existing, spec.target_total)
    sx, sy = proj.xy(big.node_lat[snapped.stop_node], big.node_lon[snapped.stop_node])
    pick = farthest_point_stops(x[cand], y[cand], sx, sy, n_new)
    if len(pick) < n_new:
        raise InputError(f"zone {name!r}: only {len(pick)} road nodes available for "
                         f"{n_new} new stops")
    new_nodes = cand[pick]
    stop_node = np.concatenate([snapped.stop_node, new_nodes]).astype(np.int64)
    kinds = existing.kind + ("new",) * len(new_nodes)
    ids = existing.stop_id + tuple(f"new-{k + 1:03d}" for k in range(len(new_nodes)))
    names = existing.stop_name + tuple(f"New stop {k + 1}" for k in range(len(new_nodes)))
    access_m = np.concatenate([snapped.access_m, np.zeros(len(new_nodes))])
    stop_lat = big.node_lat[stop_node]
    stop_lon = big.node_lon[stop_node]
    if spec.target_idle > len(stop_node):
        raise InputError(f"zone {name!r}: more idle stops than stops")
    hints = spec.idle_hints or tuple(("", float(stop_lat[0]), float(stop_lon[0]))
                                     for _ in range(spec.target_idle))
    idle = nearest_distinct(stop_lat, stop_lon, hints, spec.target_idle)
    graph = RoadGraph.from_edges(big.node_lat, big.node_lon, big.tail, big.head,
                                 big.length_m, big.speed_mps(params))
    # edge classes aligned with the graph's (deduplicated) edges, for maps and stats
    key_in = big.tail * big.n_nodes + big.head
    key_out = graph.tail * graph.n_nodes + graph.head
    order = np.argsort(key_in, kind="stable")
    pos = np.searchsorted(key_in[order], key_out)
    edge_class = big.road_class[order[pos]].astype(np.int64)
    info: dict[str, Any] = {
        "source": "road network",
        "target_total_stops": spec.target_total,
        "target_existing_stops": spec.target_existing,
        "existing_stops": n_existing,
        "merged_station_rows": existing.merged_bays,
        "new_stops": len(new_nodes),
        "idle_hints": [h[0] for h in hints],
        # a zone may have no existing stops (an agency's spec without stops.txt)
        "snap_m_median": float(np.median(snapped.snap_m)) if n_existing else 0.0,
        "snap_m_p95": float(np.percentile(snapped.snap_m, 95)) if n_existing else 0.0,
        "access_links": int(np.sum(access_m > 0)),
        "edge_class": edge_class,
        "coverage_gap_m": _coverage_gap(x[inside], y[inside], proj, stop_lat, stop_lon),
        "attribution": "Road data © OpenStreetMap contributors; GDOT / Atlanta Regional "
                       "Commission; stops: MARTA",
        "params": params.to_dict(),
    }
    if network_report is not None:
        info["network_report"] = {**network_report, **_dropped(network, cropped, net)}
        info["far_stops"] = far
        info["speed_km"] = _speed_km(graph)
    info.update(meta or {})
    zone = zone_from_graph(name, graph, stop_node, stop_ids=ids, idle_stops=idle,
                           stop_names=names, stop_kinds=kinds,
                           congestion_a_s=params.congestion_a_s,
                           congestion_b=params.congestion_b, access_m=access_m,
                           polygon=poly, meta=info)
    log.info("zone %s: %d stops (%d existing, %d new), %d nodes", name, zone.n_stops,
             n_existing, len(new_nodes), graph.n_nodes)
    return zone


def _far_stops(name: str, existing: ExistingStops, snap_m: FloatArray, access_m: FloatArray,
               params: ZoneParams, *, level: int) -> list[dict[str, Any]]:
    """The stops beyond the snap tolerance, each warned about once."""
    out = []
    for k in np.flatnonzero(snap_m > params.snap_tolerance_m):
        row = {"stop_id": existing.stop_id[k], "stop_name": existing.stop_name[k],
               "snap_m": round(float(snap_m[k]), 1), "access_m": round(float(access_m[k]), 1)}
        log.log(level, "zone %s: stop %s (%s) is %.0f m from the nearest road (snap tolerance "
                    "%.0f m): joined by an access link of %.0f m", name, row["stop_id"],
                    row["stop_name"], row["snap_m"], params.snap_tolerance_m, row["access_m"])
        out.append(row)
    return out


def _dropped(full: RoadNetwork, cropped: RoadNetwork, kept: RoadNetwork) -> dict[str, Any]:
    """Edges and km dropped by the crop to the service area and by the largest strongly
    connected part (counted on directed edges)."""
    def km(net: RoadNetwork) -> float:
        return float(net.length_m.sum() / 1000.0)

    return {"edges_read": full.n_edges,
            "edges_beyond_service_area": full.n_edges - cropped.n_edges,
            "km_beyond_service_area": round(km(full) - km(cropped), 3),
            "edges_not_strongly_connected": cropped.n_edges - kept.n_edges,
            "km_not_strongly_connected": round(km(cropped) - km(kept), 3),
            "nodes_not_strongly_connected": cropped.n_nodes - kept.n_nodes,
            "edges_kept": kept.n_edges}


def _speed_km(graph: RoadGraph) -> dict[str, float]:
    """Km of directed road by free-flow speed (km/h, rounded to 0.1)."""
    moving = graph.time_s > 0  # a stop split at a road node leaves zero-length pieces
    length = graph.length_m[moving]
    kmh = np.round(length / graph.time_s[moving] * 3.6, 1)
    out: dict[str, float] = {}
    for v in np.unique(kmh):
        out[f"{v:g}"] = round(float(length[kmh == v].sum() / 1000.0), 3)
    return out


def _coverage_gap(x: FloatArray, y: FloatArray, proj: LocalProjection, lat: FloatArray,
                  lon: FloatArray) -> float:
    """Largest straight-line distance from a road node in the polygon to its nearest stop."""
    if len(x) == 0:
        return 0.0
    sx, sy = proj.xy(lat, lon)
    tree = shapely.STRtree(shapely.points(sx, sy))
    _, d = tree.query_nearest(shapely.points(x, y), return_distance=True, all_matches=False)
    return float(np.max(d))


def k_center(times: FloatArray, k: int) -> IntArray:
    """``k`` stops by the farthest-point rule on travel times, from the 1-centre.

    The first is the stop with the smallest worst time to (and from) every stop; each
    next one is the stop farthest by time from the chosen ones.
    """
    sym = np.maximum(times, times.T)
    first = int(np.argmin(sym.max(axis=1)))
    chosen = [first]
    gap = sym[first].copy()
    while len(chosen) < min(k, len(times)):
        c = int(np.argmax(gap))
        chosen.append(c)
        gap = np.minimum(gap, sym[c])
    return np.asarray(chosen, dtype=np.int64)


def build_matrix_zone(name: str, data: MatrixInput, params: ZoneParams, *,
                      stop_names: Sequence[str] | None = None,
                      meta: dict[str, Any] | None = None) -> Zone:
    """A zone from a stop-to-stop matrix (no road graph); idle stops by :func:`k_center`.

    The matrix is taken as free-flow times scaled by ``matrix_congestion_a_s`` and
    ``matrix_congestion_b`` (defaults 0 and 1: as given).
    """
    if not np.all(data.time_s[~np.eye(len(data.node_id), dtype=bool)] > 0):
        bad = np.argwhere((data.time_s <= 0) & ~np.eye(len(data.node_id), dtype=bool))[0]
        raise InputError(f"zero travel time between distinct stops {data.node_id[bad[0]]} "
                         f"and {data.node_id[bad[1]]}")
    idle = k_center(data.time_s, params.matrix_idle_stops)
    info: dict[str, Any] = {"source": "stop-to-stop matrix", "params": params.to_dict()}
    info.update(meta or {})
    return zone_from_matrix(name, data.time_s, data.dist_m, stop_lat=data.lat,
                            stop_lon=data.lon, stop_ids=data.node_id, idle_stops=idle,
                            stop_names=stop_names, stop_kinds=("new",) * len(data.node_id),
                            congestion_a_s=params.matrix_congestion_a_s,
                            congestion_b=params.matrix_congestion_b, meta=info)


def zone_counts(zone: Zone) -> dict[str, Any]:
    """:meth:`Zone.summary` plus what ``zone show`` adds: street km counted once, idle names."""
    out = zone.summary()
    out["idle_stop_names"] = [zone.stop_name[int(i)] for i in zone.idle_stops]
    g = zone.graph
    if g is not None:
        lo = np.minimum(g.tail, g.head)
        hi = np.maximum(g.tail, g.head)
        key = lo * g.n_nodes + hi
        order = np.lexsort((g.length_m, key))
        first = np.ones(len(order), dtype=bool)
        first[1:] = key[order][1:] != key[order][:-1]
        out["street_km"] = float(g.length_m[order[first]].sum() / 1000.0)
    return out
