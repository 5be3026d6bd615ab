"""OpenStreetMap extracts as downloaded: roads, speeds and bus stops, read with pyosmium.

An extract (``.osm.pbf``, ``.osm``, ``.osm.xml``, also gzip or bzip2 compressed XML) is
read as it comes from a download service. Such an extract is clipped: ways that cross its
edge reference nodes it does not hold. Each way is cut there: only the segments between
two consecutive nodes that the extract holds are kept, and :class:`ExtractReport` counts
what was cut and dropped (docs/zones.md, "OpenStreetMap extracts").

What is a road for a shuttle, and at what speed:

- ``highway`` classes map to the road classes of :mod:`microtransit.zone.params`
  (:data:`HIGHWAY_CLASS`); ``highway=busway`` is kept, and so is ``highway=service``
  open to buses (``bus`` or ``psv`` = yes/designated/permissive: terminal bays, bus-only
  links) or a plain service road (no ``service=`` subtype, or ``service=bus``) not
  closed to motor vehicles; alleys, driveways, parking aisles and drive-throughs are not;
- a way closed to motor vehicles (``access``, ``vehicle``, ``motor_vehicle``,
  ``motorcar`` = no/private) or an area is dropped, unless it is open to buses;
- one-way by ``oneway`` (yes/true/1, -1/reverse), implied on motorways and roundabouts,
  lifted by ``oneway:bus=no`` / ``oneway:psv=no`` (buses may run against the flow);
- speed from ``maxspeed`` (or ``maxspeed:forward`` / ``:backward`` for one direction):
  km/h, ``mph``, ``knots``, and the country-coded defaults such as ``DE:urban``,
  ``FR:zone30`` or ``GB:nsl_single`` (:data:`COUNTRY_DEFAULTS`); also ``maxspeed:type``,
  ``source:maxspeed`` and ``zone:maxspeed`` when ``maxspeed`` is missing. An edge without
  a usable value gets its class's ``[params]`` speed (NaN in :attr:`RoadNetwork.speed_kmh`).
"""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np

from microtransit.errors import InputError
from microtransit.zone.io import RoadNetwork, StopTable
from microtransit.zone.network import haversine_m

# The endings a downloaded extract has; pyosmium picks the format from them.
OSM_SUFFIXES = (".osm.pbf", ".pbf", ".osm", ".osm.xml", ".xml", ".osm.gz", ".osm.bz2")

# OSM highway tag -> road class (GDOT F_SYSTEM-like, docs/zones.md "OpenStreetMap
# extracts"): links take the class of a major collector; busways are driven like one; a
# bus-usable service road (terminal bays, bus-only links) is a local street.
HIGHWAY_CLASS = {
    "motorway": 1, "trunk": 2, "primary": 3, "secondary": 4, "tertiary": 5,
    "motorway_link": 5, "trunk_link": 5, "primary_link": 5, "secondary_link": 5,
    "tertiary_link": 5, "busway": 5, "unclassified": 6, "residential": 7,
    "living_street": 7, "road": 7, "service": 7,
}
_BUS_OK = {"yes", "designated", "permissive"}
_CLOSED = {"no", "private"}
_ONEWAY_YES = {"yes", "true", "1"}
_ONEWAY_REVERSE = {"-1", "reverse"}

_MPH = 1.609344
_KNOT = 1.852
_WALK_KMH = 7.0  # "walk", living streets in countries that set walking pace

