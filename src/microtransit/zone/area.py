"""A zone's service area: where riders may be picked up and dropped off.

A zone built from a polygon (the MARTA Reach zones, a zone spec) serves that polygon. A
zone given only as a stop-to-stop matrix (nyc-midtown) has no polygon of its own; its
area is the convex hull of its stops grown by :data:`MATRIX_WALK_M`, the walk to a stop
that transit planning usually allows (a quarter mile). The GOFS feed publishes this area
(``zones.json``) and the service tells a point inside it from one outside with it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely
from shapely.geometry.polygon import orient

from microtransit.zone.model import Zone
from microtransit.zone.roads import LocalProjection

#: Metres a matrix-only zone's area reaches beyond the convex hull of its stops.
MATRIX_WALK_M = 400.0


def service_area(zone: Zone, *, walk_m: float = MATRIX_WALK_M) -> Any:
    """The zone's service area as a shapely (Multi)Polygon in lon/lat.

    The zone's own polygon when it has one; else the convex hull of its stops grown by
    ``walk_m`` metres (in a local metric projection, so the margin is the same in every
    direction). Exterior rings run counterclockwise, as RFC 7946 (GeoJSON) asks.
    """
    if zone.polygon is not None:
        area = zone.polygon
    else:
        lat = np.asarray(zone.stop_lat, dtype=np.float64)
        lon = np.asarray(zone.stop_lon, dtype=np.float64)
        proj = LocalProjection(float(lat.mean()), float(lon.mean()))
        x, y = proj.xy(lat, lon)
        hull = shapely.convex_hull(shapely.multipoints(np.column_stack([x, y])))
        grown = shapely.buffer(hull, walk_m, quad_segs=8)

        def to_lonlat(coords: np.ndarray) -> np.ndarray:
            la, lo = proj.latlon(coords[:, 0], coords[:, 1])
            return np.column_stack([lo, la])

        area = shapely.transform(grown, to_lonlat)
    return oriented(area)


def oriented(geom: Any) -> Any:
    """``geom`` with its exterior rings counterclockwise and holes clockwise (RFC 7946)."""
    if geom.geom_type == "Polygon":
        return orient(geom, sign=1.0)
    if geom.geom_type == "MultiPolygon":
        return shapely.MultiPolygon([orient(g, sign=1.0) for g in geom.geoms])
    raise ValueError(f"a zone's area must be a polygon, not a {geom.geom_type}")


def contains(area: Any, lat: float, lon: float) -> bool:
    """Whether the point ``(lat, lon)`` lies in ``area`` (its boundary included)."""
    return bool(shapely.intersects_xy(area, lon, lat))
