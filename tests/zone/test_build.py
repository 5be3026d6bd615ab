"""Zone building on a tiny synthetic data directory: counts, cache, bad input, CLI."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import shapely
from typer.testing import CliRunner

from microtransit.cli import app
from microtransit.errors import InputError
from microtransit.zone import ZONE_NAMES, ZoneParams, build_zone, cache_path, load_zone
from microtransit.zone.maps import write_zone_map
from microtransit.zone.osm import read_osm_extract

HERE = Path(__file__).parent


@pytest.mark.parametrize("name", ["west-atlanta", "belvedere"])
def test_synthetic_zone_counts(synth_data: Path, name: str) -> None:
    z = build_zone(name, data_dir=synth_data)
    kinds = list(z.stop_kind)
    assert z.n_stops == 12
    assert kinds.count("station") == 1  # parent and two bays merged into one stop
    assert kinds.count("bus") == 4  # three on streets, one mid-block; "far" is outside
    assert kinds.count("new") == 7
    assert "far" not in z.stop_id
    st = z.stop_index["P1"]
    assert z.stop_name[st] == "TEST STATION"
    assert int(np.sum(z.access_m > 0)) == 1
    assert z.access_m[z.stop_index["x1"]] == pytest.approx(100 * 1.3, rel=0.01)
    assert z.idle_stops[0] == st
    assert len(z.idle_stops) == 2
    assert np.all(np.isfinite(z.time_s))
    assert np.all(z.time_s[~np.eye(z.n_stops, dtype=bool)] > 0)
    # every stop sits inside the polygon; on-street stops are on a street line
    assert shapely.contains_xy(z.polygon, z.stop_lon, z.stop_lat).all()


def test_synthetic_matrix_zone(synth_data: Path) -> None:
    z = build_zone("nyc-midtown", data_dir=synth_data, params=ZoneParams(matrix_idle_stops=2))
    assert z.n_stops == 4
    assert z.graph is None
    assert z.time_s[0, 3] == pytest.approx(120.0)
    assert z.dist_m[0, 3] == pytest.approx(960.0)
    assert len(z.idle_stops) == 2


def test_cache_round_trip_and_invalidation(synth_data: Path, cache_tmp: Path) -> None:
    z = load_zone("west-atlanta", data_dir=synth_data)
    path = cache_path("west-atlanta", data_dir=synth_data)
    assert path.exists()
    assert path.parent == cache_tmp
    assert not list(cache_tmp.glob("*.tmp"))
    again = load_zone("west-atlanta", data_dir=synth_data)
    for f in ("stop_id", "stop_name", "stop_kind", "name", "congestion_a_s", "congestion_b"):
        assert getattr(again, f) == getattr(z, f)
    for f in ("stop_lat", "stop_lon", "idle_stops", "ff_s", "dist_m", "stop_node", "access_m"):
        np.testing.assert_array_equal(getattr(again, f), getattr(z, f))
    assert z.graph is not None
    assert again.graph is not None
    for f in ("node_lat", "node_lon", "tail", "head", "length_m", "time_s"):
        np.testing.assert_array_equal(getattr(again.graph, f), getattr(z.graph, f))
    assert z.tables is not None
    assert again.tables is not None
    for f in ("ff_to_stop", "dist_to_stop", "next_hop"):
        np.testing.assert_array_equal(getattr(again.tables, f), getattr(z.tables, f))
    assert again.polygon.equals_exact(z.polygon, 0.0)
    np.testing.assert_array_equal(again.meta["edge_class"], z.meta["edge_class"])
    assert {k: v for k, v in again.meta.items() if k != "edge_class"} == \
        {k: v for k, v in z.meta.items() if k != "edge_class"}
    # a cached zone answers like the built one
    leg_a, leg_b = z.leg(0, 5), again.leg(0, 5)
    np.testing.assert_array_equal(leg_a.nodes, leg_b.nodes)
    # changed parameters or a touched input file give another bundle
    other = cache_path("west-atlanta", data_dir=synth_data, params=ZoneParams(congestion_b=1.5))
    assert other != path
    stops = synth_data / "marta_gtfs" / "stops.txt"
    st = stops.stat()
    os.utime(stops, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert cache_path("west-atlanta", data_dir=synth_data) != path
    slow = load_zone("west-atlanta", data_dir=synth_data, params=ZoneParams(congestion_b=1.5))
    np.testing.assert_allclose(slow.time_s, z.ff_s * 1.5)
    # a corrupt bundle is rebuilt, not trusted
    p2 = cache_path("west-atlanta", data_dir=synth_data)
    p2.write_bytes(b"not a zip")
    assert load_zone("west-atlanta", data_dir=synth_data).n_stops == 12


def test_unknown_zone() -> None:
    with pytest.raises(InputError, match="unknown zone"):
        load_zone("atlantis")
    assert "nyc-midtown" in ZONE_NAMES


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize(
    ("mutate", "file", "row", "field"),
    [
        (lambda d: (d / "marta_gtfs" / "stops.txt").unlink(), "stops.txt", None, None),
        (lambda d: _edit(d / "marta_gtfs" / "stops.txt", "stop_lat", "latitude"),
         "stops.txt", None, "stop_lat"),
        (lambda d: _edit(d / "marta_gtfs" / "stops.txt", "b1,BUS 1,33", "b1,BUS 1,north33"),
         "stops.txt", 2, "stop_lat"),
        (lambda d: _edit(d / "atlanta_roads" / "city_of_atlanta_osm" / "edges.csv",
                         "1000,1001,200.0", "1000,1001,abc"), "edges.csv", 3, "length"),
        (lambda d: _edit(d / "atlanta_roads" / "city_of_atlanta_osm" / "edges.csv",
                         "1000,1001,200.0", "1000,9999,200.0"), "edges.csv", 3, "v"),
        (lambda d: _edit(d / "atlanta_roads" / "city_of_atlanta_osm" / "nodes.csv",
                         "osmid,y,x", "osmid,lat,x"), "nodes.csv", None, "y"),
        (lambda d: _edit(d / "atlanta_roads" / "gdot_functional_class" / "Fulton.geojson",
                         '"F_SYSTEM": 1', '"F_SYS": 1'), "Fulton.geojson", 2, "F_SYSTEM"),
        (lambda d: _edit(d / "zones" / "marta_reach_zones.geojson",
                         '"target_total_stops": 12', '"target_total_stops": "many"'),
         "marta_reach_zones.geojson", 1, "target_total_stops"),
    ],
)
def test_bad_input_names_file_row_field(synth_data: Path, cache_tmp: Path, mutate: object,
                                        file: str, row: int | None, field: str | None) -> None:
    mutate(synth_data)  # type: ignore[operator]
    with pytest.raises(InputError) as info:
        load_zone("west-atlanta", data_dir=synth_data)
    err = info.value
    assert err.file is not None
    assert Path(err.file).name == file
    assert err.row == row
    assert err.field == field
    assert not list(cache_tmp.glob("*"))  # nothing half-written


def test_polygon_without_stops(synth_data: Path) -> None:
    _edit(synth_data / "marta_gtfs" / "stops.txt", "stop_id", "stop_id")
    lines = (synth_data / "marta_gtfs" / "stops.txt").read_text().splitlines()
    (synth_data / "marta_gtfs" / "stops.txt").write_text("\n".join(lines[:1] + lines[-1:]))
    with pytest.raises(InputError, match="contains no stops"):
        build_zone("belvedere", data_dir=synth_data)


def test_bad_matrix_rows(synth_data: Path) -> None:
    tt = synth_data / "nyc_midtown_taxi" / "TravelTimesDAR.txt"
    _edit(tt, "10\t11\t60.0", "10\t11\tsixty")
    with pytest.raises(InputError) as info:
        build_zone("nyc-midtown", data_dir=synth_data)
    assert (info.value.row, info.value.field) == (2, "value")
    lines = tt.read_text().splitlines()
    tt.write_text("\n".join(ln for ln in lines if not ln.startswith("10\t11\t")))
    with pytest.raises(InputError, match="1 stop pairs missing"):
        build_zone("nyc-midtown", data_dir=synth_data)


def test_cli_build_show_map_and_errors(synth_data: Path, cache_tmp: Path,
                                       tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["zone", "build", "belvedere", "--data", str(synth_data)])
    assert res.exit_code == 0, res.output
    assert "12" in res.output
    html = tmp_path / "out" / "map.html"
    res = runner.invoke(app, ["zone", "show", "belvedere", "--data", str(synth_data),
                              "--map", str(html)])
    assert res.exit_code == 0, res.output
    assert "new virtual stops" in res.output
    text = html.read_text()
    assert "leaflet" in text.lower()
    assert "TEST STATION" in text
    assert [p.name for p in html.parent.iterdir()] == ["map.html"]


def test_cli_bad_input_exits_2_with_one_line(synth_data: Path, cache_tmp: Path,
                                             tmp_path: Path) -> None:
    import subprocess
    import sys

    (synth_data / "marta_gtfs" / "stops.txt").unlink()
    html = tmp_path / "m.html"
    res = subprocess.run([sys.executable, "-m", "microtransit.cli", "zone", "show", "belvedere",
                          "--data", str(synth_data), "--map", str(html)],
                         capture_output=True, text=True, env={**os.environ}, check=False)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1
    assert "stops.txt" in lines[0]
    assert "file not found" in lines[0]
    assert "Traceback" not in res.stderr
    assert not html.exists()
    res = subprocess.run([sys.executable, "-m", "microtransit.cli", "zone", "show", "mars"],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 2
    assert "unknown zone" in res.stderr


def test_map_write_is_atomic(synth_data: Path, tmp_path: Path) -> None:
    z = build_zone("west-atlanta", data_dir=synth_data)
    out = write_zone_map(z, tmp_path / "m.html")
    assert out.read_text().count("L.circleMarker(") == z.n_stops + len(z.idle_stops)
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("m.html")) == \
        ["m.html"]


def test_osm_xml_extract_keeps_drivable_roads_only(tmp_path: Path) -> None:
    net = read_osm_extract(HERE / "tiny.osm")
    # footway 1-7 and the parking aisle 4-7 are dropped, so node 7 is gone
    assert net.n_nodes == 6
    pairs = {(round(float(net.node_lon[t]), 4), round(float(net.node_lon[h]), 4))
             for t, h in zip(net.tail, net.head, strict=True)}
    # Main St both ways (4 edges), the residential street both ways (4), one-way 4-6-3 (2)
    assert net.n_edges == 10
    assert (-84.298, -84.296) in pairs  # 4 -> 6 (same lon as 2 -> 3 though: check counts)
    assert sorted(np.bincount(net.road_class.astype(int), minlength=8)[[4, 7]]) == [4, 6]
    with pytest.raises(InputError, match="file not found"):
        read_osm_extract(tmp_path / "none.osm")
    bad = tmp_path / "bad.osm"
    bad.write_text("<osm><node id='1'")
    with pytest.raises(InputError):
        read_osm_extract(bad)
    shutil.copy(HERE / "tiny.osm", tmp_path / "x.pbf")
    with pytest.raises(InputError):
        read_osm_extract(tmp_path / "x.pbf")  # not PBF (or no osmium): one clear error
