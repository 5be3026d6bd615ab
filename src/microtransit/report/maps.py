"""A folium map of one run's vehicle tracks with a time slider.

Built from a run's ``legs.parquet`` (docs/design.md §14), coloured by vehicle, dashed for
relocations. Given the run's zone, each leg follows the road path the vehicle drove
(rebuilt by :func:`microtransit.sim.tracks.driven_paths`, cut legs included) with a time
at every vertex, and the zone's stops are drawn beneath (the map then reads without
tiles); without a zone a leg is a straight segment. The slider
(``folium.plugins.TimestampedGeoJson``) shows vehicles moving; a static layer shows the
whole day.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import folium
import numpy as np
import pandas as pd
from folium.plugins import TimestampedGeoJson

from microtransit._atomic import atomic_write_text
from microtransit.errors import InputError
from microtransit.sim.tracks import driven_paths, straight
from microtransit.zone.model import Zone

PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf")
LEG_COLUMNS = ("vehicle_id", "t_depart", "t_arrive", "from_lat", "from_lon", "to_lat", "to_lon")
DEFAULT_DATE = dt.date(2022, 8, 31)  # the paper's base day; only labels the slider


def _iso(date: dt.date, seconds: float) -> str:
    t = dt.datetime.combine(date, dt.time()) + dt.timedelta(seconds=float(seconds))
    return t.strftime("%Y-%m-%dT%H:%M:%S")


def tracks_map(legs: pd.DataFrame, *, title: str = "", date: dt.date = DEFAULT_DATE,
               file: str | Path | None = None, zone: Zone | None = None) -> folium.Map:
    """A map of vehicle tracks with a time slider.

    Parameters
    ----------
    legs
        A run's legs table (at least the columns in ``LEG_COLUMNS``; ``kind`` and
        ``onboard_requests`` are used when present).
    title
        Shown at the top of the map.
    file
        Only used to name the source in errors.
    zone
        The run's zone: legs follow their road paths and its stops are drawn.

    Raises
    ------
    InputError
        If a column is missing or no leg has coordinates.
    """
    missing = [c for c in LEG_COLUMNS if c not in legs]
    if missing:
        raise InputError("legs table lacks a column", file=file, field=missing[0])
    legs = legs.dropna(subset=list(LEG_COLUMNS)).sort_values(["t_depart", "vehicle_id"])
    if legs.empty:
        raise InputError("no leg with coordinates", file=file)
    lat = pd.concat([legs["from_lat"], legs["to_lat"]])
    lon = pd.concat([legs["from_lon"], legs["to_lon"]])
    m = folium.Map(location=[float(lat.mean()), float(lon.mean())], zoom_start=13,
                   tiles="OpenStreetMap")
    m.fit_bounds([[float(lat.min()), float(lon.min())], [float(lat.max()), float(lon.max())]])
    vehicles = sorted(legs["vehicle_id"].unique())
    color = {v: PALETTE[i % len(PALETTE)] for i, v in enumerate(vehicles)}
    legs = legs.reset_index(drop=True)
    if zone is not None:
        paths = driven_paths(zone, legs)
        _stops_layer(zone).add_to(m)
    else:
        paths = [straight(row) for _, row in legs.iterrows()]
    features = []
    for leg, (plat, plon, pt) in zip(legs.itertuples(index=False), paths, strict=True):
        kind = getattr(leg, "kind", "service")
        onboard = getattr(leg, "onboard_requests", None)
        features.append({
            "type": "Feature",
            "geometry": {"type": "LineString",
                         "coordinates": [[float(x), float(y)] for x, y in zip(plon, plat,
                                                                               strict=True)]},
            "properties": {
                "times": [_iso(date, t) for t in np.maximum.accumulate(pt)],
                "popup": f"vehicle {leg.vehicle_id}: {kind}"
                         + ("" if onboard is None else f", {onboard} request(s) on board"),
                "style": {"color": color[leg.vehicle_id], "weight": 4,
                          "dashArray": "6 6" if kind == "relocate" else None},
            },
        })
    TimestampedGeoJson(
        {"type": "FeatureCollection", "features": features},
        period="PT1M", duration="PT30M", transition_time=100, add_last_point=False,
        auto_play=False, loop=False, date_options="HH:mm", time_slider_drag_update=True,
    ).add_to(m)
    day = folium.FeatureGroup(name="whole day", show=False)
    for v, (plat, plon, _) in zip(legs["vehicle_id"], paths, strict=True):
        folium.PolyLine(list(zip(plat.tolist(), plon.tolist(), strict=True)), color=color[v],
                        weight=2, opacity=0.5, tooltip=f"vehicle {v}").add_to(day)
    day.add_to(m)
    folium.LayerControl(collapsed=False).add_to(m)
    legend = "".join(
        f'<div><span style="background:{color[v]};width:12px;height:12px;'
        f'display:inline-block;margin-right:4px"></span>vehicle {v}</div>' for v in vehicles
    )
    html = (f'<div style="position:fixed;top:10px;left:50px;z-index:9999;background:white;'
            f'padding:6px 10px;border:1px solid #888;font:13px sans-serif">'
            f"<b>{title}</b>{legend}<div>dashed: relocation</div></div>")
    m.get_root().html.add_child(folium.Element(html))  # type: ignore[attr-defined]
    return m


def _stops_layer(zone: Zone) -> folium.FeatureGroup:
    layer = folium.FeatureGroup(name="stops", show=True)
    idle = set(int(s) for s in zone.idle_stops)
    for s in range(zone.n_stops):
        folium.CircleMarker((float(zone.stop_lat[s]), float(zone.stop_lon[s])),
                            radius=6 if s in idle else 2, weight=2 if s in idle else 0,
                            color="#d62728" if s in idle else "#777", fill=True,
                            fill_opacity=0.3 if s in idle else 0.7,
                            tooltip=zone.stop_name[s] + (" (idle stop)" if s in idle else ""),
                            ).add_to(layer)
    return layer


def write_tracks_map(run_dir: str | Path, out: str | Path, *, title: str | None = None,
                     zone: Zone | None = None) -> Path:
    """Write the tracks map of the run in ``run_dir`` (its ``legs.parquet``) to ``out``."""
    run_dir = Path(run_dir)
    path = run_dir / "legs.parquet"
    if not path.is_file():
        raise InputError("no legs.parquet in the run directory", file=path)
    m = tracks_map(pd.read_parquet(path), title=title or run_dir.name, file=path, zone=zone)
    return atomic_write_text(out, m.get_root().render())