# Country-coded implicit limits (km/h) as the OSM wiki's "Default speed limits" lists them;
# None where a class has no general limit (German motorways): the class default applies.
COUNTRY_DEFAULTS: dict[str, float | None] = {
    "AT:urban": 50, "AT:rural": 100, "AT:trunk": 100, "AT:motorway": 130,
    "BE:urban": 50, "BE-VLG:rural": 70, "BE-WAL:rural": 90, "BE:motorway": 120,
    "CH:urban": 50, "CH:rural": 80, "CH:trunk": 100, "CH:motorway": 120,
    "CZ:urban": 50, "CZ:rural": 90, "CZ:motorway": 130,
    "DE:urban": 50, "DE:rural": 100, "DE:motorway": None, "DE:living_street": _WALK_KMH,
    "DE:bicycle_road": 30,
    "DK:urban": 50, "DK:rural": 80, "DK:motorway": 130,
    "ES:urban": 50, "ES:rural": 90, "ES:motorway": 120,
    "FI:urban": 50, "FI:rural": 80, "FI:motorway": 120,
    "FR:urban": 50, "FR:rural": 80, "FR:motorway": 130,
    "GB:nsl_single": 60 * _MPH, "GB:nsl_dual": 70 * _MPH, "GB:motorway": 70 * _MPH,
    "GB:nsl_restricted": 30 * _MPH,
    "HU:urban": 50, "HU:rural": 90, "HU:motorway": 130,
    "IT:urban": 50, "IT:rural": 90, "IT:motorway": 130,
    "NL:urban": 50, "NL:rural": 80, "NL:motorway": 100,
    "NO:urban": 50, "NO:rural": 80,
    "PL:urban": 50, "PL:rural": 90, "PL:motorway": 140,
    "PT:urban": 50, "PT:rural": 90, "PT:motorway": 120,
    "RO:urban": 50, "RO:rural": 90, "RO:motorway": 130,
    "RU:urban": 60, "RU:rural": 90, "RU:motorway": 110,
    "SE:urban": 50, "SE:rural": 70, "SE:motorway": 110,
    "SK:urban": 50, "SK:rural": 90, "SK:motorway": 130,
    "UA:urban": 50, "UA:rural": 90, "UA:motorway": 130,
}
_NUMBER = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*(km/h|kmh|kph|mph|knots)?\s*$")
_ZONE = re.compile(r"^[A-Z]{2}(?:-[A-Z]+)?:zone:?(\d+)$")  # DE:zone30, FR:zone:30
_LIVING = re.compile(r"^[A-Z]{2}(?:-[A-Z]+)?:living_street$")


def parse_maxspeed(value: str | None) -> float | None:
    """A ``maxspeed`` value in km/h, or None when it gives no number.

    ``"50"``, ``"30 mph"``, ``"DE:urban"``, ``"FR:zone30"``, ``"walk"``; several values
    (``"50;30"``) give the lowest. ``"none"``, ``"signals"``, an unknown country code or
    a value outside (0, 200] km/h give None (the class default applies).
    """
    if value is None:
        return None
    speeds = []
    for part in str(value).split(";"):
        v = _one_maxspeed(part.strip())
        if v is not None and 0 < v <= 200:
            speeds.append(v)
    return min(speeds) if speeds else None


def _one_maxspeed(v: str) -> float | None:
    m = _NUMBER.match(v)
    if m:
        unit = {"mph": _MPH, "knots": _KNOT}.get(m.group(2) or "", 1.0)
        return float(m.group(1)) * unit
    if v == "walk":
        return _WALK_KMH
    if v in COUNTRY_DEFAULTS:
        known = COUNTRY_DEFAULTS[v]
        return None if known is None else float(known)
    m = _ZONE.match(v)
    if m:
        return float(m.group(1))
    if _LIVING.match(v):
        return _WALK_KMH
    return None


def _way_maxspeed(tags: dict[str, str], direction: str) -> str | None:
    """The raw value for one direction (``forward`` or ``backward``), fallbacks in order."""
    for key in (f"maxspeed:{direction}", "maxspeed", "maxspeed:type", "source:maxspeed",
                "zone:maxspeed"):
        if key in tags:
            return tags[key]
    return None


def way_class(tags: dict[str, str]) -> int | None:
    """The road class of a way a shuttle may drive, or None (not a road for it)."""
    hw = tags.get("highway")
    cls = HIGHWAY_CLASS.get(hw or "")
    if cls is None:
        return None
    bus_ok = tags.get("bus") in _BUS_OK or tags.get("psv") in _BUS_OK
    if hw == "busway" or bus_ok:
        return cls
    if hw == "service" and tags.get("service", "bus") != "bus":
        return None  # alleys, driveways, parking aisles, drive-throughs
    if tags.get("area") == "yes":
        return None
    if any(tags.get(k) in _CLOSED for k in ("access", "vehicle", "motor_vehicle", "motorcar")):
        return None
    return cls


def way_directions(tags: dict[str, str]) -> tuple[bool, bool]:
    """``(forward, backward)``: the directions a bus may drive a way in."""
    if tags.get("oneway:bus") == "no" or tags.get("oneway:psv") == "no":
        return True, True
    oneway = tags.get("oneway")
    if oneway in _ONEWAY_REVERSE:
        return False, True
    if oneway in _ONEWAY_YES:
        return True, False
    implied = tags.get("highway") == "motorway" or tags.get("junction") in (
        "roundabout", "circular")
    return True, oneway == "no" or not implied


