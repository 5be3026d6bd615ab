"""The operator console (docs/service.md "Operator console"): ``/console``, a live map.

One self-contained page (Leaflet inlined from ``microtransit/vendor/leaflet``, no tiles,
nothing from the network) that draws the zone's service area and stops, then polls
``/console/state.json`` every :data:`POLL_MS` milliseconds and redraws: each vehicle at
its position with a line through its next stops, each open request at its pickup stop
(pending red, assigned amber) with its wait so far, and the day's KPIs. The page and its
data are for operators: with tokens in the store the guard asks for an operator token,
in the ``Authorization`` header or in the ``mt_token`` cookie that ``POST /console/login``
sets (HttpOnly, SameSite=Strict; read requests only).
"""

from __future__ import annotations

import html
import json
import math
import time
from typing import Any
from urllib.parse import parse_qs

from fastapi import APIRouter, Depends, Request
from fastapi.responses import HTMLResponse, JSONResponse, Response

from microtransit.base.offline import leaflet_css, leaflet_js
from microtransit.service.api import service
from microtransit.service.auth import COOKIE
from microtransit.service.core import Service
from microtransit.zone.area import service_area

router = APIRouter()

#: How often the page asks for the state, milliseconds.
POLL_MS = 2000
#: Next stops drawn per vehicle.
NEXT_STOPS = 4


def _clock(t: float) -> str:
    s = int(t)
    return f"{s // 3600:02d}:{s % 3600 // 60:02d}:{s % 60:02d}"


def zone_view(svc: Service) -> dict[str, Any]:
    """The zone as the page draws it: its name, service area and stops."""
    import shapely

    zone = svc.zone
    area = json.loads(shapely.to_geojson(service_area(zone)))
    return {"zone": zone.name, "area": area,
            "stops": [[round(float(la), 6), round(float(lo), 6), sid] for la, lo, sid in
                      zip(zone.stop_lat, zone.stop_lon, zone.stop_id, strict=True)]}


def console_state(svc: Service) -> dict[str, Any]:
    """Vehicles (position, load, next stops), open requests (pickup, wait so far) and
    KPIs at the service's clock, read under its lock."""
    state = svc.state()
    with svc.lock:
        eng, zone, now = svc.engine, svc.zone, svc.now
        vehicles = []
        for v in eng.vehicles:
            if v.drive is not None:
                d = v.drive
                pos = d.position(min(max(now, d.t0), d.t_arrive))
                lat, lon = pos.lat, pos.lon
            else:
                lat, lon = float(zone.stop_lat[v.stop]), float(zone.stop_lon[v.stop])
            nxt = []
            for x in v.plan[:NEXT_STOPS]:
                s = eng.requests.stop_of(x)
                nxt.append([round(float(zone.stop_lat[s]), 6), round(float(zone.stop_lon[s]), 6),
                            zone.stop_id[s], "pickup" if x.pickup else "dropoff", x.request])
            vehicles.append({"id": v.vid, "lat": round(float(lat), 6),
                             "lon": round(float(lon), 6), "load": v.load,
                             "onboard": len(v.onboard), "next": nxt,
                             "status": "busy" if v.plan or v.onboard else "idle"})
        requests = []
        for r in state["open_requests"]:
            n = int(r["id"])
            if n >= eng.n or r["status"] == "onboard":
                continue
            s = int(eng.requests.pickup[n])
            requests.append({"id": n, "request_id": r["request_id"], "status": r["status"],
                             "vehicle": r["vehicle"], "stop": zone.stop_id[s],
                             "lat": round(float(zone.stop_lat[s]), 6),
                             "lon": round(float(zone.stop_lon[s]), 6),
                             "wait_s": max(0.0, now - float(eng.requests.t_request[n])),
                             "eta_pickup_s": r.get("eta_pickup_s")})
    kpis = dict(state["kpis"])
    kpis["vehicles_busy"] = sum(v["status"] == "busy" for v in vehicles)
    waits = [r["wait_s"] for r in requests]
    kpis["open_wait_max_s"] = max(waits) if waits else None
    # when the service read this, by its own clocks: the day's (virtual or wall) and the
    # server's local time (a browser's clock says nothing of either)
    return {"t": now, "clock": _clock(now), "clock_kind": svc.clock,
            "read_at": time.strftime("%H:%M:%S"), "vehicles": vehicles, "requests": requests,
            "kpis": {k: (None if isinstance(v, float) and math.isnan(v) else v)
                     for k, v in kpis.items()}}


