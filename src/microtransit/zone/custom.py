"""An agency's own zone, described by a small TOML spec (docs/zones.md, "Your own zone").

The spec names a polygon (GeoJSON), optionally a GTFS ``stops.txt``, a target stop count,
idle-stop hints, a road network (an OpenStreetMap extract as downloaded, ``.osm.pbf``,
``.osm`` or ``.osm.xml``, read by :mod:`microtransit.zone.osm`; or an OSMnx node/edge CSV
pair) and
optional :class:`~microtransit.zone.params.ZoneParams` overrides. Relative paths resolve
against the spec file's directory. The zone is built by the same recipe as the built-in
road-network zones (:func:`~microtransit.zone.build.build_network_zone`).

Wherever a zone name is accepted, a path ending in ``.toml`` is read as such a spec
(:func:`is_spec_path`). Its cache key covers the spec's content, the size and
modification time of every file it references, and the parameters.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from microtransit.base.toml import read_toml
from microtransit.errors import InputError
from microtransit.zone.build import ExistingStops, build_network_zone, select_stops
from microtransit.zone.io import (
    RoadNetwork,
    ZoneSpec,
    _read_json,
    read_gtfs_stops,
    read_osm_csv,
)
from microtransit.zone.model import Zone
from microtransit.zone.osm import check_suffix, is_osm_file, read_osm_network, read_osm_stops
from microtransit.zone.params import ZoneParams

log = logging.getLogger("microtransit")

SPEC_SUFFIX = ".toml"
BUILTIN_NAMES = ("belvedere", "west-atlanta", "nyc-midtown")  # = catalog.ZONE_NAMES
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
_TOP_FIELDS = ("name", "polygon", "stops", "target_total_stops", "idle_stops", "network",
               "params")
# `osm_xml` is the older name of `osm` (any extract, not only XML); both are accepted
_NETWORK_FIELDS = ("osm", "osm_xml", "nodes_csv", "edges_csv")
_HINT_FIELDS = ("name", "lat", "lon")


def is_spec_path(zone: str | Path) -> bool:
    """Whether ``zone`` (a zone name or path) names a zone spec file: it ends in ``.toml``."""
    return str(zone).lower().endswith(SPEC_SUFFIX)


@dataclass(frozen=True)
class CustomZoneSpec:
    """A validated zone spec; every path is absolute and exists."""

    path: Path
    digest: str  # SHA-256 of the spec file's bytes
    name: str
    polygon: Path
    stops: Path | None
    target_total: int
    idle_hints: tuple[tuple[str, float, float], ...]  # (name, lat, lon)
    osm: Path | None  # an OSM extract ([network] osm, or its older name osm_xml)
    nodes_csv: Path | None
    edges_csv: Path | None
    params: dict[str, Any]  # the [params] overrides

    @property
    def files(self) -> list[Path]:
        """The files the spec references (for the cache key)."""
        files = [self.polygon, self.stops, self.osm, self.nodes_csv, self.edges_csv]
        return [f for f in files if f is not None]

    def zone_params(self, params: ZoneParams | None = None) -> ZoneParams:
        """The parameters the zone is built with.

        Defaults, then the spec's ``[params]``, then every field of ``params`` that differs
        from its default (an explicit ``--params`` file or argument wins over the spec).
        """
        default = ZoneParams().to_dict()
        explicit = {} if params is None else {
            k: v for k, v in params.to_dict().items() if v != default[k]}
        return ZoneParams(**{**default, **self.params, **explicit})


def read_custom_spec(path: str | Path) -> CustomZoneSpec:
    """Read and validate a zone spec TOML file.

    Raises
    ------
    InputError
        Naming the spec file and the field at fault (a missing, unknown or mistyped field,
        a referenced file that does not exist, a bad parameter).
    """
    path = Path(path)
    data = read_toml(path)
    spec_file = path.resolve()
    r = _SpecReader(path, spec_file.parent)
    for key in data:
        if key not in _TOP_FIELDS:
            raise r.fail(f"unknown field (expected one of {', '.join(_TOP_FIELDS)})", key)
    name = r.name(r.required("name", data))
    polygon = r.file_field(r.required("polygon", data), "polygon")
    stops = r.file_field(data["stops"], "stops") if "stops" in data else None
    total = r.required("target_total_stops", data)
    if isinstance(total, bool) or not isinstance(total, int) or total < 1:
        raise r.fail(f"must be a positive integer, got {total!r}", "target_total_stops")
    hints = r.idle_stop_hints(r.required("idle_stops", data))
    if len(hints) > total:
        raise r.fail(f"{len(hints)} idle stops but target_total_stops is {total}", "idle_stops")
    osm, nodes_csv, edges_csv = r.network(r.required("network", data))
    params = _read_params(data.get("params", {}), path)
    return CustomZoneSpec(spec_file, hashlib.sha256(spec_file.read_bytes()).hexdigest(), name,
                          polygon, stops, total, tuple(hints), osm, nodes_csv, edges_csv,
                          params)


class _SpecReader:
    """The checks of one spec file's fields, each error naming the file and the field."""

    def __init__(self, path: Path, base: Path) -> None:
        self.path = path
        self.base = base  # relative file paths are relative to the spec file

    def fail(self, message: str, field: str) -> InputError:
        return InputError(message, file=self.path, field=field)

    def required(self, key: str, table: dict[str, Any], prefix: str = "") -> Any:
        if key not in table:
            raise self.fail("missing field", prefix + key)
        return table[key]

    def file_field(self, value: Any, field: str) -> Path:
        if not isinstance(value, str) or not value.strip():
            raise self.fail(f"must be a file path (a string), got {value!r}", field)
        p = Path(value).expanduser()
        p = p if p.is_absolute() else self.base / p
        if not p.is_file():
            raise self.fail(f"file not found: {p}", field)
        return p

    def name(self, name: Any) -> str:
        if not isinstance(name, str) or not _NAME_RE.match(name):
            raise self.fail(f"must be a name of letters, digits, '.', '_' or '-', got {name!r}",
                            "name")
        if name in BUILTIN_NAMES:
            raise self.fail(f"{name!r} is a built-in zone; choose another name", "name")
        return name

    def idle_stop_hints(self, raw: Any) -> list[tuple[str, float, float]]:
        if not isinstance(raw, list) or not raw:
            raise self.fail("must be a non-empty list of {name, lat, lon} tables", "idle_stops")
        return [self._hint(k, h) for k, h in enumerate(raw)]

    def _hint(self, k: int, h: Any) -> tuple[str, float, float]:
        where = f"idle_stops[{k}]"
        if not isinstance(h, dict):
            raise self.fail("must be a table {name = ..., lat = ..., lon = ...}", where)
        for key in h:
            if key not in _HINT_FIELDS:
                raise self.fail("unknown field (expected name, lat, lon)", f"{where}.{key}")
        hint_name = h.get("name", f"idle stop {k + 1}")
        if not isinstance(hint_name, str):
            raise self.fail(f"must be a string, got {hint_name!r}", f"{where}.name")
        coords = []
        for key, lim in (("lat", 90.0), ("lon", 180.0)):
            v = self.required(key, h, where + ".")
            if isinstance(v, bool) or not isinstance(v, int | float) or not abs(v) <= lim:
                raise self.fail(f"must be a number within +-{lim:g}, got {v!r}",
                                f"{where}.{key}")
            coords.append(float(v))
        return hint_name, coords[0], coords[1]

    def network(self, network: Any) -> tuple[Path | None, Path | None, Path | None]:
        """``(osm, nodes_csv, edges_csv)``: one OSM extract, or a node and an edge table."""
        if not isinstance(network, dict):
            raise self.fail("must be a table with osm, or nodes_csv and edges_csv",
                            "network")
        for key in network:
            if key not in _NETWORK_FIELDS:
                raise self.fail(f"unknown field (expected one of {', '.join(_NETWORK_FIELDS)})",
                                f"network.{key}")
        osm_keys = [k for k in ("osm", "osm_xml") if k in network]
        if len(osm_keys) == 2:
            raise self.fail("give osm (or its older name osm_xml), not both", "network")
        if osm_keys:
            if "nodes_csv" in network or "edges_csv" in network:
                raise self.fail(f"give {osm_keys[0]} or nodes_csv + edges_csv, not both",
                                "network")
            key = f"network.{osm_keys[0]}"
            osm = self.file_field(network[osm_keys[0]], key)
            check_suffix(osm, field=key, spec=self.path)
            return osm, None, None
        if "nodes_csv" in network or "edges_csv" in network:
            nodes = self.file_field(self.required("nodes_csv", network, "network."),
                                    "network.nodes_csv")
            edges = self.file_field(self.required("edges_csv", network, "network."),
                                    "network.edges_csv")
            return None, nodes, edges
        raise self.fail("needs osm, or nodes_csv and edges_csv", "network")


