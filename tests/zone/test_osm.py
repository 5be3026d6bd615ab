"""OpenStreetMap extracts as downloaded: clipped ways, maxspeed, bus roads, far stops."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest

from microtransit.errors import InputError
from microtransit.zone import load_zone
from microtransit.zone.custom import build_custom_zone, read_custom_spec
from microtransit.zone.osm import (
    parse_maxspeed,
    read_osm_network,
    read_osm_stops,
    way_class,
    way_directions,
)

HELSINKI = Path(__file__).resolve().parents[2] / "examples" / "helsinki"


@pytest.mark.parametrize(("value", "kmh"), [
    ("50", 50.0), ("30 mph", 30 * 1.609344), ("30mph", 30 * 1.609344), ("50 km/h", 50.0),
    ("10 knots", 18.52), ("DE:urban", 50.0), ("FR:urban", 50.0), ("FR:rural", 80.0),
    ("DE:zone30", 30.0), ("DE:zone:30", 30.0), ("GB:nsl_single", 60 * 1.609344),
    ("DE:living_street", 7.0), ("walk", 7.0), ("50;30", 30.0),
    ("DE:motorway", None), ("none", None), ("signals", None), ("XX:urban", None),
    ("0", None), ("500", None), (None, None),
])
def test_maxspeed_values(value: str | None, kmh: float | None) -> None:
    got = parse_maxspeed(value)
    assert (got is None) == (kmh is None)
    if kmh is not None:
        assert got == pytest.approx(kmh)


@pytest.mark.parametrize(("tags", "cls"), [
    ({"highway": "primary"}, 3), ({"highway": "residential"}, 7), ({"highway": "footway"}, None),
    ({"highway": "busway"}, 5),
    ({"highway": "service"}, 7),  # a plain service road is a road
    ({"highway": "service", "service": "parking_aisle"}, None),
    ({"highway": "service", "service": "driveway"}, None),
    ({"highway": "service", "service": "parking_aisle", "psv": "yes"}, 7),  # a terminal bay
    ({"highway": "service", "access": "no", "bus": "designated"}, 7),
    ({"highway": "service", "access": "private"}, None),
    ({"highway": "residential", "motor_vehicle": "no"}, None),
    ({"highway": "unclassified", "motor_vehicle": "no", "psv": "yes"}, 6),
    ({"highway": "pedestrian", "bus": "yes"}, None),
    ({"highway": "primary", "area": "yes"}, None),
])
def test_which_ways_a_shuttle_drives(tags: dict[str, str], cls: int | None) -> None:
    assert way_class(tags) == cls


@pytest.mark.parametrize(("tags", "dirs"), [
    ({"highway": "residential"}, (True, True)),
    ({"highway": "residential", "oneway": "yes"}, (True, False)),
    ({"highway": "residential", "oneway": "-1"}, (False, True)),
    ({"highway": "motorway"}, (True, False)),
    ({"highway": "motorway", "oneway": "no"}, (True, True)),
    ({"highway": "primary", "junction": "roundabout"}, (True, False)),
    ({"highway": "residential", "oneway": "yes", "oneway:bus": "no"}, (True, True)),
])
def test_directions(tags: dict[str, str], dirs: tuple[bool, bool]) -> None:
    assert way_directions(tags) == dirs


def clipped_xml(path: Path) -> Path:
    """Five nodes in a row 100 m apart, one more north; node 9 is beyond the extract's edge.

    Way 1 (primary, 1-2-9-3-4, maxspeed 30, maxspeed:backward 50) runs through the missing
    node; way 2 (service, psv=yes, one-way 4-5); way 3 (parking aisle 5-6, dropped); way 4
    (residential, one-way 5-1 with oneway:bus=no, DE:zone30); way 5 only on missing nodes.
    """
    dlon = 100 / (111_195 * math.cos(math.radians(60.17)))
    nodes = [f'<node id="{k}" lat="60.17" lon="{24.94 + k * dlon:.7f}"/>' for k in (1, 2, 3, 4)]
    nodes.append(f'<node id="5" lat="{60.17 + 100 / 111_195:.7f}" lon="{24.94 + 4 * dlon:.7f}"/>')
    nodes.append(f'<node id="6" lat="{60.17 + 200 / 111_195:.7f}" lon="{24.94 + 4 * dlon:.7f}"/>')

    def way(wid: int, refs: list[int], **tags: str) -> str:
        nds = "".join(f'<nd ref="{r}"/>' for r in refs)
        tg = "".join(f'<tag k="{k.replace("_", ":")}" v="{v}"/>' for k, v in tags.items())
        return f'<way id="{wid}">{nds}{tg}</way>'

    ways = [
        way(1, [1, 2, 9, 3, 4], highway="primary", maxspeed="30", maxspeed_backward="50"),
        way(2, [4, 5], highway="service", psv="yes", oneway="yes"),
        way(3, [5, 6], highway="service", service="parking_aisle"),
        way(4, [5, 1], highway="residential", oneway="yes", oneway_bus="no",
            maxspeed="DE:zone30"),
        way(5, [98, 99], highway="primary"),
    ]
    path.write_text('<?xml version="1.0" encoding="UTF-8"?>\n<osm version="0.6">\n'
                    + "\n".join(nodes + ways) + "\n</osm>\n")
    return path


def test_a_clipped_extract_is_cut_at_its_edge(tmp_path: Path) -> None:
    net, report = read_osm_network(clipped_xml(tmp_path / "clip.osm.xml"))
    dlon = 100 / (111_195 * math.cos(math.radians(60.17)))
    osm_id = {k: 5 if lat > 60.17 + 1e-6 else round((float(lon) - 24.94) / dlon)
              for k, (lat, lon) in enumerate(zip(net.node_lat, net.node_lon, strict=True))}
    got = sorted((osm_id[int(t)], osm_id[int(h)], int(c), None if np.isnan(s) else float(s))
                 for t, h, c, s in zip(net.tail, net.head, net.road_class, net.speeds_kmh(),
                                       strict=True))
    # way 1 loses 2-9-3 in both directions; way 3 (parking aisle) and way 5 are gone
    assert got == [(1, 2, 3, 30.0), (1, 5, 7, 30.0), (2, 1, 3, 50.0), (3, 4, 3, 30.0),
                   (4, 3, 3, 50.0), (4, 5, 7, None), (5, 1, 7, 30.0)]
    assert net.n_nodes == 5
    assert (report.highway_ways, report.ways_kept, report.ways_cut_at_edge,
            report.ways_beyond_edge, report.missing_node_refs) == (5, 3, 1, 1, 1)
    assert report.dropped == {"service": 1}
    assert report.bus_service_ways == 1
    assert (report.maxspeed_edges, report.default_speed_edges) == (6, 1)
    assert report.maxspeed_kmh == {"30": 4, "50": 2}
    assert report.maxspeed_unparsed == {}


def test_not_an_extract_is_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="file not found"):
        read_osm_network(tmp_path / "none.osm.pbf")
    bad = tmp_path / "bad.osm"
    bad.write_text("<osm><node id='1'")
    with pytest.raises(InputError, match="cannot read OSM extract") as info:
        read_osm_network(bad)
    assert info.value.file == str(bad)
    (tmp_path / "x.osm.pbf").write_bytes(b"not a pbf")
    with pytest.raises(InputError, match="cannot read OSM extract"):
        read_osm_network(tmp_path / "x.osm.pbf")
    (tmp_path / "roads.txt").write_text("")
    with pytest.raises(InputError, match="not an OpenStreetMap extract"):
        read_osm_network(tmp_path / "roads.txt")
    no_roads = tmp_path / "empty.osm"
    no_roads.write_text('<osm version="0.6"><node id="1" lat="60" lon="24"/></osm>')
    with pytest.raises(InputError, match="no drivable roads"):
        read_osm_network(no_roads)
    with pytest.raises(InputError, match="no bus stops"):
        read_osm_stops(no_roads)


# --------------------------------------------------------------------------------------
# A real extract as downloaded: Helsinki's centre (examples/helsinki, ODbL)
@pytest.fixture(scope="module")
def helsinki(tmp_path_factory: pytest.TempPathFactory) -> object:
    """The example zone, built once (no cache), with the warnings it logged."""
    records: list[logging.LogRecord] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record)

    handler = Keep(level=logging.WARNING)
    log = logging.getLogger("microtransit")
    log.addHandler(handler)
    try:
        zone = build_custom_zone(HELSINKI / "helsinki.toml")
    finally:
        log.removeHandler(handler)
    return zone, records


def test_real_extract_report(helsinki: object) -> None:
    zone, _ = helsinki  # type: ignore[misc]
    r = zone.meta["network_report"]
    # the extract is clipped: 19 kept ways run beyond its edge (70 node references), 32
    # drivable ways have fewer than two consecutive nodes inside it
    assert (r["highway_ways"], r["ways_kept"], r["ways_cut_at_edge"], r["ways_beyond_edge"],
            r["missing_node_refs"]) == (2650, 885, 19, 32, 70)
    assert r["dropped"]["footway"] == 1097
    assert r["dropped"]["service"] == 85
    assert r["bus_service_ways"] == 158
    # almost every edge is tagged: 30 and 40 km/h dominate the centre
    assert r["maxspeed_kmh"] == {"5": 42, "10": 75, "20": 54, "30": 1638, "40": 551, "50": 2}
    assert (r["maxspeed_edges"], r["default_speed_edges"]) == (2362, 467)
    assert r["edges_read"] == r["edges_beyond_service_area"] + \
        r["edges_not_strongly_connected"] + r["edges_kept"]
    assert r["edges_not_strongly_connected"] == 273
    assert np.all(np.isfinite(zone.time_s))  # every stop reaches every stop


def test_real_extract_speeds(helsinki: object) -> None:
    zone, _ = helsinki  # type: ignore[misc]
    km = zone.meta["speed_km"]
    # tagged 30 km/h is most of the network; 40.2 is the local-street default (untagged
    # service roads and access links), nothing at Atlanta's 64.4 km/h arterial speed
    assert max(km, key=km.get) == "30"
    assert "64.4" not in km
    assert "56.3" not in km
    g = zone.graph
    assert g is not None
    kmh = g.length_m[g.time_s > 0] / g.time_s[g.time_s > 0] * 3.6
    assert sum(km.values()) == pytest.approx(g.length_m[g.time_s > 0].sum() / 1000, abs=0.01)
    # the fastest kept edges are untagged links at the major-collector default (48.3 km/h)
    assert kmh.max() == pytest.approx(48.3)


def test_real_extract_stops_and_far_stop_warnings(helsinki: object) -> None:
    zone, records = helsinki  # type: ignore[misc]
    spec = read_custom_spec(HELSINKI / "helsinki.toml")
    table = read_osm_stops(spec.osm)  # type: ignore[arg-type]
    assert len(table.stop_id) == 92
    assert len(set(table.stop_id)) == 92
    assert zone.meta["existing_stops"] == 60
    assert zone.n_stops == 80
    far = zone.meta["far_stops"]
    # the Elielinaukio terminal bays: the terminal's one-way loop is cut off from the rest
    # of this extract's network (not strongly connected), so the bays hang on access links
    assert len(far) == zone.meta["access_links"] == 18
    assert all(f["snap_m"] > 25 for f in far)
    assert sum("Elielinaukio" in f["stop_name"] for f in far) == 17
    warned = [r.getMessage() for r in records if "from the nearest road" in r.getMessage()]
    assert len(warned) == len(far)
    assert any("stop 2029 (Elielinaukio, laituri 29) is 114 m" in w for w in warned)


def test_real_extract_in_the_cache_and_its_old_key_name(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch,
                                                       helsinki: object) -> None:
    monkeypatch.setenv("MICROTRANSIT_CACHE", str(tmp_path / "cache"))
    zone, _ = helsinki  # type: ignore[misc]
    # osm_xml (the older key) still reads any extract
    for name in ("helsinki-centre.osm.pbf", "service_area.geojson"):
        (tmp_path / name).symlink_to(HELSINKI / name)
    text = (HELSINKI / "helsinki.toml").read_text().replace('osm = "', 'osm_xml = "')
    (tmp_path / "h.toml").write_text(text)
    again = load_zone(tmp_path / "h.toml")
    assert again.stop_id == zone.stop_id
    assert np.array_equal(again.time_s, zone.time_s)
    assert again.meta["network_report"] == zone.meta["network_report"]


def test_zone_show_prints_the_extract_report(tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    from typer.testing import CliRunner

    from microtransit.cli import app

    monkeypatch.setenv("MICROTRANSIT_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("COLUMNS", "200")
    res = CliRunner().invoke(app, ["zone", "show", str(HELSINKI / "helsinki.toml")])
    assert res.exit_code == 0, res.output
    out = res.output
    assert "885 of 2650 highway ways kept (158 service roads, 0 busways); 19 cut at the " \
           "extract's edge (70 missing nodes)" in out
    assert "273 not strongly connected to the rest (4.7 km)" in out
    assert "2362 edges from maxspeed, 467 at their class's [params] speed" in out
    assert "km of road by km/h: 5: 1.1, 10: 1.4, 20: 0.4, 30: 21.7, 40: 7.0, 40.2: 9.6" in out
    assert "18 stops farther than the snap tolerance (25 m)" in out
    assert "Elielinaukio, laituri 29" in out


def test_map_legend_names_no_agency_for_an_own_zone(helsinki: object, tmp_path: Path) -> None:
    from microtransit.zone.maps import write_zone_map

    zone, _ = helsinki  # type: ignore[misc]
    text = write_zone_map(zone, tmp_path / "h.html").read_text()
    assert "MARTA" not in text
    assert "existing bus stop" in text
