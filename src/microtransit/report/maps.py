"""A map of one run's vehicle tracks with a time slider, one self-contained HTML file.

Built from a run's ``legs.parquet`` (docs/design.md §14), coloured by vehicle, dashed for
relocations. Given the run's zone, each leg follows the road path the vehicle drove
(rebuilt by :func:`microtransit.sim.tracks.driven_paths`, cut legs included) with a time
at every vertex, and the zone's roads and stops are drawn beneath, so the map reads
without tiles; without a zone a leg is a straight segment. A "whole day" layer shows
every leg; the time slider (a few lines of our own script on Leaflet, no plugin: folium's
``TimestampedGeoJson`` needs jQuery, jQuery UI and moment from CDNs) shows the last
``TRAIL_S`` of each vehicle's path and a dot where it is. The page inlines Leaflet
(:mod:`microtransit.base.offline`) and loads nothing; ``map.html#t=HH:MM`` opens it at a time.
"""

from __future__ import annotations

import datetime as dt
import html
import json
from pathlib import Path
from typing import Any

import folium
import numpy as np
import pandas as pd
from branca.element import MacroElement
from jinja2 import Template

from microtransit.base._atomic import atomic_write_text
from microtransit.base.offline import new_map, render
from microtransit.errors import InputError
from microtransit.sim.tracks import driven_paths, straight
from microtransit.zone.maps import roads_layer
from microtransit.zone.model import Zone

PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf")
LEG_COLUMNS = ("vehicle_id", "t_depart", "t_arrive", "from_lat", "from_lon", "to_lat", "to_lon")
DEFAULT_DATE = dt.date(2022, 8, 31)  # the paper's base day; only labels the slider
TRAIL_S = 1800  # the slider shows each vehicle's last 30 minutes of path
STEP_S = 60  # slider step and play step


