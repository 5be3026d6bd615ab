"""Shortest paths against networkx, and positions along legs."""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np
import pytest
import shapely

from microtransit.zone import RoadGraph, grid_zone, zone_from_graph
from microtransit.zone.network import stop_tables


def random_graph(seed: int, n: int = 25, extra: int = 60) -> tuple[RoadGraph, nx.DiGraph]:
    """A random strongly connected digraph (a Hamiltonian cycle plus random edges,
    with some parallel edges) and the networkx graph of its fastest edges."""
    rng = np.random.default_rng(seed)
    lat = 33.7 + rng.random(n) * 0.02
    lon = -84.3 + rng.random(n) * 0.02
    perm = rng.permutation(n)
    tail = list(perm)
    head = list(np.roll(perm, -1))
    tail += list(rng.integers(0, n, extra))
    head += list(rng.integers(0, n, extra))
    tail += tail[:10]  # parallel copies with other lengths and speeds
    head += head[:10]
    m = len(tail)
    length = rng.uniform(50, 500, m)
    speed = rng.uniform(5, 20, m)
    g = RoadGraph.from_edges(lat, lon, np.array(tail), np.array(head), length, speed)
    ref = nx.DiGraph()
    ref.add_nodes_from(range(n))
    for u, v, ln, sp in zip(tail, head, length, speed, strict=True):
        if u == v:
            continue
        t = ln / sp
        if not ref.has_edge(u, v) or t < ref[u][v]["t"]:
            ref.add_edge(int(u), int(v), t=t, m=ln)
    return g, ref


@pytest.mark.parametrize("seed", range(6))
def test_times_and_distances_equal_networkx(seed: int) -> None:
    g, ref = random_graph(seed)
    stops = np.random.default_rng(100 + seed).choice(g.n_nodes, 6, replace=False)
    tables = stop_tables(g, stops)
    for k, s in enumerate(stops):
        lengths, paths = nx.single_source_dijkstra(ref.reverse(copy=True), int(s), weight="t")
        for u in range(g.n_nodes):
            assert tables.ff_to_stop[k, u] == pytest.approx(lengths[u], rel=1e-9, abs=1e-9)
            path = paths[u][::-1]  # u -> ... -> s in the forward graph
            metres = sum(ref[a][b]["m"] for a, b in itertools.pairwise(path))
            assert tables.dist_to_stop[k, u] == pytest.approx(metres, rel=1e-9, abs=1e-9)
    zone = zone_from_graph("r", g, stops, stop_ids=[f"s{k}" for k in range(6)],
                           idle_stops=np.array([0]))
    for i, a in enumerate(stops):
        for j, b in enumerate(stops):
            want = nx.shortest_path_length(ref, int(a), int(b), weight="t")
            assert zone.ff_s[i, j] == pytest.approx(want, rel=1e-9, abs=1e-9)
            # the leg's polyline follows graph edges and takes the leg's time
            leg = zone.leg(i, j)
            assert leg.duration_s == pytest.approx(zone.time_s[i, j])
            if i != j:
                ff = sum(ref[u][v]["t"] for u, v in zip(leg.nodes, leg.nodes[1:], strict=False))
                assert ff == pytest.approx(want, rel=1e-9)


def _on_polyline(lat: float, lon: float, leg_lat: np.ndarray, leg_lon: np.ndarray) -> float:
    line = shapely.LineString(np.column_stack([leg_lon, leg_lat]))
    return float(line.distance(shapely.Point(lon, lat)))


@pytest.mark.parametrize("seed", range(3))
def test_positions_at_start_middle_end_lie_on_the_polyline(seed: int) -> None:
    g, _ = random_graph(seed)
    stops = np.arange(5)
    zone = zone_from_graph("r", g, stops, stop_ids=list("abcde"), idle_stops=np.array([0]),
                           congestion_a_s=5.0, congestion_b=1.3)
    for i, j in [(0, 1), (2, 4), (3, 0)]:
        leg = zone.leg(i, j)
        assert len(leg.lat) >= 2
        start, end = leg.position(0.0), leg.position(leg.duration_s)
        assert (start.lat, start.lon) == (leg.lat[0], leg.lon[0])
        assert (end.lat, end.lon) == (leg.lat[-1], leg.lon[-1])
        assert end.at_end
        assert end.dist_done_m == pytest.approx(leg.distance_m)
        for frac in (0.25, 0.5, 0.77):
            pos = leg.position(frac * leg.duration_s)
            assert _on_polyline(pos.lat, pos.lon, leg.lat, leg.lon) < 1e-9
            assert 0 < pos.dist_done_m < leg.distance_m
            # from a mid-leg position, carrying on costs the rest of the leg
            assert zone.times_from(pos)[j] <= pos.remaining_s + 1e-9


def test_grid_leg_middle_is_halfway_along() -> None:
    zone = grid_zone(3, 3, spacing_m=400, speed_mps=10)
    leg = zone.leg(0, 2)  # two 400 m blocks east
    mid = leg.position(leg.duration_s / 2)
    assert mid.dist_done_m == pytest.approx(400.0)
    assert mid.lat == pytest.approx(zone.stop_lat[1])
    assert mid.lon == pytest.approx(zone.stop_lon[1])
