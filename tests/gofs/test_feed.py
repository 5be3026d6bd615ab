"""The static GOFS feed: every file valid against the shipped schemas, its values the zone's
and the scenario's, and ``microtransit gofs`` writing it as every other output."""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
import shapely
from shapely.geometry import shape
from typer.testing import CliRunner

from microtransit.cli import app
from microtransit.config import DispatchParams, Scenario
from microtransit.errors import InputError
from microtransit.gofs import FEED_FILES, build_feed, feed_settings, schema
from microtransit.gofs.feed import STATIC_FILES, wait_time_document
from microtransit.zone import ZONE_NAMES, Zone, grid_zone, load_zone
from microtransit.zone.area import MATRIX_WALK_M, service_area
from microtransit.zone.roads import LocalProjection

UPDATED = 1_765_000_000


@cache
def _zone(name: str) -> Zone:
    return load_zone(name)


def _validate(name: str, doc: dict[str, Any]) -> None:
    jsonschema.Draft7Validator(schema(name)).validate(doc)


def _errors(name: str, doc: dict[str, Any]) -> list[str]:
    return [e.message for e in jsonschema.Draft7Validator(schema(name)).iter_errors(doc)]


@pytest.mark.parametrize("zone", ZONE_NAMES)
def test_every_file_of_every_built_in_zone_is_valid(zone: str) -> None:
    docs = build_feed(_zone(zone), Scenario(zone=zone), feed_settings(zone,
                                                                      last_updated=UPDATED))
    assert tuple(docs) == FEED_FILES
    for name, doc in docs.items():
        jsonschema.Draft7Validator.check_schema(schema(name))
        _validate(name, doc)
        assert doc["last_updated"] == UPDATED
        assert doc["version"] == "1.0"


def test_the_shipped_schemas_check_what_upstream_left_open() -> None:
    good = build_feed(grid_zone(3, 3), Scenario(), feed_settings("belvedere",
                                                                  last_updated=UPDATED))
    vt = json.loads(json.dumps(good["vehicle_types.json"]))
    vt["data"]["vehicle_types"][0]["max_capacity"] = "8"  # upstream's schema wanted this
    assert _errors("vehicle_types.json", vt)
    cal = json.loads(json.dumps(good["calendars.json"]))
    del cal["data"]["calendars"][0]["start_date"]  # upstream's schema passed any array
    assert any("start_date" in m for m in _errors("calendars.json", cal))
    assert _errors("wait_time", {"last_updated": UPDATED, "ttl": 0, "version": "1.0",
                                 "data": {"wait_times": [{"brand_id": "x",
                                                          "wait_time": -1}]}})
    with pytest.raises(KeyError):
        schema("fares.json")


def test_the_files_say_what_the_zone_and_scenario_say() -> None:
    zone = _zone("belvedere")
    scenario = Scenario(zone="belvedere", dispatch=DispatchParams(capacity=6),
                        service_start_s=7 * 3600.0, service_end_s=18.5 * 3600.0)
    settings = feed_settings("belvedere", last_updated=UPDATED,
                             base_url="https://example.org/gofs/1/en/")
    docs = build_feed(zone, scenario, settings)
    assert docs["vehicle_types.json"]["data"]["vehicle_types"] == [
        {"vehicle_type_id": "shuttle", "max_capacity": 6}]
    (rule,) = docs["operating_rules.json"]["data"]["operating_rules"]
    assert (rule["start_pickup_window"], rule["end_pickup_window"]) == ("07:00:00", "18:30:00")
    assert rule["from_zone_id"] == rule["to_zone_id"] == "belvedere"
    (cal,) = docs["calendars.json"]["data"]["calendars"]
    # the pilot: weekdays, 2022-03-01 to 2022-08-31 (paper Section 4.1)
    assert cal == {"calendar_id": "service-days", "days": ["mon", "tue", "wed", "thu", "fri"],
                   "start_date": "20220301", "end_date": "20220831"}
    assert rule["calendars"] == [cal["calendar_id"]]
    (booking,) = docs["booking_rules.json"]["data"]["booking_rules"]
    assert booking["booking_type"] == 0  # real time, answered by wait_time
    feeds = docs["gofs.json"]["data"]["en"]["feeds"]
    assert [f["name"] for f in feeds] == [n.removesuffix(".json") for n in STATIC_FILES] + [
        "wait_time"]
    assert feeds[3] == {"name": "zones", "url": "https://example.org/gofs/1/en/zones.json"}
    (feature,) = docs["zones.json"]["data"]["zones"]["features"]
    drawn = shape(feature["geometry"])
    # the zone's own polygon, to the 1e-6 degrees the file keeps, counterclockwise
    assert drawn.symmetric_difference(zone.polygon).area < 1e-9
    assert drawn.exterior.is_ccw
    assert shapely.contains_xy(drawn, zone.stop_lon, zone.stop_lat).mean() > 0.95


