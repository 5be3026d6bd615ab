"""The static files of a GOFS feed (General On-Demand Feed Specification v1.0) for a zone.

What a trip planner needs to know of the service before it asks for a wait time: who runs
it (``system_information``), its one brand (``service_brands``), the shuttle type and its
seats (``vehicle_types``), where it picks up and drops off (``zones``, the zone's service
area, :func:`microtransit.zone.area.service_area`), when (``operating_rules`` over
``calendars``) and how it is booked (``booking_rules``: in real time, with ``wait_time``).
``gofs.json`` lists them all. Every value comes from the zone, the scenario (seats,
service hours) and :class:`FeedSettings`; docs/service.md "GOFS feed" shows a feed.
"""

from __future__ import annotations

import datetime as dt
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

import shapely

from microtransit.config import Scenario
from microtransit.errors import InputError
from microtransit.zone.area import oriented, service_area
from microtransit.zone.model import Zone

GOFS_VERSION = "1.0"
#: The static files, in the order ``gofs.json`` lists them.
STATIC_FILES = ("system_information.json", "service_brands.json", "vehicle_types.json",
                "zones.json", "operating_rules.json", "calendars.json", "booking_rules.json")
#: Every file a feed directory holds: the discovery file and the static files.
FEED_FILES = ("gofs.json", *STATIC_FILES)
#: The dynamic query the service answers beside the files (no file of its own).
WAIT_TIME = "wait_time"
#: The one service brand and the one vehicle type of a microtransit feed.
BRAND_ID = "microtransit"
VEHICLE_TYPE_ID = "shuttle"
CALENDAR_ID = "service-days"
WEEKDAYS = ("mon", "tue", "wed", "thu", "fri", "sat", "sun")
#: Seconds a consumer may keep the static files (they change only with a new feed).
STATIC_TTL_S = 86_400
#: The earliest ``last_updated`` the GOFS schemas accept (2015-12-15, POSIX seconds).
MIN_LAST_UPDATED = 1_450_155_600


@dataclass(frozen=True)
class FeedSettings:
    """What a feed says beyond the zone and the scenario.

    ``base_url`` is where the files are served (``gofs.json`` links to
    ``base_url + name``). ``last_updated`` (POSIX seconds) is when the publisher last
    changed the feed: the same zone, scenario and settings give the same bytes.
    """

    name: str
    timezone: str
    start_date: dt.date
    end_date: dt.date
    last_updated: int
    days: tuple[str, ...] = WEEKDAYS[:5]
    base_url: str = "http://127.0.0.1:8000/gofs/1/en/"
    language: str = "en"
    ttl_s: int = STATIC_TTL_S

    def __post_init__(self) -> None:
        try:
            ZoneInfo(self.timezone)
        except (ZoneInfoNotFoundError, ValueError):
            raise InputError(f"unknown time zone {self.timezone!r} (an IANA name such as "
                             "America/New_York)", field="timezone") from None
        if self.end_date < self.start_date:
            raise InputError(f"end date {self.end_date:%Y-%m-%d} is before the start date "
                             f"{self.start_date:%Y-%m-%d}", field="end_date")
        bad = [d for d in self.days if d not in WEEKDAYS]
        if bad or not self.days or len(set(self.days)) != len(self.days):
            raise InputError(f"days must be distinct names among {', '.join(WEEKDAYS)}; got "
                             f"{', '.join(self.days) or 'none'}", field="days")
        if self.last_updated < MIN_LAST_UPDATED:
            raise InputError(f"last updated {self.last_updated} is before {MIN_LAST_UPDATED} "
                             "(2015-12-15, the earliest GOFS accepts)", field="last_updated")
        if not re.fullmatch(r"https?://\S+/", self.base_url):
            raise InputError(f"base URL {self.base_url!r} must start with http:// or "
                             "https:// and end with /", field="base_url")

