"""Readers for the raw zone inputs: road networks, stops, zone polygons, NYC matrices.

Every reader validates what it reads and raises :class:`~microtransit.errors.InputError`
naming the file, the 1-based data row (or GeoJSON feature) and the field at fault.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from microtransit._types import FloatArray, IntArray
from microtransit.errors import InputError
from microtransit.zone.params import LOCAL_CLASS, ZoneParams

log = logging.getLogger("microtransit")



# --------------------------------------------------------------------------------------
# Data types
@dataclass(frozen=True, eq=False)
class RoadNetwork:
    """A directed road network of straight segments with a road class per edge.

    ``road_class`` is the GDOT ``F_SYSTEM`` code 1..7 (7 = local), 0 for access links.
    A two-way road is two edges. Parallel edges were reduced to the shortest.
    ``speed_kmh`` is an edge's own free-flow speed (an OSM ``maxspeed``), NaN or None
    where the class's ``[params]`` speed applies.
    """

    node_lat: FloatArray
    node_lon: FloatArray
    tail: IntArray
    head: IntArray
    length_m: FloatArray
    road_class: NDArray[np.int8]
    speed_kmh: FloatArray | None = None

    def speeds_kmh(self) -> FloatArray:
        """Every edge's own speed, NaN where the class default applies."""
        if self.speed_kmh is None:
            return np.full(self.n_edges, np.nan)
        return np.asarray(self.speed_kmh, dtype=np.float64)

    def speed_mps(self, params: ZoneParams) -> FloatArray:
        """Free-flow speed of every edge in m/s: its own, else its class's."""
        own = self.speeds_kmh() / 3.6
        by_class = params.speed_mps(self.road_class)
        return np.asarray(np.where(np.isnan(own), by_class, own), dtype=np.float64)

    @property
    def n_nodes(self) -> int:
        """Number of road nodes."""
        return len(self.node_lat)

    @property
    def n_edges(self) -> int:
        """Number of directed edges."""
        return len(self.tail)


@dataclass(frozen=True, eq=False)
class ClassLines:
    """Functional-class polylines (GDOT): ``coords[k]`` is an (m, 2) array of lon, lat."""

    coords: list[FloatArray]
    f_system: IntArray


@dataclass(frozen=True)
class ZoneSpec:
    """A zone polygon with its targets, read from the zones GeoJSON."""

    zone: str
    name: str
    polygon: Any  # shapely Polygon in lon/lat
    target_total: int
    target_existing: int | None
    target_idle: int
    idle_hints: tuple[tuple[str, float, float], ...]  # (name, lat, lon)
    properties: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class StopTable:
    """Transit stops as read from GTFS ``stops.txt``."""

    stop_id: tuple[str, ...]
    stop_name: tuple[str, ...]
    lat: FloatArray
    lon: FloatArray
    location_type: tuple[str, ...]
    parent_station: tuple[str, ...]  # "" when none


# --------------------------------------------------------------------------------------
# CSV helpers
def read_csv_checked(path: Path, columns: Sequence[str], *, numeric: Sequence[str] = (),
                     dtype: Any = str) -> pd.DataFrame:
    """Read a CSV, requiring ``columns`` and parsing ``numeric`` ones as float64."""
    path = Path(path)
    if not path.is_file():
        raise InputError("file not found", file=path)
    try:
        df = pd.read_csv(path, dtype=dtype, keep_default_na=False, skipinitialspace=True)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot parse CSV: {str(exc).strip()}", file=path) from None
    df.columns = [str(c).strip() for c in df.columns]
    for col in columns:
        if col not in df.columns:
            raise InputError("missing column", file=path, field=col)
    for col in numeric:
        values = pd.to_numeric(df[col].astype(str).str.strip(), errors="coerce")
        bad = np.flatnonzero(~np.isfinite(values.to_numpy(dtype=np.float64)))
        if len(bad):
            raise InputError(f"not a number: {df[col].iloc[bad[0]]!r}", file=path,
                             row=int(bad[0]) + 1, field=col)
        df[col] = values.astype(np.float64)
    return df


