"""Zones: stops, idle stops, road networks, travel times and polylines."""

from microtransit.zone.assemble import grid_zone, zone_from_graph, zone_from_matrix
from microtransit.zone.model import Leg, Position, Zone
from microtransit.zone.network import RoadGraph, StopTables, stop_tables

__all__ = [
    "Leg",
    "Position",
    "RoadGraph",
    "StopTables",
    "Zone",
    "grid_zone",
    "stop_tables",
    "zone_from_graph",
    "zone_from_matrix",
]
