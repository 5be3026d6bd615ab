"""A tiny synthetic data directory in the shared-data layout, for zone-building tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

LAT0, LON0 = 33.75, -84.30
DLAT = 200.0 / 111_195.0
DLON = 200.0 / (111_195.0 * np.cos(np.radians(LAT0)))
N = 6  # 6 x 6 street grid, 200 m blocks


def grid_latlon(r: float, c: float) -> tuple[float, float]:
    return LAT0 + r * DLAT, LON0 + c * DLON


def write_synthetic(root: Path) -> Path:
    """Write the files the catalog reads, for a 6 x 6 grid town."""
    osm = root / "atlanta_roads" / "city_of_atlanta_osm"
    osm.mkdir(parents=True)
    rows = ["osmid,y,x"]
    for r in range(N):
        for c in range(N):
            lat, lon = grid_latlon(r, c)
            rows.append(f"{1000 + r * N + c},{lat:.8f},{lon:.8f}")
    (osm / "nodes.csv").write_text("\n".join(rows) + "\n")
    edges = ["u,v,length"]
    for r in range(N):
        for c in range(N):
            u = 1000 + r * N + c
            for rr, cc in ((r + 1, c), (r, c + 1)):
                if rr < N and cc < N:
                    v = 1000 + rr * N + cc
                    edges += [f"{u},{v},200.0", f"{v},{u},200.0"]
    edges.append("1000,1001,250.0")  # a longer parallel edge: the shorter one is kept
    (osm / "edges.csv").write_text("\n".join(edges) + "\n")
    gdot = root / "atlanta_roads" / "gdot_functional_class"
    gdot.mkdir(parents=True)
    # an arterial along grid row 2 (class 4) and an interstate crossing it diagonally
    art = [list(grid_latlon(2, c / 2)[::-1]) for c in range(2 * N - 1)]
    hwy = [list(grid_latlon(-0.5, -0.5)[::-1]), list(grid_latlon(5.5, 5.3)[::-1])]
    feats = [
        {"type": "Feature", "properties": {"F_SYSTEM": 4},
         "geometry": {"type": "LineString", "coordinates": art}},
        {"type": "Feature", "properties": {"F_SYSTEM": 1},
         "geometry": {"type": "LineString", "coordinates": hwy}},
    ]
    for county in ("DeKalb", "Fulton"):
        (gdot / f"{county}.geojson").write_text(
            json.dumps({"type": "FeatureCollection", "features": feats}))
    gtfs = root / "marta_gtfs"
    gtfs.mkdir()
    st = ["stop_id,stop_name,stop_lat,stop_lon,location_type,parent_station"]
    off = 5.0 / 111_195.0  # 5 m north of a street
    for k, (r, c) in enumerate([(1, 1.5), (3, 2.5), (4, 3.3)]):
        lat, lon = grid_latlon(r, c)
        st.append(f"b{k},BUS {k},{lat + off:.8f},{lon:.8f},,")
    lat, lon = grid_latlon(2, 4)
    st.append(f"P1,TEST STATION,{lat:.8f},{lon:.8f},1,")
    st.append(f"P1a,TEST STATION - BAY A,{lat + off:.8f},{lon + 2 * off:.8f},,P1")
    st.append(f"P1b,TEST STATION - BAY B,{lat - off:.8f},{lon + 2 * off:.8f},,P1")
    lat, lon = grid_latlon(3.5, 1.5)  # mid-block, 100 m from every street
    st.append(f"x1,OFF ROAD,{lat:.8f},{lon:.8f},,")
    lat, lon = grid_latlon(9, 9)  # outside the polygon
    st.append(f"far,FAR AWAY,{lat:.8f},{lon:.8f},,")
    (gtfs / "stops.txt").write_text("\n".join(st) + "\n")
    zones = root / "zones"
    zones.mkdir()
    corners = [grid_latlon(0.5, 0.5), grid_latlon(0.5, 4.5), grid_latlon(4.5, 4.5),
               grid_latlon(4.5, 0.5)]
    ring = [[lon, lat] for lat, lon in corners] + [[corners[0][1], corners[0][0]]]
    hint_lat, hint_lon = grid_latlon(2, 4)
    zf = []
    for name in ("west-atlanta", "belvedere"):
        zf.append({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring]},
                   "properties": {"zone": name, "target_total_stops": 12,
                                  "target_existing_marta_stops": 5, "target_idle_stops": 2,
                                  "idle_stop_hints": [
                                      {"name": "station", "lat": hint_lat, "lon": hint_lon},
                                      {"name": "corner", "lat": corners[0][0],
                                       "lon": corners[0][1]}]}})
    (zones / "marta_reach_zones.geojson").write_text(
        json.dumps({"type": "FeatureCollection", "features": zf}))
    nyc = root / "nyc_midtown_taxi"
    nyc.mkdir()
    pts = [(40.75, -73.99), (40.751, -73.99), (40.751, -73.988), (40.75, -73.988)]
    (nyc / "stop_nodes.csv").write_text(
        "osm_node,lat,lon,stops_csv_row\n"
        + "".join(f"{10 + k},{a},{b},{k}\n" for k, (a, b) in enumerate(pts)))
    tt, dd = [], []
    for i in range(4):
        for j in range(4):
            t = 0.0 if i == j else 30.0 * (abs(i - j) + 1)
            tt.append(f"{10 + i}\t{10 + j}\t{t}")
            dd.append(f"{10 + i}\t{10 + j}\t{t * 8}")
    (nyc / "TravelTimesDAR.txt").write_text("\n".join(tt) + "\n")
    (nyc / "TravelDistancesDAR.txt").write_text("\n".join(dd) + "\n")
    return root


@pytest.fixture
def synth_data(tmp_path: Path) -> Path:
    return write_synthetic(tmp_path / "data")


@pytest.fixture
def cache_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    path = tmp_path / "cache"
    monkeypatch.setenv("MICROTRANSIT_CACHE", str(path))
    return path