class TimeSlider(MacroElement):
    """Draws the legs into two folium layers and drives the slider (see the module doc).

    ``data``: ``{"vehicles": [...], "colors": [...], "legs": [[vehicle index, dashed,
    popup, [[lat, lon, t], ...]], ...]}``, legs in departure order, ``t`` in seconds.
    """

    _template = Template("""
{% macro script(this, kwargs) %}
(function () {
  var map = {{ this._parent.get_name() }};
  var day = {{ this.day.get_name() }}, now = {{ this.now.get_name() }};
  var D = {{ this.data_json }}, TRAIL = {{ this.trail }}, STEP = {{ this.step }};
  var DATE = {{ this.date_json }};
  function at(p, T) {  // the position at time T on polyline p (T within its times)
    for (var k = 1; k < p.length; k++) {
      if (p[k][2] >= T) {
        var a = p[k - 1], b = p[k], w = b[2] > a[2] ? (T - a[2]) / (b[2] - a[2]) : 1;
        return [a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1])];
      }
    }
    return [p[p.length - 1][0], p[p.length - 1][1]];
  }
  function part(p, lo, hi) {  // the piece of p driven between times lo and hi
    var t0 = p[0][2], t1 = p[p.length - 1][2];
    if (hi < t0 || lo > t1) return [];
    var out = [at(p, Math.max(lo, t0))];
    for (var k = 0; k < p.length; k++) {
      if (p[k][2] > lo && p[k][2] < hi) out.push([p[k][0], p[k][1]]);
    }
    out.push(at(p, Math.min(hi, t1)));
    return out;
  }
  var byVehicle = D.vehicles.map(function () { return []; });
  var legs = D.legs.map(function (l) {
    var p = l[3], style = {color: D.colors[l[0]], dashArray: l[1] ? "6 6" : null};
    L.polyline(p.map(function (q) { return [q[0], q[1]]; }), L.extend({
      weight: 2, opacity: 0.4, className: "mt-day"}, style))
      .bindTooltip("vehicle " + D.vehicles[l[0]]).addTo(day);
    var leg = {p: p, line: L.polyline([], L.extend({weight: 5, className: "mt-now"}, style))
      .bindPopup(l[2]).addTo(now)};
    byVehicle[l[0]].push(leg);
    return leg;
  });
  var dots = D.vehicles.map(function (v, i) {
    return L.circleMarker(byVehicle[i][0].p[0].slice(0, 2), {
      radius: 6, weight: 2, color: "#fff", fillColor: D.colors[i], fillOpacity: 1,
      className: "mt-vehicle"}).bindTooltip("vehicle " + v).addTo(now);
  });
  var t0 = D.legs[0][3][0][2], t1 = t0;
  legs.forEach(function (g) { t1 = Math.max(t1, g.p[g.p.length - 1][2]); });
  var box = document.getElementById("mt-slider"), range = box.querySelector("input");
  var label = box.querySelector("span"), button = box.querySelector("button");
  range.min = STEP * Math.floor(t0 / STEP); range.max = STEP * Math.ceil(t1 / STEP);
  range.step = STEP;
  function hhmm(T) {
    var m = Math.floor(T / 60);
    return ("0" + Math.floor(m / 60)).slice(-2) + ":" + ("0" + m % 60).slice(-2);
  }
  function show(T) {
    legs.forEach(function (g) { g.line.setLatLngs(part(g.p, T - TRAIL, T)); });
    byVehicle.forEach(function (own, i) {  // where each vehicle is: on a leg, or parked
      var pos = own[0].p[0].slice(0, 2);
      own.forEach(function (g) { if (g.p[0][2] <= T) pos = at(g.p, T); });
      dots[i].setLatLng(pos);
    });
    label.textContent = (DATE ? DATE + " " : "") + hhmm(T);
  }
  var timer = null;
  function stop() { clearInterval(timer); timer = null; button.textContent = "\u25b6"; }
  button.onclick = function () {
    if (timer) { stop(); return; }
    if (+range.value >= +range.max) range.value = range.min;
    button.textContent = "\u275a\u275a";
    timer = setInterval(function () {
      range.value = +range.value + STEP; show(+range.value);
      if (+range.value >= +range.max) stop();
    }, 100);
  };
  range.oninput = function () { show(+range.value); };
  var h = /t=(\\d\\d?):(\\d\\d)/.exec(location.hash);
  range.value = h ? 3600 * h[1] + 60 * h[2] : range.min;
  show(+range.value);
})();
{% endmacro %}
""")

    def __init__(self, data: dict[str, Any], day: folium.FeatureGroup,
                 now: folium.FeatureGroup, date: dt.date | None) -> None:
        super().__init__()
        self._name = "TimeSlider"
        # "</" would end the script element early; JSON allows the escaped form.
        self.data_json = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
        self.date_json = json.dumps(None if date is None else date.isoformat())
        self.day, self.now = day, now
        self.trail, self.step = TRAIL_S, STEP_S


