"""GDOT noding, snapping with edge splits, road classes and new-stop placement."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from microtransit.zone.io import ClassLines, RoadNetwork
from microtransit.zone.params import ACCESS_CLASS, ZoneParams
from microtransit.zone.roads import (
    LocalProjection,
    classify_edges,
    farthest_point_stops,
    largest_scc,
    node_lines,
    snap_stops,
)

PROJ = LocalProjection(33.75, -84.30)


def _lonlat(x: float, y: float) -> list[float]:
    lat, lon = PROJ.latlon(np.array([x]), np.array([y]))
    return [float(lon[0]), float(lat[0])]


def _components(net: RoadNetwork) -> int:
    m = csr_matrix((np.ones(net.n_edges), (net.tail, net.head)), shape=(net.n_nodes,) * 2)
    return int(connected_components(m, directed=False)[0])


def _lines(*specs: tuple[list[tuple[float, float]], int]) -> ClassLines:
    return ClassLines([np.array([_lonlat(x, y) for x, y in pts]) for pts, _ in specs],
                      np.array([f for _, f in specs]))


def test_crossing_lines_without_a_shared_vertex_do_not_meet() -> None:
    # an X: both lines pass through (0, 0) but neither has a vertex there
    net = node_lines(_lines(([(-100, -100), (100, 100)], 4), ([(-100, 100), (100, -100)], 1)),
                     endpoint_join_m=25, proj=PROJ)
    assert net.n_nodes == 4
    assert _components(net) == 2


def test_lines_sharing_a_vertex_meet() -> None:
    net = node_lines(_lines(([(-100, 0), (0, 0), (100, 0)], 4), ([(0, -100), (0, 0)], 5)),
                     endpoint_join_m=25, proj=PROJ)
    assert net.n_nodes == 4
    assert _components(net) == 1
    assert net.n_edges == 6  # three segments, both directions
    assert net.length_m.sum() == pytest.approx(600.0, rel=1e-3)


def test_a_line_ending_short_of_an_arterial_joins_it_but_a_freeway_end_does_not() -> None:
    tee = _lines(([(-100, 0), (100, 0)], 4), ([(0, -100), (0, -10)], 5))
    net = node_lines(tee, endpoint_join_m=25, proj=PROJ)
    assert _components(net) == 1
    # the through line got a vertex at (0, 0) and the stub a 10 m link to it
    assert net.n_nodes == 5
    assert net.length_m.sum() == pytest.approx(2 * (200 + 90 + 10), rel=1e-3)
    ramp = _lines(([(-100, 0), (100, 0)], 4), ([(0, -100), (0, -10)], 1))
    assert _components(node_lines(ramp, endpoint_join_m=25, proj=PROJ)) == 2
    far = _lines(([(-100, 0), (100, 0)], 4), ([(0, -100), (0, -40)], 5))
    assert _components(node_lines(far, endpoint_join_m=25, proj=PROJ)) == 2


def _two_way_segment(length: float = 100.0, oneway: bool = False) -> RoadNetwork:
    a, b = _lonlat(0, 0), _lonlat(100, 0)
    tail, head = ([0], [1]) if oneway else ([0, 1], [1, 0])
    return RoadNetwork(np.array([a[1], b[1]]), np.array([a[0], b[0]]), np.array(tail),
                       np.array(head), np.full(len(tail), length), np.full(len(tail), 7,
                                                                           dtype=np.int8))


def test_snapping_splits_the_edge_at_the_nearest_point() -> None:
    net = _two_way_segment(length=120.0)  # a curved road: 120 m along a 100 m chord
    lon, lat = zip(_lonlat(30, 5), _lonlat(60, -3), _lonlat(30, 5.1), strict=True)
    sn = snap_stops(net, np.array(lat), np.array(lon), ZoneParams(), PROJ)
    assert len(set(sn.stop_node.tolist())) == 3
    assert np.all(sn.access_m == 0)
    assert sn.snap_m == pytest.approx([5, 3, 5.1], abs=0.01)
    out = sn.network
    # forward chain 0 -> s -> s' -> s60 -> 1 and the reverse; lengths proportional
    assert out.n_edges == 8
    assert out.length_m.sum() == pytest.approx(240.0)
    fwd = {(int(t), int(h)): float(m) for t, h, m in zip(out.tail, out.head, out.length_m,
                                                          strict=True)}
    assert fwd[(0, int(sn.stop_node[0]))] + fwd.get((int(sn.stop_node[0]),
                                                      int(sn.stop_node[2])), 0) \
        + fwd.get((int(sn.stop_node[2]), int(sn.stop_node[1])), 0) == pytest.approx(72.0)
    x, y = PROJ.xy(out.node_lat[sn.stop_node], out.node_lon[sn.stop_node])
    assert y == pytest.approx([0, 0, 0], abs=1e-6)
    assert x == pytest.approx([30, 60, 30], abs=1e-6)


def test_far_stop_gets_an_access_link_and_one_way_edge_stays_one_way() -> None:
    net = _two_way_segment(oneway=True)
    lon, lat = _lonlat(50, 40)
    p = ZoneParams(snap_tolerance_m=25.0, access_circuity=1.5)
    sn = snap_stops(net, np.array([lat]), np.array([lon]), p, PROJ)
    assert sn.access_m[0] == pytest.approx(60.0, rel=1e-6)
    out = sn.network
    assert int(np.sum(out.road_class == ACCESS_CLASS)) == 2
    assert out.n_edges == 4  # 0 -> w -> 1 and the two-way access link
    x, y = PROJ.xy(out.node_lat[sn.stop_node], out.node_lon[sn.stop_node])
    assert (float(x[0]), float(y[0])) == pytest.approx((50, 40), abs=1e-6)


def test_largest_scc_drops_a_dead_end_one_way() -> None:
    net = RoadNetwork(np.zeros(4), np.arange(4) * 1e-3, np.array([0, 1, 1, 2]),
                      np.array([1, 0, 2, 3]), np.ones(4), np.full(4, 7, dtype=np.int8))
    assert largest_scc(net).n_nodes == 2


def test_farthest_point_picks_the_biggest_gap_first() -> None:
    cx = np.array([0.0, 100.0, 200.0, 300.0, 400.0])
    cy = np.zeros(5)
    pick = farthest_point_stops(cx, cy, np.array([0.0]), np.array([0.0]), 2)
    assert pick.tolist() == [4, 2]
    assert farthest_point_stops(cx, cy, cx, cy, 3).tolist() == []  # nothing left uncovered


def test_edges_take_the_class_of_the_gdot_line_they_follow() -> None:
    net = RoadNetwork(*[np.array(v) for v in zip(_lonlat(0, 0)[::-1], _lonlat(100, 0)[::-1],
                                                  _lonlat(0, 100)[::-1], strict=True)],
                      np.array([0, 1, 0]), np.array([1, 0, 2]), np.full(3, 100.0),
                      np.full(3, 7, dtype=np.int8))
    lines = _lines(([(-50, 8), (150, 8)], 3))  # 8 m off the first street, parallel
    out = classify_edges(net, lines, ZoneParams(), PROJ)
    assert out.road_class.tolist() == [3, 3, 7]  # the perpendicular street stays local