def test_a_matrix_zone_serves_its_stops_hull_grown_by_a_walk() -> None:
    zone = _zone("nyc-midtown")
    assert zone.polygon is None
    area = service_area(zone)
    assert area.exterior.is_ccw
    assert shapely.contains_xy(area, zone.stop_lon, zone.stop_lat).all()
    proj = LocalProjection(float(np.mean(zone.stop_lat)), float(np.mean(zone.stop_lon)))
    x, y = proj.xy(zone.stop_lat, zone.stop_lon)
    boundary = proj.geometry(area).exterior
    gaps = shapely.distance(shapely.points(x, y), boundary)
    # stops on the hull are one walk from the edge (the buffer's arcs are 8-segment
    # polygons: within 2 %); none is nearer
    assert gaps.min() == pytest.approx(MATRIX_WALK_M, rel=0.02)


def test_wait_time_answer_rounds_up_and_is_empty_without_a_shuttle() -> None:
    doc = wait_time_document(120.2, last_updated=UPDATED)
    _validate("wait_time", doc)
    assert doc["data"]["wait_times"] == [{"brand_id": "microtransit", "wait_time": 121}]
    assert doc["ttl"] == 0
    empty = wait_time_document(None, last_updated=UPDATED)
    _validate("wait_time", empty)
    assert empty["data"]["wait_times"] == []


def test_settings_refuse_what_the_feed_cannot_say() -> None:
    with pytest.raises(InputError, match="timezone"):
        feed_settings("belvedere", last_updated=UPDATED, timezone="Nowhere/Land")
    with pytest.raises(InputError, match="end_date"):
        feed_settings("belvedere", last_updated=UPDATED,
                      start_date=__import__("datetime").date(2022, 9, 1))
    with pytest.raises(InputError, match="last_updated"):
        feed_settings("belvedere", last_updated=1_000)
    with pytest.raises(InputError, match="start_date"):
        feed_settings("my-zone", last_updated=UPDATED, timezone="Europe/Paris")


def _cli(*args: str) -> Any:
    return CliRunner().invoke(app, ["gofs", *args])


def test_cli_writes_the_files_and_the_same_input_gives_the_same_bytes(tmp_path: Path) -> None:
    out = tmp_path / "feed"
    res = _cli("--zone", "nyc-midtown", "--out", str(out), "--last-updated", str(UPDATED))
    assert res.exit_code == 0, res.output
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([*FEED_FILES, ".microtransit"])
    first = {n: (out / n).read_bytes() for n in FEED_FILES}
    for name in FEED_FILES:
        _validate(name, json.loads(first[name]))
    res = _cli("--zone", "nyc-midtown", "--out", str(out))  # an earlier feed, no --force
    assert isinstance(res.exception, InputError)
    assert "--force" in str(res.exception)
    res = _cli("--zone", "nyc-midtown", "--out", str(out), "--force",
               "--last-updated", str(UPDATED))
    assert res.exit_code == 0, res.output
    assert {n: (out / n).read_bytes() for n in FEED_FILES} == first


def test_cli_last_updated_defaults_to_source_date_epoch(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SOURCE_DATE_EPOCH", str(UPDATED + 7))
    res = _cli("--out", str(tmp_path / "feed"))
    assert res.exit_code == 0, res.output
    for name in FEED_FILES:
        assert json.loads((tmp_path / "feed" / name).read_text())["last_updated"] == UPDATED + 7