def _check_lat_lon(df: pd.DataFrame, path: Path, lat: str, lon: str) -> None:
    for col, lim in ((lat, 90.0), (lon, 180.0)):
        bad = np.flatnonzero(np.abs(df[col].to_numpy()) > lim)
        if len(bad):
            raise InputError(f"coordinate out of range: {df[col].iloc[bad[0]]}", file=path,
                             row=int(bad[0]) + 1, field=col)


def _dedupe_shortest(tail: IntArray, head: IntArray, length: FloatArray,
                     cls: NDArray[np.int8]) -> tuple[IntArray, IntArray, FloatArray,
                                                     NDArray[np.int8]]:
    """Drop self-loops and keep the shortest of parallel edges."""
    keep = tail != head
    tail, head, length, cls = tail[keep], head[keep], length[keep], cls[keep]
    key = tail * (max(int(tail.max(initial=0)), int(head.max(initial=0))) + 1) + head
    order = np.lexsort((length, key))
    ks = key[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = ks[1:] != ks[:-1]
    sel = np.sort(order[first])
    return tail[sel], head[sel], length[sel], cls[sel]


# --------------------------------------------------------------------------------------
# Road networks
def read_osm_csv(nodes_path: str | Path, edges_path: str | Path) -> RoadNetwork:
    """Read an OSMnx-style node/edge CSV pair (``osmid, y, x`` and ``u, v, length``).

    Every edge is a straight segment of the given length and local class; an edge whose
    reverse is absent is one-way. Parallel edges keep the shortest.
    """
    nodes_path, edges_path = Path(nodes_path), Path(edges_path)
    nodes = read_csv_checked(nodes_path, ("osmid", "y", "x"), numeric=("y", "x"))
    _check_lat_lon(nodes, nodes_path, "y", "x")
    ids = nodes["osmid"].astype(str).str.strip().to_numpy()
    uniq, counts = np.unique(ids, return_counts=True)
    if np.any(counts > 1):
        dup = uniq[counts > 1][0]
        rows = np.flatnonzero(ids == dup)
        raise InputError(f"duplicate node id {dup}", file=nodes_path, row=int(rows[1]) + 1,
                         field="osmid")
    index = pd.Series(np.arange(len(ids)), index=ids)
    edges = read_csv_checked(edges_path, ("u", "v", "length"), numeric=("length",))
    tails: list[IntArray] = []
    heads: list[IntArray] = []
    for col, out in (("u", tails), ("v", heads)):
        keys = edges[col].astype(str).str.strip()
        pos = index.reindex(keys.to_numpy()).to_numpy()
        bad = np.flatnonzero(pd.isna(pos))
        if len(bad):
            raise InputError(f"unknown node {keys.iloc[bad[0]]!r}", file=edges_path,
                             row=int(bad[0]) + 1, field=col)
        out.append(pos.astype(np.int64))
    length = edges["length"].to_numpy(dtype=np.float64)
    bad = np.flatnonzero(length < 0)
    if len(bad):
        raise InputError("negative length", file=edges_path, row=int(bad[0]) + 1, field="length")
    tail, head, length, cls = _dedupe_shortest(
        tails[0], heads[0], length, np.full(len(length), LOCAL_CLASS, dtype=np.int8))
    log.info("read %d nodes, %d edges from %s", len(ids), len(tail), edges_path.name)
    return RoadNetwork(nodes["y"].to_numpy(np.float64), nodes["x"].to_numpy(np.float64),
                       tail, head, length, cls)


def _read_json(path: Path) -> Any:
    if not path.is_file():
        raise InputError("file not found", file=path)
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"invalid JSON: {exc}", file=path) from None


def _features(path: Path) -> list[dict[str, Any]]:
    data = _read_json(path)
    feats = data.get("features") if isinstance(data, dict) else None
    if not isinstance(feats, list):
        raise InputError("not a GeoJSON FeatureCollection", file=path, field="features")
    return feats


