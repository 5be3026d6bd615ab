"""A folium (Leaflet) map of a zone: polygon, roads, existing, new and idle stops.

The written file is self-contained (Leaflet inlined, :mod:`microtransit.base.offline`) and the
roads are drawn from the zone's own graph, so the map reads without a tile background
(tiles come from the internet; offline they stay blank).
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

import numpy as np

from microtransit.base._atomic import atomic_write_text
from microtransit.base.offline import new_map, render
from microtransit.zone.model import Zone
from microtransit.zone.params import ACCESS_CLASS, CLASS_NAMES

COLORS = {"bus": "#1f77b4", "station": "#6a0dad", "new": "#ff7f0e", "idle": "#d62728"}
_ROAD_STYLE = {  # class -> (colour, weight)
    1: ("#555555", 3.0), 2: ("#555555", 3.0), 3: ("#777777", 2.5), 4: ("#888888", 2.0),
    5: ("#888888", 1.8), 6: ("#888888", 1.8), 7: ("#aaaaaa", 1.2), ACCESS_CLASS: ("#2ca02c", 1.5),
}


def _road_lines(zone: Zone) -> dict[int, list[list[list[float]]]]:
    """Each street once (one direction of each two-way pair), grouped by class."""
    g = zone.graph
    assert g is not None
    cls = np.asarray(zone.meta.get("edge_class", np.full(g.n_edges, 7)), dtype=np.int64)
    lo = np.minimum(g.tail, g.head)
    hi = np.maximum(g.tail, g.head)
    _, first = np.unique(lo * g.n_nodes + hi, return_index=True)
    out: dict[int, list[list[list[float]]]] = {}
    for e in first:
        u, v = int(g.tail[e]), int(g.head[e])
        out.setdefault(int(cls[e]), []).append(  # 6 decimals: 0.1 m, a smaller file
            [[round(float(g.node_lon[u]), 6), round(float(g.node_lat[u]), 6)],
             [round(float(g.node_lon[v]), 6), round(float(g.node_lat[v]), 6)]])
    return out


def roads_layer(zone: Zone, name: str = "roads") -> Any:
    """A ``folium.FeatureGroup`` of the zone's streets styled by class, or None when the
    zone has no road graph (a matrix-only zone)."""
    import folium

    if zone.graph is None:
        return None
    roads = folium.FeatureGroup(name=name)
    for cls, lines in sorted(_road_lines(zone).items(), reverse=True):
        colour, weight = _ROAD_STYLE.get(cls, ("#bbbbbb", 1.0))
        geo = {"type": "Feature", "properties": {"class": CLASS_NAMES.get(cls, str(cls))},
               "geometry": {"type": "MultiLineString", "coordinates": lines}}
        folium.GeoJson(geo, name=CLASS_NAMES.get(cls, str(cls)),
                       style_function=lambda _f, c=colour, w=weight: {
                           "color": c, "weight": w, "opacity": 0.9, "className": "mt-road",
                           "dashArray": "4" if c == _ROAD_STYLE[ACCESS_CLASS][0] else None},
                       ).add_to(roads)
    return roads


MARTA_ZONES = ("belvedere", "west-atlanta")


def zone_map(zone: Zone, *, tiles: bool = True) -> Any:
    """A ``folium.Map`` of the zone (write it with :func:`write_zone_map`, which inlines
    Leaflet); ``tiles`` adds the OpenStreetMap tiles, which need the network."""
    import folium

    lat0, lon0 = float(np.mean(zone.stop_lat)), float(np.mean(zone.stop_lon))
    fmap = new_map(location=[lat0, lon0], zoom_start=14, tiles=tiles, control_scale=True)
    roads = roads_layer(zone)
    if roads is not None:
        roads.add_to(fmap)
    if zone.polygon is not None:
        folium.GeoJson(zone.polygon.__geo_interface__, name="zone polygon",
                       style_function=lambda _f: {"color": "#000000", "weight": 3,
                                                  "fill": True, "fillOpacity": 0.03}
                       ).add_to(fmap)
    idle = set(int(i) for i in zone.idle_stops)
    # the study zones' stops are MARTA's; an agency's own zone has its own
    existing = "existing MARTA stop" if zone.name in MARTA_ZONES else "existing bus stop"
    groups = {k: folium.FeatureGroup(name=label) for k, label in
              (("bus", existing + "s"), ("station", "rail stations"),
               ("new", "new virtual stops"))}
    for i in range(zone.n_stops):
        kind = zone.stop_kind[i]
        folium.CircleMarker(
            [float(zone.stop_lat[i]), float(zone.stop_lon[i])],
            radius=6 if kind == "station" else 3.5, color=COLORS[kind], weight=1,
            fill=True, fill_color=COLORS[kind], fill_opacity=0.9, class_name="mt-stop",
            tooltip=f"{zone.stop_id[i]}: {zone.stop_name[i]} ({kind})",
        ).add_to(groups[kind])
    for g in groups.values():
        g.add_to(fmap)
    idle_group = folium.FeatureGroup(name="idle stops")
    for i in sorted(idle):
        folium.CircleMarker([float(zone.stop_lat[i]), float(zone.stop_lon[i])], radius=11,
                            color=COLORS["idle"], weight=3, fill=False,
                            tooltip=f"idle stop {zone.stop_id[i]}: {zone.stop_name[i]}"
                            ).add_to(idle_group)
    idle_group.add_to(fmap)
    legend = "".join(
        f'<div><span style="display:inline-block;width:12px;height:12px;border-radius:6px;'
        f'background:{c};margin-right:6px"></span>{label}</div>'
        for c, label in ((COLORS["bus"], existing), (COLORS["station"], "station"),
                         (COLORS["new"], "new virtual stop"), (COLORS["idle"], "idle stop (ring)"),
                         ("#000000", "zone polygon")))
    fmap.get_root().html.add_child(folium.Element(
        '<div style="position:fixed;bottom:48px;left:12px;z-index:9999;background:white;'
        f'padding:8px;border:1px solid #888;font:13px sans-serif"><b>{html.escape(zone.name)}'
        f'</b>{legend}</div>'))
    folium.LayerControl(collapsed=True).add_to(fmap)
    lats, lons = zone.stop_lat, zone.stop_lon
    fmap.fit_bounds([[float(lats.min()), float(lons.min())],
                     [float(lats.max()), float(lons.max())]])
    return fmap


def write_zone_map(zone: Zone, path: str | Path, *, tiles: bool = True) -> Path:
    """Write the zone's map to ``path`` atomically, one self-contained HTML file."""
    return atomic_write_text(path, render(zone_map(zone, tiles=tiles)))
