"""Assemble a :class:`Zone` from a road graph with stops on its nodes, or from matrices."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from microtransit._types import FloatArray, IntArray
from microtransit.zone.model import Zone
from microtransit.zone.network import RoadGraph, stop_tables


def zone_from_graph(
    name: str,
    graph: RoadGraph,
    stop_nodes: IntArray,
    *,
    stop_ids: Sequence[str],
    idle_stops: IntArray,
    stop_names: Sequence[str] | None = None,
    stop_kinds: Sequence[str] | None = None,
    congestion_a_s: float = 0.0,
    congestion_b: float = 1.0,
    access_m: FloatArray | None = None,
    polygon: Any = None,
    meta: dict[str, Any] | None = None,
) -> Zone:
    """Run the stop-centred Dijkstras and build the zone.

    Every stop must sit on its own node of ``graph`` (snap and split edges before).
    """
    stop_nodes = np.asarray(stop_nodes, dtype=np.int64)
    if len(np.unique(stop_nodes)) != len(stop_nodes):
        raise ValueError("two stops share a road node; split edges so each stop has its own")
    tables = stop_tables(graph, stop_nodes)
    ff = tables.ff_to_stop[:, stop_nodes].T.copy()  # ff[i, j]: from stop i to stop j
    dist = tables.dist_to_stop[:, stop_nodes].T.copy()
    np.fill_diagonal(ff, 0.0)
    np.fill_diagonal(dist, 0.0)
    n = len(stop_nodes)
    return Zone(
        name=name,
        stop_id=tuple(stop_ids),
        stop_name=tuple(stop_names) if stop_names is not None else tuple(stop_ids),
        stop_lat=graph.node_lat[stop_nodes],
        stop_lon=graph.node_lon[stop_nodes],
        stop_kind=tuple(stop_kinds) if stop_kinds is not None else ("new",) * n,
        idle_stops=np.asarray(idle_stops, dtype=np.int64),
        ff_s=ff,
        dist_m=dist,
        congestion_a_s=congestion_a_s,
        congestion_b=congestion_b,
        graph=graph,
        tables=tables,
        stop_node=stop_nodes,
        access_m=access_m,
        polygon=polygon,
        meta=meta or {},
    )


def zone_from_matrix(
    name: str,
    ff_s: FloatArray,
    dist_m: FloatArray,
    *,
    stop_lat: FloatArray,
    stop_lon: FloatArray,
    stop_ids: Sequence[str],
    idle_stops: IntArray,
    stop_names: Sequence[str] | None = None,
    stop_kinds: Sequence[str] | None = None,
    congestion_a_s: float = 0.0,
    congestion_b: float = 1.0,
    meta: dict[str, Any] | None = None,
) -> Zone:
    """A zone given only by stop-to-stop matrices (no road graph), as the NYC data is."""
    n = len(stop_ids)
    return Zone(
        name=name,
        stop_id=tuple(stop_ids),
        stop_name=tuple(stop_names) if stop_names is not None else tuple(stop_ids),
        stop_lat=np.asarray(stop_lat, dtype=np.float64),
        stop_lon=np.asarray(stop_lon, dtype=np.float64),
        stop_kind=tuple(stop_kinds) if stop_kinds is not None else ("new",) * n,
        idle_stops=np.asarray(idle_stops, dtype=np.int64),
        ff_s=np.asarray(ff_s, dtype=np.float64),
        dist_m=np.asarray(dist_m, dtype=np.float64),
        congestion_a_s=congestion_a_s,
        congestion_b=congestion_b,
        meta=meta or {},
    )


def grid_zone(
    rows: int = 4,
    cols: int = 4,
    *,
    spacing_m: float = 400.0,
    speed_mps: float = 10.0,
    idle_stops: Sequence[int] = (0,),
    name: str = "grid",
    origin: tuple[float, float] = (33.70, -84.30),
) -> Zone:
    """A small two-way street grid with a stop at every intersection, for tests and examples.

    Stop ``r * cols + c`` sits at row ``r``, column ``c``; every edge is ``spacing_m`` long
    and takes ``spacing_m / speed_mps`` seconds, so travel times are Manhattan distances.
    """
    lat0, lon0 = origin
    dlat = spacing_m / 111_195.0
    dlon = spacing_m / (111_195.0 * np.cos(np.radians(lat0)))
    r, c = np.divmod(np.arange(rows * cols), cols)
    lat, lon = lat0 + r * dlat, lon0 + c * dlon
    tails, heads = [], []
    for u in range(rows * cols):
        ur, uc = divmod(u, cols)
        for vr, vc in ((ur + 1, uc), (ur, uc + 1)):
            if vr < rows and vc < cols:
                v = vr * cols + vc
                tails += [u, v]
                heads += [v, u]
    n_e = len(tails)
    graph = RoadGraph.from_edges(lat, lon, np.array(tails), np.array(heads),
                                 np.full(n_e, spacing_m), np.full(n_e, speed_mps))
    ids = [f"s{k}" for k in range(rows * cols)]
    return zone_from_graph(name, graph, np.arange(rows * cols), stop_ids=ids,
                           idle_stops=np.asarray(idle_stops))
