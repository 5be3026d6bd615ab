"""An agency's own zone from a TOML spec: build, cache, bad specs, CLI, one simulated day."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from microtransit.config import Scenario
from microtransit.demand import Demand
from microtransit.errors import InputError
from microtransit.sim import simulate
from microtransit.zone import ZoneParams, build_zone, cache_path, load_zone
from microtransit.zone.custom import build_custom_zone, is_spec_path, read_custom_spec
from microtransit.zone.network import haversine_m

LAT0, LON0 = 33.70, -84.40
DLAT = 150.0 / 111_195.0
DLON = 150.0 / (111_195.0 * np.cos(np.radians(LAT0)))
N = 5  # a 5 x 5 street grid with 150 m blocks


def at(r: float, c: float) -> tuple[float, float]:
    return LAT0 + r * DLAT, LON0 + c * DLON


def write_osm(path: Path) -> None:
    """Rows are two-way streets (row 2 a secondary road), columns one-way alternately,
    plus a footway that must not be driven."""
    nodes = [f'  <node id="{1 + r * N + c}" lat="{at(r, c)[0]:.7f}" lon="{at(r, c)[1]:.7f}"/>'
             for r in range(N) for c in range(N)]
    ways = []
    for r in range(N):
        refs = "".join(f'<nd ref="{1 + r * N + c}"/>' for c in range(N))
        hw = "secondary" if r == 2 else "residential"
        ways.append(f'  <way id="{100 + r}">{refs}<tag k="highway" v="{hw}"/></way>')
    for c in range(N):
        refs = "".join(f'<nd ref="{1 + r * N + c}"/>' for r in range(N))
        ways.append(f'  <way id="{200 + c}">{refs}<tag k="highway" v="residential"/></way>')
    ways.append('  <way id="300"><nd ref="1"/><nd ref="25"/><tag k="highway" v="footway"/></way>')
    path.write_text('<?xml version="1.0" encoding="UTF-8"?>\n<osm version="0.6">\n'
                    + "\n".join(nodes + ways) + "\n</osm>\n")


def square(r0: float, c0: float, r1: float, c1: float) -> list[list[float]]:
    corners = [at(r0, c0), at(r0, c1), at(r1, c1), at(r1, c0), at(r0, c0)]
    return [[lon, lat] for lat, lon in corners]


def write_town(root: Path, *, target: int = 10) -> Path:
    """A spec with relative paths: polygon, GTFS stops (3 bus, 1 station with 2 bays, 1 outside),
    an OSM extract, two idle-stop hints and one parameter override."""
    (root / "gtfs").mkdir(parents=True)
    write_osm(root / "area.osm")
    (root / "service_area.geojson").write_text(json.dumps({
        "type": "FeatureCollection", "features": [
            {"type": "Feature", "properties": {"name": "service area"},
             "geometry": {"type": "Polygon", "coordinates": [square(0.5, 0.5, 3.5, 3.5)]}}]}))
    off = 4.0 / 111_195.0  # 4 m off the street: snapped, no access link
    rows = ["stop_id,stop_name,stop_lat,stop_lon,location_type,parent_station"]
    for k, (r, c) in enumerate([(1, 1.5), (2, 2.5), (3, 1.2)]):
        lat, lon = at(r, c)
        rows.append(f"b{k},Bus {k},{lat + off:.7f},{lon:.7f},,")
    lat, lon = at(1, 3)
    rows.append(f"S,Rail Station,{lat:.7f},{lon:.7f},1,")
    rows.append(f"S1,Rail Station bay 1,{lat + off:.7f},{lon + off:.7f},,S")
    rows.append(f"S2,Rail Station bay 2,{lat - off:.7f},{lon + off:.7f},,S")
    lat, lon = at(4.5, 4.5)
    rows.append(f"out,Outside,{lat:.7f},{lon:.7f},,")
    (root / "gtfs" / "stops.txt").write_text("\n".join(rows) + "\n")
    h1, h2 = at(1, 3), at(3, 3)
    spec = root / "my-zone.toml"
    spec.write_text(f"""name = "my-town"