@router.get("/console/zone.json")
def get_zone(svc: Service = Depends(service)) -> JSONResponse:
    """The zone the console draws."""
    return JSONResponse(zone_view(svc))


@router.get("/console/state.json")
def get_console_state(svc: Service = Depends(service)) -> JSONResponse:
    """What the console draws now."""
    return JSONResponse(console_state(svc))


@router.post("/console/login")
async def login(request: Request) -> Response:
    """Keep an operator token (the form's ``token``) in the ``mt_token`` cookie and go to
    the console (the guard checks the token on every request that carries it)."""
    form = parse_qs((await request.body()).decode("utf-8", "replace"))
    token = (form.get("token") or [""])[0].strip()
    if not token:
        return HTMLResponse(LOGIN_PAGE, status_code=400)
    reply = Response(status_code=303, headers={"location": "/console"})
    reply.set_cookie(COOKIE, token, httponly=True, samesite="strict", path="/")
    return reply


@router.get("/console", response_class=HTMLResponse)
def console(svc: Service = Depends(service)) -> HTMLResponse:
    """The console page."""
    return HTMLResponse(page(svc.zone.name))


def page(title: str) -> str:
    """The console's HTML: Leaflet and the page's script inlined."""
    return (_PAGE.replace("%TITLE%", html.escape(title))
            .replace("%LEAFLET_CSS%", leaflet_css()).replace("%LEAFLET_JS%", leaflet_js())
            .replace("%POLL_MS%", str(POLL_MS)))


#: A login form, served with 401 on /console when the guard finds no operator token.
LOGIN_PAGE = """<!DOCTYPE html><html><head><meta charset="utf-8"><title>microtransit console
</title></head><body style="font-family:sans-serif;margin:3em">
<h1>microtransit console</h1><p>An operator token is needed.</p>
<form method="post" action="/console/login"><input name="token" size="60"
 placeholder="mt_..." autocomplete="off"> <button>Open the console</button></form>
</body></html>"""