def read_gdot_lines(paths: Sequence[str | Path]) -> ClassLines:
    """Read GDOT functional-class GeoJSON LineStrings (lon, lat[, m]) and ``F_SYSTEM``.

    ``F_SYSTEM`` 0 or 7 (and any code outside 1..7) is read as local (7).
    MultiLineStrings contribute each part as a line.
    """
    coords: list[FloatArray] = []
    fsys: list[int] = []
    for p in paths:
        path = Path(p)
        for k, feat in enumerate(_features(path), start=1):
            props = feat.get("properties") or {}
            geom = feat.get("geometry") or {}
            if "F_SYSTEM" not in props:
                raise InputError("missing property", file=path, row=k, field="F_SYSTEM")
            try:
                f = int(props["F_SYSTEM"])
            except (TypeError, ValueError):
                raise InputError(f"not an integer: {props['F_SYSTEM']!r}", file=path, row=k,
                                 field="F_SYSTEM") from None
            f = f if 1 <= f <= 7 else LOCAL_CLASS
            gtype = geom.get("type")
            parts = ([geom.get("coordinates")] if gtype == "LineString" else
                     geom.get("coordinates") if gtype == "MultiLineString" else None)
            if not isinstance(parts, list):
                raise InputError(f"expected a LineString, got {gtype!r}", file=path, row=k,
                                 field="geometry")
            for part in parts:
                try:
                    arr = np.asarray([c[:2] for c in part], dtype=np.float64)
                except (TypeError, ValueError, IndexError):
                    raise InputError("malformed coordinates", file=path, row=k,
                                     field="geometry") from None
                if arr.ndim != 2 or len(arr) < 2 or not np.all(np.isfinite(arr)) \
                        or np.any(np.abs(arr[:, 1]) > 90) or np.any(np.abs(arr[:, 0]) > 180):
                    raise InputError("a line needs two or more valid lon/lat points", file=path,
                                     row=k, field="geometry")
                coords.append(arr)
                fsys.append(f)
    return ClassLines(coords, np.asarray(fsys, dtype=np.int64))


# --------------------------------------------------------------------------------------
# Stops and zones
def read_gtfs_stops(path: str | Path) -> StopTable:
    """Read GTFS ``stops.txt`` (``stop_id, stop_name, stop_lat, stop_lon`` required)."""
    path = Path(path)
    df = read_csv_checked(path, ("stop_id", "stop_name", "stop_lat", "stop_lon"),
                          numeric=("stop_lat", "stop_lon"))
    _check_lat_lon(df, path, "stop_lat", "stop_lon")
    ids = df["stop_id"].astype(str).str.strip()
    empty = np.flatnonzero(ids.to_numpy() == "")
    if len(empty):
        raise InputError("empty stop id", file=path, row=int(empty[0]) + 1, field="stop_id")
    dup = ids.duplicated().to_numpy()
    if dup.any():
        k = int(np.flatnonzero(dup)[0])
        raise InputError(f"duplicate stop id {ids.iloc[k]}", file=path, row=k + 1,
                         field="stop_id")
    n = len(df)
    loc = df["location_type"].astype(str).str.strip() if "location_type" in df else \
        pd.Series([""] * n)
    parent = df["parent_station"].astype(str).str.strip() if "parent_station" in df else \
        pd.Series([""] * n)
    return StopTable(tuple(ids), tuple(df["stop_name"].astype(str).str.strip()),
                     df["stop_lat"].to_numpy(np.float64), df["stop_lon"].to_numpy(np.float64),
                     tuple(loc), tuple(parent))