polygon = "service_area.geojson"
stops = "gtfs/stops.txt"
target_total_stops = {target}
idle_stops = [
  {{name = "Station", lat = {h1[0]}, lon = {h1[1]}}},
  {{name = "Depot", lat = {h2[0]}, lon = {h2[1]}}},
]
[network]
osm_xml = "area.osm"
[params]
congestion_b = 1.5
""")
    return spec


@pytest.fixture
def town(tmp_path: Path) -> Path:
    return write_town(tmp_path / "town")


@pytest.fixture
def cache_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    path = tmp_path / "cache"
    monkeypatch.setenv("MICROTRANSIT_CACHE", str(path))
    return path


def test_custom_zone_counts_idle_stops_and_reachability(town: Path) -> None:
    z = build_custom_zone(town)
    assert z.name == "my-town"
    assert z.n_stops == 10
    kinds = list(z.stop_kind)
    assert (kinds.count("bus"), kinds.count("station"), kinds.count("new")) == (3, 1, 6)
    assert z.meta["merged_station_rows"] == 3
    assert z.meta["access_links"] == 0
    assert "Outside" not in z.stop_name
    station = z.stop_name.index("Rail Station")
    # idle stops: for each hint in order, the nearest stop not yet taken (brute force)
    spec = read_custom_spec(town)
    expected: list[int] = []
    for _, lat, lon in spec.idle_hints:
        d = [np.inf if k in expected else
             float(haversine_m(z.stop_lat[k], z.stop_lon[k], lat, lon)) for k in range(10)]
        expected.append(int(np.argmin(d)))
    assert list(z.idle_stops) == expected
    assert expected[0] == station
    # every stop reaches every stop, at the spec's congestion
    off = ~np.eye(10, dtype=bool)
    assert np.all(np.isfinite(z.time_s))
    assert np.all(z.time_s[off] > 0)
    assert z.congestion_b == 1.5
    assert np.allclose(z.time_s, 1.5 * z.ff_s)
    # new stops lie inside the polygon, on the drivable roads (the footway is not a road)
    import shapely

    new = np.array(kinds) == "new"
    assert shapely.contains_xy(z.polygon, z.stop_lon[new], z.stop_lat[new]).all()
    assert z.graph is not None
    assert z.graph.n_nodes < 40
    # same inputs, same zone
    z2 = build_zone(str(town))
    assert np.array_equal(z2.ff_s, z.ff_s)
    assert z2.stop_id == z.stop_id


def test_without_stops_and_with_csv_network(tmp_path: Path) -> None:
    spec = write_town(tmp_path / "t", target=6)
    rows, edges = ["osmid,y,x"], ["u,v,length"]
    for r in range(N):
        for c in range(N):
            rows.append(f"{r * N + c},{at(r, c)[0]:.7f},{at(r, c)[1]:.7f}")
            for rr, cc in ((r + 1, c), (r, c + 1)):
                if rr < N and cc < N:
                    edges += [f"{r * N + c},{rr * N + cc},150", f"{rr * N + cc},{r * N + c},150"]
    (spec.parent / "nodes.csv").write_text("\n".join(rows) + "\n")
    (spec.parent / "edges.csv").write_text("\n".join(edges) + "\n")
    text = spec.read_text().replace('stops = "gtfs/stops.txt"\n', "")
    text = text.replace('osm_xml = "area.osm"', 'nodes_csv = "nodes.csv"\nedges_csv = "edges.csv"')
    spec.write_text(text)
    z = build_custom_zone(spec)
    assert z.stop_kind == ("new",) * 6
    # all local streets at 40.2 km/h: 150 m blocks are 13.43 s free flow; grid distances
    off = ~np.eye(6, dtype=bool)
    assert np.allclose(z.ff_s[off] / z.dist_m[off], 3.6 / 40.2)
    assert np.allclose(z.dist_m % 150.0, 0.0, atol=1e-6)


def test_cache_reused_and_invalidated(town: Path, cache_tmp: Path,
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    path = cache_path(str(town))
    assert path.parent == cache_tmp
    assert path.name.startswith("zone-my-town-")
    z = load_zone(str(town))
    assert path.is_file()

    def no_build(*a: object, **k: object) -> None:
        raise AssertionError("rebuilt")

    monkeypatch.setattr("microtransit.zone.cache.build_zone", no_build)
    monkeypatch.chdir(cache_tmp)  # relative paths resolve against the spec, not the cwd
    again = load_zone(town)
    assert again.stop_id == z.stop_id
    assert np.array_equal(again.time_s, z.time_s)
    os.utime(town, ns=(1, 1))  # the spec counts by content: touching it changes nothing
    assert cache_path(town) == path
    monkeypatch.undo()
    # a referenced file changes: a new key, and the rebuilt zone sees the change
    stops = town.parent / "gtfs" / "stops.txt"
    lat, lon = 33.70 + 2 * DLAT, -84.40 + 1.2 * DLON
    stops.write_text(stops.read_text() + f"b9,Bus 9,{lat:.7f},{lon:.7f},,\n")
    assert cache_path(town) != path
    z3 = load_zone(town)
    assert "Bus 9" in z3.stop_name
    assert z3.n_stops == 10
    # the spec's content and the parameters are part of the key
    assert cache_path(town, params=ZoneParams(congestion_b=2.0)) != cache_path(town)
    assert load_zone(town, params=ZoneParams(congestion_b=2.0)).congestion_b == 2.0
    p3 = cache_path(town)
    town.write_text(town.read_text().replace("congestion_b = 1.5", "congestion_b = 1.4"))
    assert cache_path(town) != p3


def _spec_with(town: Path, old: str, new: str) -> Path:
    text = town.read_text()
    assert old in text
    town.write_text(text.replace(old, new))
    return town


@pytest.mark.parametrize(("old", "new", "field"), [
    ('name = "my-town"\n', "", "name"),
    ('name = "my-town"', 'name = "belvedere"', "name"),
    ('name = "my-town"', 'name = "my town/x"', "name"),
    ('polygon = "service_area.geojson"', 'polygon = "nowhere.geojson"', "polygon"),
    ('stops = "gtfs/stops.txt"', 'stops = "gtfs/none.txt"', "stops"),
    ("target_total_stops = 10", 'target_total_stops = "ten"', "target_total_stops"),
    ("target_total_stops = 10", "target_total_stops = 1", "idle_stops"),
    ('{name = "Station", lat = ', '{name = "Station", lat = "N"}, {lat = ', "idle_stops[0].lat"),
    ('{name = "Depot", lat', '{nam = "Depot", lat', "idle_stops[1].nam"),
    ('osm_xml = "area.osm"', 'osm_pbf = "area.osm"', "network.osm_pbf"),
    ('osm_xml = "area.osm"', 'osm = "gtfs/stops.txt"', "network.osm"),  # not an extract
    ('osm_xml = "area.osm"', 'osm = "area.osm"\nosm_xml = "area.osm"', "network"),
    ('osm_xml = "area.osm"', 'nodes_csv = "area.osm"', "network.edges_csv"),
    ('osm_xml = "area.osm"', 'osm_xml = 3', "network.osm_xml"),
    ("congestion_b = 1.5", "congestion_b = -1.0", "params.congestion_b"),
    ("congestion_b = 1.5", 'congestion_b = "fast"', "params.congestion_b"),
    ("congestion_b = 1.5", "conjestion_b = 1.5", "params.conjestion_b"),
    ("[params]", "colour = 3\n[params]", "colour"),
])
def test_bad_spec_names_the_field(town: Path, old: str, new: str, field: str) -> None:
    if field == "colour":  # a top-level key must come before the first table
        town.write_text("colour = 3\n" + town.read_text())
    else:
        _spec_with(town, old, new)
    with pytest.raises(InputError) as info:
        build_custom_zone(town)
    assert (info.value.file, info.value.field) == (str(town), field), str(info.value)


def test_bad_geometry_no_road_and_too_many_stops(town: Path) -> None:
    poly = town.parent / "service_area.geojson"
    # a polygon 1 km east of the streets: no road inside it
    far = [[lon + 0.02, lat] for lon, lat in square(0.5, 0.5, 3.5, 3.5)]
    poly.write_text(json.dumps({"type": "Polygon", "coordinates": [far]}))
    with pytest.raises(InputError) as info:
        build_custom_zone(town)
    assert (info.value.file, info.value.field) == (str(town), "polygon")
    assert "no road" in str(info.value)
    # a Feature with a LineString: the polygon file itself is at fault
    poly.write_text(json.dumps({"type": "Feature", "geometry": {
        "type": "LineString", "coordinates": [[-84.4, 33.7], [-84.39, 33.71]]}}))
    with pytest.raises(InputError) as info:
        build_custom_zone(town)
    assert (info.value.file, info.value.field) == (str(poly), "geometry")
    # a bare Polygon geometry is fine; 9 road nodes inside cannot hold 4 + 40 new stops
    poly.write_text(json.dumps({"type": "Polygon", "coordinates": [square(0.5, 0.5, 3.5, 3.5)]}))
    _spec_with(town, "target_total_stops = 10", "target_total_stops = 44")
    with pytest.raises(InputError) as info:
        build_custom_zone(town)
    assert (info.value.file, info.value.field) == (str(town), "target_total_stops")


def test_is_spec_path_keeps_builtin_names() -> None:
    assert is_spec_path("my-zone.toml")
    assert is_spec_path(Path("a/B.TOML"))
    assert not is_spec_path("belvedere")
    assert not is_spec_path("zone.toml.bak")
    with pytest.raises(InputError, match="unknown zone"):
        load_zone("mars")


def test_cli_zone_show_spec_and_bad_spec(town: Path, cache_tmp: Path, tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    load_zone(town)  # the subprocess loads it from the shared cache directory
    html = tmp_path / "m.html"
    proc = subprocess.Popen([sys.executable, "-m", "microtransit.cli", "zone", "show",
                             str(town), "--map", str(html)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ})
    # meanwhile, a bad spec through the same entry point, in this process
    from microtransit.cli import main

    bad = write_town(tmp_path / "bad")
    bad.write_text(bad.read_text().replace("target_total_stops = 10\n", ""))
    monkeypatch.setattr(sys, "argv", ["microtransit", "zone", "show", str(bad)])
    with pytest.raises(SystemExit) as info:
        main()
    assert info.value.code == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert "Traceback" not in err
    assert str(bad) in lines[0]
    assert "field 'target_total_stops': missing field" in lines[0]
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert "zone my-town" in out
    assert "new virtual stops" in out
    assert "Rail Station" in html.read_text()


def test_one_day_on_the_custom_zone(town: Path, cache_tmp: Path, check_sound) -> None:
    zone = load_zone(town)
    h = 3600.0
    # four trips between hand-picked stops, two of them close in time and space
    ids = list(zone.stop_id)
    station = ids.index("S")
    new = [k for k, kind in enumerate(zone.stop_kind) if kind == "new"]
    pick = [ids.index("b0"), new[0], ids.index("b2"), station]
    drop = [station, ids.index("b1"), station, new[3]]
    demand = Demand(zone.name, ("r1", "r2", "r3", "r4"), ("u1", "u2", "u3", "u1"),
                    np.array([1, 2, 1, 1]), np.array(pick), np.array(drop),
                    np.array([6 * h + 300, 6 * h + 320, 6 * h + 900, 6 * h + 2400]),
                    ("station", "direct", "station", "station"))
    scenario = Scenario(zone=str(town), fleet=2, sfl="III", service_start_s=6 * h,
                        service_end_s=7 * h)
    result = simulate(zone, demand, scenario)
    trips = result.trips.set_index("request_id")
    check_sound(zone, demand, result)
    assert result.summary["requests"] == 4
    assert result.summary["users"] == 5
    assert trips["t_dropoff"].notna().all()
    assert (trips["t_pickup"] >= trips["t_request"]).all()
    # nobody rides faster than the zone's direct time
    direct = zone.time_s[np.array(pick), np.array(drop)]
    ride = (trips.loc[["r1", "r2", "r3", "r4"], "t_dropoff"]
            - trips.loc[["r1", "r2", "r3", "r4"], "t_pickup"]).to_numpy()
    assert np.all(ride >= direct - 1e-6)


def test_example_spec_builds_and_runs(cache_tmp: Path, check_sound) -> None:
    from microtransit.sim import run_scenario
    from microtransit.sim.run import scenario_demand

    root = Path(__file__).resolve().parents[2] / "examples" / "my-zone"
    z = load_zone(root / "my-zone.toml")
    kinds = list(z.stop_kind)
    assert (z.n_stops, kinds.count("bus"), kinds.count("station"), kinds.count("new")) == \
        (24, 8, 1, 15)
    assert z.stop_name[int(z.idle_stops[0])] == "Central Station"
    scenario = Scenario(zone=str(root / "my-zone.toml"), fleet=3, sfl="III",
                        requests_file=str(root / "my-day.csv"))
    result = run_scenario(scenario)
    check_sound(z, scenario_demand(scenario, z), result)
    assert result.summary["requests"] == 12
    assert result.trips["t_dropoff"].notna().all()