def _read_params(raw: Any, path: Path) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise InputError("must be a table of ZoneParams fields", file=path, field="params")
    fields = {f.name: f for f in dataclasses.fields(ZoneParams)}
    out: dict[str, Any] = {}
    for key, value in raw.items():
        field = f"params.{key}"
        if key not in fields:
            raise InputError("unknown zone parameter", file=path, field=field)
        want_int = fields[key].type in ("int", int)
        ok = isinstance(value, int) if want_int else isinstance(value, int | float)
        if isinstance(value, bool) or not ok:
            kind = "an integer" if want_int else "a number"
            raise InputError(f"must be {kind}, got {value!r}", file=path, field=field)
        try:  # one field at a time, so the error names the field at fault
            ZoneParams(**{key: value})
        except ValueError as exc:
            raise InputError(str(exc), file=path, field=field) from None
        out[key] = float(value) if not want_int else value
    return out


def read_polygon(path: str | Path) -> Any:
    """A (Multi)Polygon in lon/lat from GeoJSON: a bare geometry, a Feature, or the first
    feature of a FeatureCollection."""
    from shapely.geometry import shape

    path = Path(path)
    data = _read_json(path)
    row = None
    if isinstance(data, dict) and data.get("type") == "FeatureCollection":
        feats = data.get("features")
        if not isinstance(feats, list) or not feats:
            raise InputError("the FeatureCollection has no features", file=path,
                             field="features")
        data, row = feats[0], 1
    if isinstance(data, dict) and data.get("type") == "Feature":
        data = data.get("geometry")
    if not isinstance(data, dict) or data.get("type") not in ("Polygon", "MultiPolygon"):
        got = data.get("type") if isinstance(data, dict) else type(data).__name__
        raise InputError(f"expected a Polygon or MultiPolygon, got {got!r}", file=path,
                         row=row, field="geometry")
    try:
        poly = shape(data)
    except Exception:  # shapely raises several kinds for malformed coordinates
        raise InputError("malformed coordinates", file=path, row=row, field="geometry") from None
    if poly.is_empty or not poly.is_valid:
        raise InputError("the polygon is empty or invalid (self-intersecting?)", file=path,
                         row=row, field="geometry")
    x0, y0, x1, y1 = poly.bounds
    if not (-180 <= x0 <= x1 <= 180 and -90 <= y0 <= y1 <= 90):
        raise InputError("coordinates must be lon, lat in degrees", file=path, row=row,
                         field="geometry")
    return poly