_PAGE = r"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>%TITLE% - microtransit console</title>
<style>%LEAFLET_CSS%</style>
<style>
html,body{margin:0;height:100%;font:13px/1.35 sans-serif;color:#222}
#wrap{display:flex;height:100%}
#map{flex:1;background:#f4f4f0}
#side{width:330px;overflow:auto;padding:10px 12px;border-left:1px solid #ccc;background:#fff}
h1{font-size:16px;margin:0 0 4px} h2{font-size:13px;margin:12px 0 4px}
table{border-collapse:collapse;width:100%} td,th{padding:2px 4px;text-align:left}
tr:nth-child(even){background:#f3f3f3} .num{text-align:right}
#clock{font-size:22px;font-weight:bold} #status{color:#777}
.legend span{display:inline-block;width:10px;height:10px;border-radius:5px;margin:0 4px 0 8px}
</style></head>
<body><div id="wrap"><div id="map"></div><div id="side">
<h1>%TITLE%</h1><div id="clock">--:--:--</div><div id="status">connecting</div>
<div class="legend"><span style="background:#1f4e79"></span>vehicle
<span style="background:#d62728"></span>pending
<span style="background:#ff9f1c"></span>assigned</div>
<h2>Today</h2><table id="kpis"></table>
<h2>Open requests</h2><table id="requests"><thead><tr><th>id</th><th>stop</th><th>status</th>
<th class="num">wait</th></tr></thead><tbody></tbody></table>
<h2>Vehicles</h2><table id="vehicles"><thead><tr><th>id</th><th>load</th><th>next stops</th>
</tr></thead><tbody></tbody></table>
</div></div>
<script>%LEAFLET_JS%</script>
<script>
"use strict";
var map = L.map("map", {preferCanvas: false, zoomSnap: 0.25});
var layers = {vehicles: L.layerGroup().addTo(map), requests: L.layerGroup().addTo(map),
              next: L.layerGroup().addTo(map)};
function mins(s) { return s == null ? "-" : (s / 60).toFixed(1) + " min"; }
function esc(s) { return String(s).replace(/[&<>"]/g, function (c) {
  return {"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;"}[c]; }); }
function rows(id, list) {
  document.querySelector("#" + id + " tbody").innerHTML = list.join("");
}
function drawZone(z) {
  // the view first: Leaflet draws vector layers only on a map that has one
  var area = L.geoJSON(z.area, {style: {color: "#444", weight: 2, fill: true,
    fillOpacity: 0.04, className: "mt-area"}});
  map.fitBounds(area.getBounds(), {padding: [12, 12]});
  area.addTo(map);
  z.stops.forEach(function (s) {
    L.circleMarker([s[0], s[1]], {radius: 2, color: "#888", weight: 1, fillOpacity: 0.6,
      className: "mt-stop"}).bindTooltip(esc(s[2])).addTo(map);
  });
}
function draw(st) {
  layers.vehicles.clearLayers(); layers.requests.clearLayers(); layers.next.clearLayers();
  st.requests.forEach(function (r) {
    L.circleMarker([r.lat, r.lon], {radius: 7, weight: 2, fillOpacity: 0.8,
      color: r.status === "pending" ? "#d62728" : "#ff9f1c", className: "mt-request"})
      .bindTooltip("request " + r.id + " (" + esc(r.status) + "), waiting " + mins(r.wait_s))
      .addTo(layers.requests);
  });
  st.vehicles.forEach(function (v) {
    if (v.next.length) {
      var pts = [[v.lat, v.lon]].concat(v.next.map(function (n) { return [n[0], n[1]]; }));
      L.polyline(pts, {color: "#1f4e79", weight: 2, dashArray: "4 4", opacity: 0.7,
        className: "mt-next"}).addTo(layers.next);
    }
    L.circleMarker([v.lat, v.lon], {radius: 8, weight: 2, color: "#fff", fillColor: "#1f4e79",
      fillOpacity: 1, className: "mt-vehicle"})
      .bindTooltip("vehicle " + v.id + ": " + v.load + " on board").addTo(layers.vehicles);
  });
  document.getElementById("clock").textContent = st.clock;
  var k = st.kpis;
  document.getElementById("kpis").innerHTML = [
    ["requests", k.requests], ["completed", k.completed], ["open", k.open],
    ["mean wait (completed)", mins(k.wait_mean_s)], ["longest open wait", mins(k.open_wait_max_s)],
    ["vehicles busy", k.vehicles_busy + " / " + st.vehicles.length]
  ].map(function (r) { return "<tr><td>" + r[0] + "</td><td class=num>" + esc(r[1]) +
    "</td></tr>"; }).join("");
  rows("requests", st.requests.map(function (r) {
    return "<tr><td>" + r.id + "</td><td>" + esc(r.stop) + "</td><td>" + esc(r.status) +
      "</td><td class=num>" + mins(r.wait_s) + "</td></tr>"; }));
  rows("vehicles", st.vehicles.map(function (v) {
    return "<tr><td>" + v.id + "</td><td>" + v.load + "</td><td>" +
      esc(v.next.map(function (n) { return n[2]; }).join(", ") || "idle") + "</td></tr>"; }));
  document.body.dataset.updated = String(st.t);
  document.body.dataset.vehicles = String(st.vehicles.length);
  document.body.dataset.requests = String(st.requests.length);
}
function poll() {
  fetch("/console/state.json", {credentials: "same-origin"}).then(function (r) {
    if (!r.ok) throw new Error("HTTP " + r.status);
    return r.json();
  }).then(function (st) {
    draw(st);
    document.getElementById("status").textContent = "updated at " + st.clock + " (" +
      st.clock_kind + " clock; server time " + st.read_at + ")";
  }).catch(function (e) {
    document.getElementById("status").textContent = "no update: " + e.message;
  }).finally(function () { setTimeout(poll, %POLL_MS%); });
}
fetch("/console/zone.json", {credentials: "same-origin"}).then(function (r) { return r.json(); })
  .then(function (z) { drawZone(z); poll(); });
</script></body></html>
"""
