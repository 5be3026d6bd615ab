"""The built-in zones: which data files each needs and how it is built.

``belvedere`` lies mostly outside the City of Atlanta, where the OSM graph stops. Its
network is the OSM graph where it reaches plus the GDOT DeKalb arterials and collectors
(noded at real junctions only), joined where a GDOT vertex on a non-limited-access road
lies within ``network_join_m`` of an OSM node (a short two-way link at local class).
Where both cover the same street both copies stay; routing takes the faster.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

from microtransit import paper
from microtransit.base.paths import data_dir as resolve_data_dir
from microtransit.base.paths import is_shipped
from microtransit.errors import InputError
from microtransit.zone.build import (
    build_matrix_zone,
    build_network_zone,
    select_stops,
)
from microtransit.zone.custom import build_custom_zone, is_spec_path, read_custom_spec
from microtransit.zone.io import (
    read_csv_checked,
    read_gdot_lines,
    read_gtfs_stops,
    read_osm_csv,
    read_stop_matrix,
    read_zone_spec,
)
from microtransit.zone.model import Zone
from microtransit.zone.params import ZoneParams
from microtransit.zone.roads import (
    LocalProjection,
    classify_edges,
    crop,
    join_networks,
    node_lines,
)

log = logging.getLogger("microtransit")

ZONE_NAMES = ("belvedere", "west-atlanta", "nyc-midtown")

#: Zones whose service hours differ from the pilot's 06:00-19:00 (paper.SERVICE_HOURS):
#: the nyc-midtown taxi mornings are 06:00-09:00.
ZONE_SERVICE_HOURS: dict[str, tuple[float, float]] = {"nyc-midtown": (6 * 3600.0, 9 * 3600.0)}


def zone_service_hours(zone: str) -> tuple[float, float]:
    """The service hours of a zone by name, in seconds after midnight (the pilot's
    :data:`microtransit.paper.SERVICE_HOURS` unless listed in :data:`ZONE_SERVICE_HOURS`)."""
    return ZONE_SERVICE_HOURS.get(zone, paper.SERVICE_HOURS)

OSM_NODES = "atlanta_roads/city_of_atlanta_osm/nodes.csv"
OSM_EDGES = "atlanta_roads/city_of_atlanta_osm/edges.csv"
GDOT_DEKALB = "atlanta_roads/gdot_functional_class/DeKalb.geojson"
GDOT_FULTON = "atlanta_roads/gdot_functional_class/Fulton.geojson"
MARTA_STOPS = "marta_gtfs/stops.txt"
ZONES = "zones/marta_reach_zones.geojson"
NYC_STOP_NODES = "nyc_midtown_taxi/stop_nodes.csv"
NYC_TIMES = "nyc_midtown_taxi/TravelTimesDAR.txt"
NYC_DISTS = "nyc_midtown_taxi/TravelDistancesDAR.txt"
NYC_STOPS = "nyc_midtown_taxi/Stops.csv"

INPUTS: dict[str, tuple[str, ...]] = {
    "west-atlanta": (OSM_NODES, OSM_EDGES, GDOT_FULTON, GDOT_DEKALB, MARTA_STOPS, ZONES),
    "belvedere": (OSM_NODES, OSM_EDGES, GDOT_DEKALB, GDOT_FULTON, MARTA_STOPS, ZONES),
    "nyc-midtown": (NYC_STOP_NODES, NYC_TIMES, NYC_DISTS),
}


def check_zone_name(name: str) -> None:
    """Raise :class:`~microtransit.errors.InputError` (field ``zone``) unless ``name`` is a
    built-in zone or a zone spec file (``.toml``)."""
    if name not in ZONE_NAMES and not is_spec_path(name):
        raise InputError(f"unknown zone {name!r}; choose one of {', '.join(ZONE_NAMES)} "
                         "or a zone spec file (.toml)", field="zone")


def input_files(name: str, data_dir: str | Path | None = None) -> list[Path]:
    """The data files zone ``name`` is built from (a spec: the files it references)."""
    check_zone_name(name)
    if is_spec_path(name):
        return read_custom_spec(name).files
    root = resolve_data_dir(data_dir)
    _need_raw(root, name)
    return [root / rel for rel in INPUTS[name]]


def _need_raw(root: Path, name: str) -> None:
    if is_shipped(root):
        raise InputError(f"building zone {name!r} needs the raw data (--data DIR or "
                         "$MICROTRANSIT_DATA); the shipped inputs hold it built "
                         "(load_zone reads them)", file=root)


def build_zone(name: str, *, data_dir: str | Path | None = None,
               params: ZoneParams | None = None) -> Zone:
    """Build zone ``name`` from the data files (no cache; see :func:`load_zone`).

    Parameters
    ----------
    name
        One of :data:`ZONE_NAMES`, or a zone spec file ending in ``.toml``
        (:mod:`microtransit.zone.custom`; it needs no ``data_dir``).
    data_dir
        The shared data directory (default: ``$MICROTRANSIT_DATA``, else ``../shared/data``).
    params
        Zone-building parameters (default :class:`ZoneParams()`).

    Raises
    ------
    InputError
        Unknown zone, missing or malformed input file, polygon without stops, or a data
        directory of shipped inputs instead of raw data.
    """
    check_zone_name(name)
    if is_spec_path(name):
        return build_custom_zone(name, params=params)
    root = resolve_data_dir(data_dir)
    _need_raw(root, name)
    params = params or ZoneParams()
    return _BUILDERS[name](root, params)


def _atlanta(name: str, root: Path, params: ZoneParams) -> Zone:
    spec = read_zone_spec(root / ZONES, name)
    stops = select_stops(read_gtfs_stops(root / MARTA_STOPS), spec.polygon,
                         file=root / MARTA_STOPS)
    c = spec.polygon.centroid
    proj = LocalProjection(float(c.y), float(c.x))
    poly_xy = proj.geometry(spec.polygon)
    osm = crop(read_osm_csv(root / OSM_NODES, root / OSM_EDGES), poly_xy, proj,
               params.crop_buffer_m)
    lines = read_gdot_lines([root / GDOT_FULTON, root / GDOT_DEKALB])
    osm = classify_edges(osm, lines, params, proj)
    meta: dict[str, object] = {"network": "City of Atlanta OSM graph, classes from GDOT"}
    if name == "belvedere":
        gdot = crop(node_lines(read_gdot_lines([root / GDOT_DEKALB]),
                               endpoint_join_m=params.gdot_endpoint_join_m, proj=proj),
                    poly_xy, proj, params.crop_buffer_m)
        network, n_links = join_networks(osm, gdot, join_m=params.network_join_m, proj=proj)
        meta = {"network": "City of Atlanta OSM graph + GDOT DeKalb lines",
                "osm_gdot_links": n_links}
    else:
        network = osm
    return build_network_zone(name, network, spec, stops, params, meta=meta)


def _nyc(root: Path, params: ZoneParams) -> Zone:
    data = read_stop_matrix(root / NYC_STOP_NODES, root / NYC_TIMES, root / NYC_DISTS)
    names = None
    nodes = read_csv_checked(root / NYC_STOP_NODES, ("osm_node",))
    if "stops_csv_row" in nodes.columns:
        names = [f"Stops.csv row {r} (node {n})"
                 for r, n in zip(nodes["stops_csv_row"], nodes["osm_node"], strict=True)]
    return build_matrix_zone("nyc-midtown", data, params, stop_names=names,
                             meta={"attribution": "martiniradi/DeviatedFixedRouteMicrotransit"
                                                  " (NYC TLC trips, OSM routing)"})


_BUILDERS: dict[str, Callable[[Path, ZoneParams], Zone]] = {
    "west-atlanta": lambda root, p: _atlanta("west-atlanta", root, p),
    "belvedere": lambda root, p: _atlanta("belvedere", root, p),
    "nyc-midtown": _nyc,
}