def read_spec_network(spec: CustomZoneSpec) -> tuple[RoadNetwork, dict[str, Any] | None]:
    """The spec's road network and, for an OSM extract, the report of what reading it cut
    and dropped: the extract's drivable roads, or the OSMnx CSV pair."""
    if spec.osm is not None:
        network, report = read_osm_network(spec.osm)
        return network, report.to_dict()
    assert spec.nodes_csv is not None
    assert spec.edges_csv is not None
    return read_osm_csv(spec.nodes_csv, spec.edges_csv), None


def _no_stops() -> ExistingStops:
    return ExistingStops((), (), np.zeros(0), np.zeros(0), ())


# An InputError of build_network_zone without a file is about one of the spec's fields.
_BUILD_FIELDS = (("no connected roads", "polygon"), ("road nodes available", "target_total_stops"),
                 ("idle stops", "idle_stops"))


def build_custom_zone(spec: CustomZoneSpec | str | Path, *,
                      params: ZoneParams | None = None) -> Zone:
    """Build the zone a spec describes (no cache; see :func:`~microtransit.zone.load_zone`).

    Parameters
    ----------
    spec
        A spec file path, or a spec read by :func:`read_custom_spec`.
    params
        Parameters; fields that differ from the defaults win over the spec's ``[params]``.

    Raises
    ------
    InputError
        A bad spec or referenced file, no road inside the polygon, too few road nodes for
        the target number of stops.
    """
    if not isinstance(spec, CustomZoneSpec):
        spec = read_custom_spec(spec)
    p = spec.zone_params(params)
    polygon = read_polygon(spec.polygon)
    network, network_report = read_spec_network(spec)
    ends = np.concatenate([network.tail, network.head])
    if not shapely.contains_xy(polygon, network.node_lon[ends], network.node_lat[ends]).any():
        road_file = spec.osm or spec.edges_csv
        assert road_file is not None
        raise InputError(f"no road of {road_file.name} lies inside the polygon",
                         file=spec.path, field="polygon")
    existing = _no_stops()
    if spec.stops is not None:
        try:
            table = (read_osm_stops(spec.stops) if is_osm_file(spec.stops)
                     else read_gtfs_stops(spec.stops))
            existing = select_stops(table, polygon, file=spec.stops)
        except InputError as exc:
            if exc.field != "stop_lat" or exc.row is not None:
                raise
            raise InputError(f"no stop of {spec.stops.name} lies inside the polygon",
                             file=spec.path, field="stops") from None
    zspec = ZoneSpec(spec.name, spec.name, polygon, spec.target_total, None,
                     len(spec.idle_hints), spec.idle_hints)
    if spec.osm is not None:
        network_meta = f"OSM extract {spec.osm.name}"
        attribution = "Road data: © OpenStreetMap contributors (ODbL)"
    else:
        assert spec.nodes_csv is not None
        assert spec.edges_csv is not None
        network_meta = f"OSMnx CSV {spec.nodes_csv.name} + {spec.edges_csv.name}"
        attribution = f"Road data: {spec.nodes_csv.name}, {spec.edges_csv.name}"
    if spec.stops is not None:
        attribution += f"; stops: {spec.stops.name}"
    meta: dict[str, Any] = {"network": network_meta, "spec": str(spec.path),
                            "attribution": attribution}
    try:
        return build_network_zone(spec.name, network, zspec, existing, p, meta=meta,
                                  network_report=network_report, warn_far_stops=True)
    except InputError as exc:
        if exc.file is not None:
            raise
        field = next((f for text, f in _BUILD_FIELDS if text in exc.reason), "network")
        raise InputError(exc.reason, file=spec.path, field=field) from None
