"""Road graphs as sparse matrices and the stop-centred shortest-path tables built on them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from microtransit._types import FloatArray, IntArray


@dataclass(frozen=True, eq=False)
class RoadGraph:
    """A directed road graph: node coordinates and one edge per ordered node pair.

    ``time_s`` is the free-flow traversal time of each edge and ``length_m`` its length.
    Parallel edges were reduced to the fastest one when the graph was built.
    """

    node_lat: FloatArray
    node_lon: FloatArray
    tail: IntArray
    head: IntArray
    length_m: FloatArray
    time_s: FloatArray

    @classmethod
    def from_edges(
        cls,
        node_lat: FloatArray,
        node_lon: FloatArray,
        tail: IntArray,
        head: IntArray,
        length_m: FloatArray,
        speed_mps: FloatArray,
    ) -> RoadGraph:
        """Build from edge arrays, dropping self-loops and keeping the fastest parallel edge."""
        tail = np.asarray(tail, dtype=np.int64)
        head = np.asarray(head, dtype=np.int64)
        length_m = np.asarray(length_m, dtype=np.float64)
        time_s = length_m / np.asarray(speed_mps, dtype=np.float64)
        keep = tail != head
        tail, head, length_m, time_s = tail[keep], head[keep], length_m[keep], time_s[keep]
        n = len(node_lat)
        key = tail * n + head
        order = np.lexsort((length_m, time_s, key))  # by key, then fastest, then shortest
        key_sorted = key[order]
        first = np.ones(len(order), dtype=bool)
        first[1:] = key_sorted[1:] != key_sorted[:-1]
        sel = order[first]
        return cls(
            node_lat=np.asarray(node_lat, dtype=np.float64),
            node_lon=np.asarray(node_lon, dtype=np.float64),
            tail=tail[sel],
            head=head[sel],
            length_m=length_m[sel],
            time_s=time_s[sel],
        )

    @property
    def n_nodes(self) -> int:
        """Number of road nodes."""
        return len(self.node_lat)

    @property
    def n_edges(self) -> int:
        """Number of directed edges."""
        return len(self.tail)

    def matrix(self, weight: str = "time") -> csr_matrix:
        """The graph as a CSR matrix of edge times (or lengths)."""
        data = self.time_s if weight == "time" else self.length_m
        # A zero weight would read as "no edge" in csgraph; keep it tiny but present.
        data = np.maximum(data, 1e-9)
        return csr_matrix((data, (self.tail, self.head)), shape=(self.n_nodes, self.n_nodes))

    def edge_lookup(self, tails: IntArray, heads: IntArray) -> tuple[FloatArray, FloatArray]:
        """Length and time of the edges ``tails[k] -> heads[k]`` (each must exist)."""
        n = self.n_nodes
        keys = self.tail * n + self.head
        order = np.argsort(keys)
        pos = np.searchsorted(keys[order], np.asarray(tails) * n + np.asarray(heads))
        idx = order[np.minimum(pos, len(order) - 1)]
        if not np.all(keys[idx] == np.asarray(tails) * n + np.asarray(heads)):
            raise KeyError("edge_lookup asked for an edge that is not in the graph")
        return self.length_m[idx], self.time_s[idx]

@dataclass(frozen=True, eq=False)
class StopTables:
    """Shortest free-flow paths from every road node to every stop.

    Row ``k`` of each array describes the tree of fastest paths *into* stop ``k``:
    ``ff_to_stop[k, u]`` seconds and ``dist_to_stop[k, u]`` metres from node ``u``, and
    ``next_hop[k, u]`` the node after ``u`` on that path (``-1`` at the stop itself or
    where the stop cannot be reached).
    """

    ff_to_stop: FloatArray
    dist_to_stop: FloatArray
    next_hop: NDArray[np.int32]


def stop_tables(graph: RoadGraph, stop_nodes: IntArray) -> StopTables:
    """Reverse Dijkstra from each stop's node (scipy), with distances along the fastest paths."""
    stop_nodes = np.asarray(stop_nodes, dtype=np.int64)
    reverse = graph.matrix("time").T.tocsr()
    ff, pred = dijkstra(reverse, directed=True, indices=stop_nodes, return_predecessors=True)
    # On the reversed graph the predecessor of u is the next node after u towards the stop.
    next_hop = np.where(pred < 0, -1, pred).astype(np.int32)
    dist = _tree_distances(graph, next_hop)
    dist[~np.isfinite(ff)] = np.inf
    return StopTables(ff_to_stop=ff, dist_to_stop=dist, next_hop=next_hop)


def _tree_distances(graph: RoadGraph, next_hop: NDArray[np.int32]) -> FloatArray:
    """Sum edge lengths up each shortest-path tree by pointer jumping (vectorised)."""
    n_stops, n = next_hop.shape
    rows = np.repeat(np.arange(n_stops), n).reshape(n_stops, n)
    cols = np.tile(np.arange(n), n_stops).reshape(n_stops, n)
    has_parent = next_hop >= 0
    step = np.zeros((n_stops, n))
    lengths, _ = graph.edge_lookup(cols[has_parent], next_hop[has_parent].astype(np.int64))
    step[has_parent] = lengths
    parent = np.where(has_parent, next_hop, cols).astype(np.int64)
    # After j rounds, step[k, u] holds the length of the first 2**j hops from u.
    while True:
        nxt = parent[rows, parent]
        if np.array_equal(nxt, parent):
            break
        step = step + step[rows, parent]
        parent = nxt
    return step


def haversine_m(
    lat1: FloatArray, lon1: FloatArray, lat2: FloatArray, lon2: FloatArray
) -> FloatArray:
    """Great-circle distance in metres (vectorised)."""
    r = 6_371_008.8
    p1, p2 = np.radians(lat1), np.radians(lat2)
    dp = p2 - p1
    dl = np.radians(np.asarray(lon2) - np.asarray(lon1))
    a = np.sin(dp / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dl / 2) ** 2
    return np.asarray(2 * r * np.arcsin(np.sqrt(np.minimum(a, 1.0))))