#: The feed of each built-in zone: its name, time zone and service days. The MARTA Reach
#: pilot ran on weekdays (federal holidays included) from 2022-03-01 to 2022-08-31 (the
#: paper, Section 4.1); the nyc-midtown mornings are the three weekdays of its data.
ZONE_FEEDS: dict[str, dict[str, Any]] = {
    "belvedere": {"name": "MARTA Reach Belvedere (simulated)", "timezone": "America/New_York",
                  "start_date": dt.date(2022, 3, 1), "end_date": dt.date(2022, 8, 31)},
    "west-atlanta": {"name": "MARTA Reach West Atlanta (simulated)",
                     "timezone": "America/New_York", "start_date": dt.date(2022, 3, 1),
                     "end_date": dt.date(2022, 8, 31)},
    "nyc-midtown": {"name": "Midtown Manhattan on-demand shuttle (simulated)",
                    "timezone": "America/New_York", "start_date": dt.date(2013, 1, 2),
                    "end_date": dt.date(2013, 1, 4)},
}


def feed_settings(zone: str, *, last_updated: int, **overrides: Any) -> FeedSettings:
    """The settings of zone ``zone``'s feed (:data:`ZONE_FEEDS`), updated at
    ``last_updated`` (POSIX seconds), then ``overrides`` (None values are ignored).

    A zone that is not built in (a zone spec) has no defaults: give ``timezone``,
    ``start_date`` and ``end_date`` (and ``name``, else the zone's name is used).
    """
    given = {k: v for k, v in overrides.items() if v is not None}
    base = dict(ZONE_FEEDS.get(zone, {"name": f"{Path(zone).stem} on-demand shuttle"}))
    values = {**base, **given}
    missing = [k for k in ("timezone", "start_date", "end_date") if k not in values]
    if missing:
        raise InputError(f"zone {zone!r} has no built-in feed settings: give "
                         f"{', '.join(missing)}", field=missing[0])
    return FeedSettings(**values, last_updated=int(last_updated))


def feed_id(name: str) -> str:
    """An ID as GOFS wants it (no spaces) from a zone's name."""
    return re.sub(r"\s+", "_", name.strip()) or "zone"


def _clock(seconds: float) -> str:
    """GOFS Time, ``HH:MM:SS`` from noon minus 12 h (above 24:00:00 after midnight)."""
    s = round(seconds)
    return f"{s // 3600:02d}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _envelope(data: dict[str, Any], settings: FeedSettings, ttl: int | None = None,
              ) -> dict[str, Any]:
    return {"last_updated": int(settings.last_updated),
            "ttl": settings.ttl_s if ttl is None else ttl,
            "version": GOFS_VERSION, "data": data}


def _polygon_json(area: Any) -> dict[str, Any]:
    """GeoJSON of ``area`` with coordinates rounded to 1e-6 degrees (about 0.1 m)."""
    # rounding may turn rings around (GEOS normalizes them): orient afterwards
    geo = json.loads(shapely.to_geojson(oriented(shapely.set_precision(area, 1e-6))))
    return {"type": geo["type"], "coordinates": geo["coordinates"]}