@dataclass
class ExtractReport:
    """What reading an extract kept, cut and dropped (the zone's ``network_report``)."""

    file: str
    highway_ways: int = 0  # ways with a highway tag
    ways_kept: int = 0
    ways_cut_at_edge: int = 0  # kept ways with nodes beyond the extract's edge
    ways_beyond_edge: int = 0  # ways without two consecutive nodes in the extract
    missing_node_refs: int = 0
    dropped: dict[str, int] = field(default_factory=dict)  # highway value -> ways not kept
    bus_service_ways: int = 0  # highway=service kept (bus/psv access or plain)
    busways: int = 0
    maxspeed_edges: int = 0  # directed edges with a usable maxspeed
    default_speed_edges: int = 0  # ... with the class default
    maxspeed_unparsed: dict[str, int] = field(default_factory=dict)  # value -> ways
    maxspeed_kmh: dict[str, int] = field(default_factory=dict)  # "30" -> directed edges

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able form (zone metadata, the cache)."""
        return {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.__dict__.items()}


@dataclass(frozen=True, eq=False)
class OsmRoads:
    """The road edges of an extract, before numbering (node ids are OSM ids)."""

    node_lat: dict[int, float]
    node_lon: dict[int, float]
    edges: list[tuple[int, int, int, float]]  # (tail id, head id, class, km/h or NaN)
    report: ExtractReport


def is_osm_file(path: Path) -> bool:
    """Whether ``path`` ends like an OSM extract (:data:`OSM_SUFFIXES`)."""
    return path.name.lower().endswith(OSM_SUFFIXES)


def check_suffix(path: Path, *, field: str | None = None,
                 spec: Path | None = None) -> None:
    """An InputError unless ``path`` ends like an OSM extract (:data:`OSM_SUFFIXES`)."""
    if not is_osm_file(path):
        raise InputError(f"not an OpenStreetMap extract: {path.name} (expected a file "
                         f"ending in {', '.join(OSM_SUFFIXES)})",
                         file=spec or path, field=field)


def read_osm_roads(path: str | Path) -> OsmRoads:
    """Read the drivable ways of an extract, cut at the extract's edge.

    Raises
    ------
    InputError
        If the file is missing, not an OSM file pyosmium can read, or has no road.
    """
    import osmium

    path = Path(path)
    if not path.is_file():
        raise InputError("file not found", file=path)
    check_suffix(path)
    report = ExtractReport(path.name)
    lat: dict[int, float] = {}
    lon: dict[int, float] = {}
    edges: list[tuple[int, int, int, float]] = []
    dropped: Counter[str] = Counter()
    unparsed: Counter[str] = Counter()
    speeds: Counter[str] = Counter()
    ways = osmium.filter.KeyFilter("highway")
    ways.enable_for(osmium.osm.WAY)
    try:
        processor = (osmium.FileProcessor(str(path), osmium.osm.NODE | osmium.osm.WAY)
                     .with_locations().with_filter(ways))
        for obj in processor:
            if not isinstance(obj, osmium.osm.Way):
                continue
            tags = {t.k: t.v for t in obj.tags}
            report.highway_ways += 1
            cls = way_class(tags)
            if cls is None:
                dropped[tags["highway"]] += 1
                continue
            _add_way(obj, tags, cls, lat, lon, edges, report, unparsed, speeds)
    except RuntimeError as exc:  # libosmium's parse and I/O errors
        raise InputError(f"cannot read OSM extract: {exc}", file=path) from None
    report.dropped = dict(sorted(dropped.items()))
    report.maxspeed_unparsed = dict(sorted(unparsed.items()))
    report.maxspeed_kmh = dict(sorted(speeds.items(), key=lambda kv: float(kv[0])))
    if not edges:
        raise InputError("the extract has no drivable roads", file=path)
    return OsmRoads(lat, lon, edges, report)


def _add_way(obj: Any, tags: dict[str, str], cls: int, lat: dict[int, float],
             lon: dict[int, float], edges: list[tuple[int, int, int, float]],
             report: ExtractReport, unparsed: Counter[str], speeds: Counter[str]) -> None:
    refs: list[int | None] = []
    for n in obj.nodes:
        if n.location.valid():
            refs.append(n.ref)
            lat[n.ref] = n.location.lat
            lon[n.ref] = n.location.lon
        else:  # beyond the extract's edge: the way is cut here
            refs.append(None)
    pairs = [(a, b) for a, b in pairwise(refs)
             if a is not None and b is not None and a != b]
    if not pairs:
        report.ways_beyond_edge += 1
        return
    missing = refs.count(None)
    if missing:
        report.ways_cut_at_edge += 1
        report.missing_node_refs += missing
    report.ways_kept += 1
    report.busways += tags["highway"] == "busway"
    report.bus_service_ways += tags["highway"] == "service"
    forward, backward = way_directions(tags)
    for direction, on in (("forward", forward), ("backward", backward)):
        if not on:
            continue
        raw = _way_maxspeed(tags, direction)
        kmh = parse_maxspeed(raw)
        if raw is not None and kmh is None:
            unparsed[raw] += 1
        if kmh is None:
            report.default_speed_edges += len(pairs)
        else:
            report.maxspeed_edges += len(pairs)
            speeds[f"{kmh:g}"] += len(pairs)
        speed = np.nan if kmh is None else kmh
        for a, b in pairs:
            edges.append((a, b, cls, speed) if direction == "forward" else (b, a, cls, speed))


def read_osm_extract(path: str | Path) -> RoadNetwork:
    """The drivable roads of an OpenStreetMap extract as downloaded (``.osm.pbf``,
    ``.osm``, ``.osm.xml``), cut at the extract's edge."""
    return read_osm_network(path)[0]