def tracks_map(legs: pd.DataFrame, *, title: str = "", date: dt.date | None = DEFAULT_DATE,
               file: str | Path | None = None, zone: Zone | None = None,
               tiles: bool = True) -> Any:
    """A ``folium.Map`` of vehicle tracks with a time slider (write it with
    :func:`write_tracks_map`, which inlines Leaflet).

    Parameters
    ----------
    legs
        A run's legs table (at least the columns in ``LEG_COLUMNS``; ``kind`` and
        ``onboard_requests`` are used when present).
    title
        Shown at the top of the map.
    date
        Labels the slider (None: the time alone).
    file
        Only used to name the source in errors.
    zone
        The run's zone: legs follow their road paths; its roads and stops are drawn.
    tiles
        Add the OpenStreetMap tiles (they need the network; the map reads without them).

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
    m = new_map(location=[float(lat.mean()), float(lon.mean())], zoom_start=13, tiles=tiles)
    m.fit_bounds([[float(lat.min()), float(lon.min())], [float(lat.max()), float(lon.max())]])
    vehicles = sorted(legs["vehicle_id"].unique())
    color = {v: PALETTE[i % len(PALETTE)] for i, v in enumerate(vehicles)}
    index = {v: i for i, v in enumerate(vehicles)}
    legs = legs.reset_index(drop=True)
    if zone is not None:
        paths = driven_paths(zone, legs)
        roads = roads_layer(zone)
        if roads is not None:
            roads.add_to(m)
        _stops_layer(zone).add_to(m)
    else:
        paths = [straight(row) for _, row in legs.iterrows()]
    data: dict[str, Any] = {"vehicles": [str(v) for v in vehicles],
                            "colors": [color[v] for v in vehicles], "legs": []}
    for leg, (plat, plon, pt) in zip(legs.itertuples(index=False), paths, strict=True):
        kind = getattr(leg, "kind", "service")
        onboard = getattr(leg, "onboard_requests", None)
        popup = (f"vehicle {leg.vehicle_id}: {kind}"
                 + ("" if onboard is None else f", {onboard} request(s) on board"))
        # 6 decimals of a degree: 0.1 m; times never run backwards along a leg
        points = [[round(float(a), 6), round(float(o), 6), round(float(t), 1)]
                  for a, o, t in zip(plat, plon, np.maximum.accumulate(pt), strict=True)]
        data["legs"].append([index[leg.vehicle_id], kind == "relocate", html.escape(popup),
                             points])
    day = folium.FeatureGroup(name="whole day", show=True)
    now = folium.FeatureGroup(name=f"time slider (last {TRAIL_S // 60} min)", show=True)
    day.add_to(m)
    now.add_to(m)
    m.add_child(TimeSlider(data, day, now, date))
    folium.LayerControl(collapsed=False).add_to(m)
    legend = "".join(
        f'<div><span style="background:{color[v]};width:12px;height:12px;'
        f'display:inline-block;margin-right:4px"></span>vehicle {html.escape(str(v))}</div>'
        for v in vehicles
    )
    box = "position:fixed;z-index:9999;background:white;border:1px solid #888;font:13px sans-serif"
    m.get_root().html.add_child(folium.Element(
        f'<div style="{box};top:10px;left:50px;padding:6px 10px">'
        f"<b>{html.escape(title)}</b>{legend}<div>dashed: relocation</div></div>"
        f'<div id="mt-slider" style="{box};bottom:28px;left:50px;right:50px;padding:4px 8px;'
        'display:flex;align-items:center;gap:8px"><button type="button" title="play/pause" '
        'style="width:3em">\u25b6</button><input type="range" style="flex:1" '
        'aria-label="time"><span style="min-width:9em"></span></div>'))
    return m
def _stops_layer(zone: Zone) -> folium.FeatureGroup:
    layer = folium.FeatureGroup(name="stops", show=True)
    idle = set(int(s) for s in zone.idle_stops)
    for s in range(zone.n_stops):
        folium.CircleMarker((float(zone.stop_lat[s]), float(zone.stop_lon[s])),
                            radius=6 if s in idle else 2, weight=2 if s in idle else 0,
                            color="#d62728" if s in idle else "#777", fill=True,
                            fill_opacity=0.3 if s in idle else 0.7, class_name="mt-stop",
                            tooltip=zone.stop_name[s] + (" (idle stop)" if s in idle else ""),
                            ).add_to(layer)
    return layer


def write_tracks_map(run_dir: str | Path, out: str | Path, *, title: str | None = None,
                     zone: Zone | None = None, tiles: bool = True) -> Path:
    """Write the tracks map of the run in ``run_dir`` (its ``legs.parquet``) to ``out``, one
    self-contained HTML file."""
    run_dir = Path(run_dir)
    path = run_dir / "legs.parquet"
    if not path.is_file():
        raise InputError("no legs.parquet in the run directory", file=path)
    m = tracks_map(pd.read_parquet(path), title=title or run_dir.name, file=path, zone=zone,
                   tiles=tiles, date=run_date(run_dir))
    return atomic_write_text(out, render(m))


def run_date(run_dir: str | Path) -> dt.date | None:
    """The date a run's slider shows: its scenario's ``day``; none for a request file
    (it may carry no date); else the base day of the zone's history (the paper's)."""
    from microtransit.config import Scenario
    from microtransit.errors import MicrotransitError

    try:
        scenario = Scenario.from_toml(Path(run_dir) / "config.toml")
    except MicrotransitError:
        return None
    if scenario.day:
        try:
            return dt.date.fromisoformat(scenario.day)
        except ValueError:
            return None
    return None if scenario.requests_file else DEFAULT_DATE