def read_zone_spec(path: str | Path, zone: str) -> ZoneSpec:
    """The feature of the zones GeoJSON whose ``zone`` property is ``zone``."""
    from shapely.geometry import shape

    path = Path(path)
    for k, feat in enumerate(_features(path), start=1):
        props = feat.get("properties") or {}
        if props.get("zone") != zone:
            continue
        try:
            poly = shape(feat.get("geometry"))
        except Exception:
            raise InputError("invalid geometry", file=path, row=k, field="geometry") from None
        if poly.geom_type not in ("Polygon", "MultiPolygon") or poly.is_empty \
                or not poly.is_valid:
            raise InputError("the zone must be a valid polygon", file=path, row=k,
                             field="geometry")

        def integer(name: str, default: int | None = None, *, _k: int = k,
                    _p: dict[str, Any] = props) -> int | None:
            if name not in _p:
                if default is None:
                    raise InputError("missing property", file=path, row=_k, field=name)
                return default
            v = _p[name]
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise InputError(f"not a non-negative integer: {v!r}", file=path, row=_k,
                                 field=name)
            return v

        hints_raw = props.get("idle_stop_hints", [])
        if not isinstance(hints_raw, list):
            raise InputError("must be a list", file=path, row=k, field="idle_stop_hints")
        hints = []
        for h in hints_raw:
            try:
                hints.append((str(h.get("name", "")), float(h["lat"]), float(h["lon"])))
            except (AttributeError, KeyError, TypeError, ValueError):
                raise InputError("each hint needs numeric lat and lon", file=path, row=k,
                                 field="idle_stop_hints") from None
        total = integer("target_total_stops")
        assert total is not None
        n_idle = integer("target_idle_stops", len(hints) or 1)
        assert n_idle is not None
        if n_idle < 1:
            raise InputError("a zone needs at least one idle stop", file=path, row=k,
                             field="target_idle_stops")
        existing = props.get("target_existing_marta_stops")
        return ZoneSpec(zone, str(props.get("name", zone)), poly, total,
                        int(existing) if isinstance(existing, int) else None, n_idle,
                        tuple(hints), dict(props))
    raise InputError(f"no feature with zone = {zone!r}", file=path, field="zone")


@dataclass(frozen=True)
class MatrixInput:
    """A stop-to-stop matrix zone (NYC): stop nodes with coordinates and the matrices."""

    node_id: tuple[str, ...]
    lat: FloatArray
    lon: FloatArray
    time_s: FloatArray
    dist_m: FloatArray


def read_stop_matrix(stop_nodes_path: str | Path, times_path: str | Path,
                     dists_path: str | Path) -> MatrixInput:
    """Read ``stop_nodes.csv`` (``osm_node, lat, lon``) and the two tab-separated
    ``from to value`` files; every ordered pair of distinct stop nodes must be present."""
    stop_nodes_path = Path(stop_nodes_path)
    df = read_csv_checked(stop_nodes_path, ("osm_node", "lat", "lon"), numeric=("lat", "lon"))
    _check_lat_lon(df, stop_nodes_path, "lat", "lon")
    ids = df["osm_node"].astype(str).str.strip()
    dup = ids.duplicated().to_numpy()
    if dup.any():
        k = int(np.flatnonzero(dup)[0])
        raise InputError(f"duplicate node {ids.iloc[k]}", file=stop_nodes_path, row=k + 1,
                         field="osm_node")
    index = {s: k for k, s in enumerate(ids)}
    n = len(ids)
    mats = []
    for p in (Path(times_path), Path(dists_path)):
        mats.append(_read_pair_file(p, index, n))
    return MatrixInput(tuple(ids), df["lat"].to_numpy(np.float64),
                       df["lon"].to_numpy(np.float64), mats[0], mats[1])


def _read_pair_file(path: Path, index: dict[str, int], n: int) -> FloatArray:
    if not path.is_file():
        raise InputError("file not found", file=path)
    mat = np.full((n, n), np.nan)
    with open(path, encoding="utf-8") as fh:
        for k, line in enumerate(fh, start=1):
            if not line.strip():
                continue
            parts = line.split()
            if len(parts) != 3:
                raise InputError("expected 'from to value'", file=path, row=k)
            a, b, v = parts
            for name, node in (("from", a), ("to", b)):
                if node not in index:
                    raise InputError(f"unknown stop node {node}", file=path, row=k, field=name)
            try:
                val = float(v)
            except ValueError:
                raise InputError(f"not a number: {v!r}", file=path, row=k,
                                 field="value") from None
            if not np.isfinite(val) or val < 0:
                raise InputError(f"must be a non-negative number: {v}", file=path, row=k,
                                 field="value")
            mat[index[a], index[b]] = val
    np.fill_diagonal(mat, 0.0)
    missing = np.argwhere(np.isnan(mat))
    if len(missing):
        ids = list(index)
        i, j = missing[0]
        raise InputError(f"{len(missing)} stop pairs missing, e.g. {ids[i]} -> {ids[j]}",
                         file=path)
    return mat