def build_feed(zone: Zone, scenario: Scenario, settings: FeedSettings,
               ) -> dict[str, dict[str, Any]]:
    """Every file of the feed: file name -> JSON document (:data:`FEED_FILES`).

    ``scenario`` gives the seats of a shuttle (``dispatch.capacity``) and the service
    hours (:attr:`Scenario.service_window`); the zone its service area.
    """
    zid = feed_id(zone.name)
    start, end = scenario.service_window
    docs: dict[str, dict[str, Any]] = {}
    docs["system_information.json"] = _envelope({
        "language": settings.language, "timezone": settings.timezone, "name": settings.name,
        "short_name": zid, "start_date": f"{settings.start_date:%Y%m%d}"}, settings)
    docs["service_brands.json"] = _envelope({"service_brands": [{
        "brand_id": BRAND_ID, "brand_name": "On-demand shuttle",
        "brand_color": "1F4E79", "brand_text_color": "FFFFFF"}]}, settings)
    docs["vehicle_types.json"] = _envelope({"vehicle_types": [{
        "vehicle_type_id": VEHICLE_TYPE_ID,
        "max_capacity": int(scenario.dispatch.capacity)}]}, settings)
    docs["zones.json"] = _envelope({"zones": {"type": "FeatureCollection", "features": [{
        "type": "Feature", "zone_id": zid, "properties": {"name": settings.name},
        "geometry": _polygon_json(service_area(zone))}]}}, settings)
    docs["operating_rules.json"] = _envelope({"operating_rules": [{
        "from_zone_id": zid, "to_zone_id": zid,
        "start_pickup_window": _clock(start), "end_pickup_window": _clock(end),
        "calendars": [CALENDAR_ID], "brand_id": BRAND_ID,
        "vehicle_type_id": [VEHICLE_TYPE_ID]}]}, settings)
    docs["calendars.json"] = _envelope({"calendars": [{
        "calendar_id": CALENDAR_ID, "days": list(settings.days),
        "start_date": f"{settings.start_date:%Y%m%d}",
        "end_date": f"{settings.end_date:%Y%m%d}"}]}, settings)
    docs["booking_rules.json"] = _envelope({"booking_rules": [{
        "from_zone_ids": [zid], "to_zone_ids": [zid], "booking_type": 0,
        "message": "Book a ride now; the answer quotes the pickup time "
                   "(wait_time gives the wait before booking)."}]}, settings)
    feeds = [{"name": name.removesuffix(".json"), "url": settings.base_url + name}
             for name in STATIC_FILES]
    feeds.append({"name": WAIT_TIME, "url": settings.base_url + WAIT_TIME})
    docs["gofs.json"] = _envelope({settings.language: {"feeds": feeds}}, settings)
    return {name: docs[name] for name in FEED_FILES}


def wait_time_document(wait_s: float | None, *, last_updated: int) -> dict[str, Any]:
    """The ``wait_time`` answer: the brand's wait in whole seconds (rounded up, so the
    rider is never told less than the plan), or no entry when no shuttle can serve the
    point now (``wait_s`` None). ``ttl`` 0: a wait time is for this moment only."""
    waits = [] if wait_s is None else [
        {"brand_id": BRAND_ID, "wait_time": max(0, int(-(-wait_s // 1)))}]
    return {"last_updated": int(last_updated), "ttl": 0, "version": GOFS_VERSION,
            "data": {"wait_times": waits}}


def dumps(doc: Mapping[str, Any]) -> str:
    """A feed document as the files hold it (the header first, two-space indent, UTF-8,
    a final newline)."""
    return json.dumps(doc, indent=2, ensure_ascii=False) + "\n"


def write_feed(docs: Mapping[str, Mapping[str, Any]], directory: Path) -> list[Path]:
    """Write each document of :func:`build_feed` as ``directory / name``; returns the paths."""
    paths = []
    for name, doc in docs.items():
        path = directory / name
        path.write_text(dumps(doc), encoding="utf-8")
        paths.append(path)
    return paths


def schema(name: str) -> dict[str, Any]:
    """The JSON schema of feed file ``name`` (``"zones.json"``, ...; ``"wait_time"`` for
    the query's answer), as shipped in ``gofs/schemas`` (see its PROVENANCE.md)."""
    stem = name.removesuffix(".json")
    if f"{stem}.json" not in FEED_FILES and stem != WAIT_TIME:
        raise KeyError(f"no GOFS schema for {name!r}")
    text = resources.files("microtransit.gofs").joinpath("schemas", f"{stem}.json")
    return dict(json.loads(text.read_text(encoding="utf-8")))


def with_base_url(settings: FeedSettings, base_url: str) -> FeedSettings:
    """``settings`` served from another place (the service passes its own URL)."""
    return replace(settings, base_url=base_url)