def read_osm_network(path: str | Path) -> tuple[RoadNetwork, ExtractReport]:
    """:func:`read_osm_extract` with the report of what was cut and dropped.

    Every OSM node of a kept way is a graph node (no simplification), so edges are
    straight; the road class and speed come from the way's tags.

    Raises
    ------
    InputError
        Naming the file: missing, not an OSM extract, unreadable, or without roads.
    """
    roads = read_osm_roads(path)
    lat, lon, tail, head, length, cls, speed = edge_arrays(roads)
    return RoadNetwork(lat, lon, tail, head, length, cls.astype(np.int8), speed), roads.report


def edge_arrays(roads: OsmRoads) -> tuple[np.ndarray, ...]:
    """``(lat, lon, tail, head, length_m, class, speed_kmh)`` with nodes numbered by
    first use; self-loops dropped, of parallel edges the shortest (then fastest) kept."""
    index: dict[int, int] = {}
    for a, b, _, _ in roads.edges:
        index.setdefault(a, len(index))
        index.setdefault(b, len(index))
    ids = np.fromiter(index, dtype=np.int64, count=len(index))
    lat = np.array([roads.node_lat[i] for i in ids], dtype=np.float64)
    lon = np.array([roads.node_lon[i] for i in ids], dtype=np.float64)
    tail = np.array([index[a] for a, _, _, _ in roads.edges], dtype=np.int64)
    head = np.array([index[b] for _, b, _, _ in roads.edges], dtype=np.int64)
    cls = np.array([c for _, _, c, _ in roads.edges], dtype=np.int8)
    speed = np.array([s for _, _, _, s in roads.edges], dtype=np.float64)
    length = haversine_m(lat[tail], lon[tail], lat[head], lon[head])
    key = tail * len(ids) + head
    # by key, then shortest, then fastest (an untagged edge sorts last)
    order = np.lexsort((np.nan_to_num(-speed, nan=np.inf), length, key))
    first = np.ones(len(order), dtype=bool)
    first[1:] = key[order][1:] != key[order][:-1]
    sel = np.sort(order[first & (tail[order] != head[order])])
    return lat, lon, tail[sel], head[sel], length[sel], cls[sel], speed[sel]



def read_osm_stops(path: str | Path) -> StopTable:
    """The bus stops of an extract as a stop table (``stops = "extract.osm.pbf"``).

    A stop is a node tagged ``highway=bus_stop``, or ``public_transport=platform`` with
    ``bus=yes``. Its id is its ``ref`` where that is unique among them, else
    ``osm-node-<id>``; its name is ``name`` (else the id).

    Raises
    ------
    InputError
        If the file is missing or unreadable, or holds no bus stop.
    """
    import osmium

    path = Path(path)
    if not path.is_file():
        raise InputError("file not found", file=path)
    check_suffix(path)
    rows: list[tuple[int, str, str, float, float]] = []
    try:
        for obj in osmium.FileProcessor(str(path), osmium.osm.NODE):
            if not isinstance(obj, osmium.osm.Node):
                continue
            tags = obj.tags
            if tags.get("highway") == "bus_stop" or (
                    tags.get("public_transport") == "platform" and tags.get("bus") == "yes"):
                rows.append((obj.id, tags.get("ref") or "", tags.get("name") or "",
                             obj.location.lat, obj.location.lon))
    except RuntimeError as exc:
        raise InputError(f"cannot read OSM extract: {exc}", file=path) from None
    if not rows:
        raise InputError("the extract has no bus stops (highway=bus_stop)", file=path)
    refs = Counter(r[1] for r in rows)
    ids = tuple(ref if ref and refs[ref] == 1 else f"osm-node-{osm_id}"
                for osm_id, ref, _, _, _ in rows)
    names = tuple(name or sid for (_, _, name, _, _), sid in zip(rows, ids, strict=True))
    n = len(rows)
    return StopTable(ids, names, np.array([r[3] for r in rows]), np.array([r[4] for r in rows]),
                     ("",) * n, ("",) * n)
