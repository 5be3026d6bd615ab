"""The service's GOFS feed: every served file and answer valid against the schemas, open
to anyone, and the wait time the live plans give."""

from __future__ import annotations

import math
from typing import Any

import jsonschema
import pytest

from microtransit.gofs import FEED_FILES, schema
from microtransit.gofs.wait_time import quote_pickup

from .conftest import T0, day_rows, grid_scenario

Client = Any


def _valid(name: str, doc: dict[str, Any]) -> None:
    jsonschema.Draft7Validator(schema(name)).validate(doc)


def _book(client: Client, p: int, d: int) -> None:
    r = client.post("/v1/requests", json={"pickup": {"stop": f"s{p}"},
                                          "dropoff": {"stop": f"s{d}"}})
    assert r.status_code == 201, r.text


def test_every_file_is_served_valid_and_links_where_it_is_served(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service()
    client.app.state.tokens.add("operator")  # the feed stays open with tokens in the store
    for name in FEED_FILES:
        r = client.get(f"/gofs/1/en/{name}")
        assert r.status_code == 200, (name, r.text)
        _valid(name, r.json())
    feeds = client.get("/gofs/1/en/gofs.json").json()["data"]["en"]["feeds"]
    for feed in feeds:
        assert feed["url"].startswith("http://testserver/gofs/1/en/")
        path = feed["url"].removeprefix("http://testserver")
        if feed["name"] != "wait_time":
            assert client.get(path).status_code == 200
    (vt,) = client.get("/gofs/1/en/vehicle_types.json").json()["data"]["vehicle_types"]
    assert vt["max_capacity"] == client.app.state.service.scenario.dispatch.capacity
    assert client.get("/gofs/1/en/fares.json").status_code == 404


def test_wait_time_is_the_quote_of_the_live_plans(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service()
    svc = client.app.state.service
    zone = svc.zone
    client.post("/v1/clock/advance", json={"to": T0 + 75})
    _book(client, 3, 12)
    _book(client, 5, 10)
    client.post("/v1/clock/advance", json={"to": T0 + 200})
    p, d = 9, 6
    r = client.get("/gofs/1/en/wait_time", params={
        "pickup_lat": float(zone.stop_lat[p]), "pickup_lon": float(zone.stop_lon[p]),
        "drop_off_lat": float(zone.stop_lat[d]), "drop_off_lon": float(zone.stop_lon[d])})
    assert r.status_code == 200
    doc = r.json()
    _valid("wait_time", doc)
    assert doc["ttl"] == 0
    quote = quote_pickup(svc.engine, pickup=p, dropoff=d, t_request=svc.now)
    assert quote is not None
    assert doc["data"]["wait_times"] == [{"brand_id": "microtransit",
                                          "wait_time": -int(-quote.wait_s // 1)}]
    assert len(svc.engine.requests) == 2  # asking booked nothing


#: Column generation with time to converge (tests/gofs/test_wait_time.py)
CG_UNHURRIED = {"dispatch.time_limit_s": 600.0, "dispatch.mip_time_limit_s": 300.0}


@pytest.mark.parametrize(("sfl", "dispatcher", "by"), [
    ("II", "insertion", "insertion"), ("III", "insertion", "insertion"),
    ("II", "cg", "dispatcher"), ("III", "cg", "dispatcher"),
    ("II", "cg", "insertion"), ("III", "cg", "insertion")])
def test_the_wait_time_answered_is_the_pickup_the_service_then_plans(
        open_service, sfl: str, dispatcher: str, by: str) -> None:  # type: ignore[no-untyped-def]
    # ask, book the same ride at once, let the clock run: the ride's planned pickup is
    # the answer, when nothing else is booked in between and the quote decides as the
    # service does; the greedy quote on a column-generation service misses on these days
    scenario = grid_scenario(sfl=sfl, dispatcher=dispatcher).with_overrides(CG_UNHURRIED)
    client = open_service(scenario, wait_time_by=by)
    svc = client.app.state.service
    zone, epoch_s = svc.zone, scenario.dispatch.epoch_s
    rows = day_rows(7, 45)
    asks = [(T0 + 310.0, 9, 6), (T0 + 700.0, 0, 15), (T0 + 1100.0, 12, 3), (T0 + 1500.0, 5, 10)]
    agree = by == "dispatcher" or dispatcher == "insertion"
    answered, missed = 0, []
    for t_ask, p, d in asks:
        for k, (rp, rd, t, pax) in enumerate(rows):
            if t_ask - 300.0 <= t < t_ask:
                assert client.post("/v1/clock/advance", json={"to": t}).status_code == 200
                r = client.post("/v1/requests", json={
                    "pickup": {"stop": f"s{rp}"}, "dropoff": {"stop": f"s{rd}"},
                    "passengers": pax, "request_id": f"bg{k}"})
                assert r.status_code == 201, r.text
        assert client.post("/v1/clock/advance", json={"to": t_ask}).status_code == 200
        r = client.get("/gofs/1/en/wait_time", params={
            "pickup_lat": float(zone.stop_lat[p]), "pickup_lon": float(zone.stop_lon[p]),
            "drop_off_lat": float(zone.stop_lat[d]), "drop_off_lon": float(zone.stop_lon[d])})
        assert r.status_code == 200
        _valid("wait_time", r.json())
        waits = r.json()["data"]["wait_times"]
        r = client.post("/v1/requests", json={"pickup": {"stop": f"s{p}"},
                                              "dropoff": {"stop": f"s{d}"}})
        assert r.status_code == 201, r.text
        n = r.json()["id"]
        view = client.get(f"/v1/requests/{n}").json()
        for _ in range(6):
            if view["status"] != "pending":
                break
            now = client.get("/v1/health").json()["t"]
            client.post("/v1/clock/advance", json={"to": now + epoch_s})
            view = client.get(f"/v1/requests/{n}").json()
        if not waits or view["status"] == "pending":
            if waits or view["status"] != "pending":
                missed.append((t_ask, waits, view))
            continue
        assert view["status"] in ("assigned", "onboard"), view
        answered += 1
        if waits[0]["wait_time"] != math.ceil(view["eta_pickup_s"] - t_ask):
            missed.append((t_ask, waits, view))
    if agree:
        assert not missed
        assert answered >= 3
    else:
        assert missed
    statuses = set(svc.day_log().log.epochs_frame()["status"])
    assert not statuses & {"time_limit", "fallback"}, statuses


def test_an_unknown_wait_time_rule_is_refused(tmp_path, grid) -> None:  # type: ignore[no-untyped-def]
    from microtransit.errors import InputError
    from microtransit.service import Service, Store, sqlite_url

    store = Store(sqlite_url(tmp_path / "svc"))
    with pytest.raises(InputError) as exc:
        Service(grid, grid_scenario(), store, wait_time_by="fastest")  # type: ignore[arg-type]
    store.close()
    assert exc.value.field == "--wait-time-by"


def test_wait_time_outside_the_area_or_for_another_brand_is_empty(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service()
    zone = client.app.state.service.zone
    lat, lon = float(zone.stop_lat[5]), float(zone.stop_lon[5])
    for params in ({"pickup_lat": lat + 1.0, "pickup_lon": lon},
                   {"pickup_lat": lat, "pickup_lon": lon, "brand_id": "taxi"}):
        r = client.get("/gofs/1/en/wait_time", params=params)
        assert r.status_code == 200
        _valid("wait_time", r.json())
        assert r.json()["data"]["wait_times"] == []
    r = client.get("/gofs/1/en/wait_time", params={"pickup_lat": lat, "pickup_lon": lon,
                                                   "brand_id": "microtransit"})
    assert len(r.json()["data"]["wait_times"]) == 1


def test_wait_time_refuses_a_half_point(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service()
    for params, field in (({}, "pickup_lat"), ({"pickup_lat": 33.7}, "pickup_lon"),
                          ({"pickup_lat": 95.0, "pickup_lon": 0.0}, "pickup_lat"),
                          ({"pickup_lat": 33.7, "pickup_lon": -84.3, "drop_off_lat": 33.7},
                           "drop_off_lon"),
                          ({"pickup_lat": "north", "pickup_lon": 0.0}, "pickup_lat")):
        r = client.get("/gofs/1/en/wait_time", params=params)
        assert r.status_code == 422, (params, r.text)
        assert r.json()["error"]["field"] == field
