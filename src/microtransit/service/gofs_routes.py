"""The GOFS feed of a running service (docs/service.md "GOFS feed"): ``/gofs/1/en/``.

The static files are those ``microtransit gofs`` writes for the service's zone and
scenario, linking to where this server is reached, ``last_updated`` when the service
started; ``wait_time?pickup_lat=&pickup_lon=`` answers from the live plans
(:func:`microtransit.gofs.wait_time.quote_pickup`, under the service's lock). No token is
needed for any of it.
"""

from __future__ import annotations

import datetime as dt
import math
import time
from typing import Any

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import JSONResponse

from microtransit.errors import InputError
from microtransit.gofs.feed import (
    BRAND_ID,
    FEED_FILES,
    WEEKDAYS,
    ZONE_FEEDS,
    FeedSettings,
    build_feed,
    feed_settings,
    wait_time_document,
)
from microtransit.gofs.wait_time import dry_copy, quote_on
from microtransit.service.api import service
from microtransit.service.core import Service, ServiceError, haversine_m
from microtransit.zone.area import contains, service_area

PREFIX = "/gofs/1/en"
router = APIRouter(prefix=PREFIX)


def _feed(request: Request, svc: Service) -> dict[str, dict[str, Any]]:
    """The static files for the URL this server is reached at (built once per URL)."""
    state = request.app.state
    if not hasattr(state, "gofs_feeds"):
        state.gofs_feeds = {}
        state.gofs_started = int(time.time())
    base = str(request.base_url).rstrip("/") + PREFIX + "/"
    feeds: dict[str, dict[str, dict[str, Any]]] = state.gofs_feeds
    if base not in feeds:
        feeds[base] = build_feed(svc.zone, svc.scenario, service_feed_settings(
            svc, last_updated=state.gofs_started, base_url=base))
    return feeds[base]


#: The calendar of a service whose zone has no feed settings of its own: from the day it
#: started, for this many days.
DEFAULT_CALENDAR_DAYS = 365


def service_feed_settings(svc: Service, *, last_updated: int, base_url: str) -> FeedSettings:
    """The feed settings of the service's zone (:data:`~microtransit.gofs.feed.ZONE_FEEDS`);
    a zone without them (a zone spec, a test grid) is served every day, in UTC, from the
    day the service started for :data:`DEFAULT_CALENDAR_DAYS` days."""
    zone = svc.scenario.zone
    if zone in ZONE_FEEDS:
        return feed_settings(zone, last_updated=last_updated, base_url=base_url)
    start = dt.datetime.fromtimestamp(last_updated, dt.UTC).date()
    return feed_settings(zone, last_updated=last_updated, base_url=base_url,
                         name=f"{svc.zone.name} on-demand shuttle", timezone="Etc/UTC",
                         start_date=start,
                         end_date=start + dt.timedelta(days=DEFAULT_CALENDAR_DAYS),
                         days=WEEKDAYS)


def _area(request: Request, svc: Service) -> Any:
    state = request.app.state
    if not hasattr(state, "gofs_area"):
        state.gofs_area = service_area(svc.zone)
    return state.gofs_area


def _point(lat: float | None, lon: float | None, name: str) -> tuple[float, float] | None:
    if lat is None and lon is None:
        return None
    for key, value, lo, hi in (("lat", lat, -90.0, 90.0), ("lon", lon, -180.0, 180.0)):
        if value is None:
            raise InputError(f"{name}_lat and {name}_lon go together", field=f"{name}_{key}")
        if not (math.isfinite(value) and lo <= value <= hi):
            raise InputError(f"must be in [{lo:g}, {hi:g}]", field=f"{name}_{key}")
    assert lat is not None
    assert lon is not None
    return lat, lon


def _nearest_stop(svc: Service, lat: float, lon: float) -> int:
    dist = haversine_m(lat, lon, svc.zone.stop_lat, svc.zone.stop_lon)
    return int(dist.argmin())


@router.get("/wait_time")
def wait_time(request: Request, pickup_lat: float | None = Query(None),
              pickup_lon: float | None = Query(None),
              drop_off_lat: float | None = Query(None),
              drop_off_lon: float | None = Query(None),
              brand_id: str | None = Query(None),
              svc: Service = Depends(service)) -> JSONResponse:
    """The wait, in seconds, before a shuttle would pick a rider up at the point if they
    booked now; an empty list outside the service area or when no shuttle can come."""
    pickup = _point(pickup_lat, pickup_lon, "pickup")
    if pickup is None:
        raise InputError("pickup_lat and pickup_lon are required", field="pickup_lat")
    drop = _point(drop_off_lat, drop_off_lon, "drop_off")
    now = int(time.time())
    brands = None if brand_id is None else [b.strip() for b in brand_id.split(",")]
    area = _area(request, svc)
    if (brands is not None and BRAND_ID not in brands) or not contains(area, *pickup) or (
            drop is not None and not contains(area, *drop)):
        return JSONResponse(wait_time_document(None, last_updated=now))
    p = _nearest_stop(svc, *pickup)
    d = None if drop is None else _nearest_stop(svc, *drop)
    if d == p:
        d = None  # the same stop: the shortest ride from it
    with svc.epoch_lock, svc.lock:  # the copy needs an engine between epochs
        dry, t_now = dry_copy(svc.engine, by=svc.wait_time_by), svc.now
    # the copy shares nothing that changes: its epochs run with the service's locks free
    quote = quote_on(dry, pickup=p, dropoff=d, t_request=t_now)
    return JSONResponse(wait_time_document(None if quote is None else quote.wait_s,
                                           last_updated=now))


@router.get("/{name}")
def feed_file(name: str, request: Request, svc: Service = Depends(service)) -> JSONResponse:
    """One static file of the feed (``gofs.json``, ``zones.json``, ...)."""
    if name not in FEED_FILES:
        raise ServiceError(404, f"no GOFS file {name!r} (the feed has "
                           f"{', '.join(FEED_FILES)} and wait_time)", field="name")
    return JSONResponse(_feed(request, svc)[name])
