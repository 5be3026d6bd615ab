"""Zones: stops, idle stops, road networks, travel times and polylines."""

from microtransit.zone.assemble import grid_zone, zone_from_graph, zone_from_matrix
from microtransit.zone.cache import cache_path, load_zone
from microtransit.zone.catalog import ZONE_NAMES, build_zone
from microtransit.zone.model import Leg, Position, Zone
from microtransit.zone.network import RoadGraph
from microtransit.zone.params import ZoneParams

__all__ = [
    "ZONE_NAMES",
    "Leg",
    "Position",
    "RoadGraph",
    "Zone",
    "ZoneParams",
    "build_zone",
    "cache_path",
    "grid_zone",
    "load_zone",
    "zone_from_graph",
    "zone_from_matrix",
]
