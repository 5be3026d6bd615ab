"""Prebooked rides and no-shows through the API: their checks, each bad input named and
changing nothing."""

from __future__ import annotations

import pytest

from microtransit.service.core import Service

from .conftest import T0

PLACES = {"pickup": {"stop": "s5"}, "dropoff": {"stop": "s10"}}

BAD_PREBOOK = [
    ("in the past", {**PLACES, "pickup_at": T0 - 1}, "pickup_at"),
    ("beyond the booking horizon", {**PLACES, "pickup_at": T0 + 30 * 3600}, "pickup_at"),
    ("not a time", {**PLACES, "pickup_at": "soon"}, "pickup_at"),
    ("with t_request", {**PLACES, "pickup_at": T0 + 900, "t_request": T0 + 900}, "pickup_at"),
]


@pytest.mark.parametrize(("what", "body", "field"), BAD_PREBOOK, ids=[b[0] for b in BAD_PREBOOK])
def test_a_bad_prebooking_names_the_field_and_changes_nothing(open_service, what, body,
                                                              field) -> None:  # type: ignore[no-untyped-def]
    client = open_service()
    before = client.get("/v1/state").json()
    r = client.post("/v1/requests", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["error"]["field"] == field
    assert client.get("/v1/state").json() == before
    svc: Service = client.app.state.service
    assert svc.store.inputs() == []


def test_a_prebooked_ride_is_planned_from_its_booking(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service()
    assert client.post("/v1/clock/advance", json={"to": T0 + 100}).status_code == 200
    r = client.post("/v1/requests", json={**PLACES, "pickup_at": T0 + 1800})
    assert r.status_code == 201, r.text
    assert r.json()["quoted_pickup_s"] >= T0 + 1800  # never before the time asked for
    client.post("/v1/clock/advance", json={"to": T0 + 200})
    view = client.get("/v1/requests/0").json()
    assert view["status"] == "assigned"  # planned long before its time
    assert view["eta_pickup_s"] >= T0 + 1800
    trips = client.get("/v1/log").json()["trips"]
    row = dict(zip(trips["columns"], trips["data"][0], strict=True))
    assert row["t_booked"] == T0 + 100
    assert row["t_request"] == T0 + 1800
    assert row["t_assigned"] < T0 + 300


def first_pickup(client):  # type: ignore[no-untyped-def]
    """The vehicle of request 0 and its planned pickup time."""
    vid = client.get("/v1/requests/0").json()["vehicle"]
    stops = client.get(f"/v1/vehicles/{vid}/plan").json()["stops"]
    return vid, next(s["eta_s"] for s in stops if 0 in s["board"])


def test_a_no_show_is_checked_then_played(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service(lookahead="none")
    svc: Service = client.app.state.service
    for body in ({**PLACES, "t_request": T0 + 10},
                 {"pickup": {"stop": "s6"}, "dropoff": {"stop": "s9"}, "t_request": T0 + 10}):
        assert client.post("/v1/requests", json=body).status_code == 201
    client.post("/v1/clock/advance", json={"to": T0 + 90})
    vid, t_pick = first_pickup(client)
    client.post("/v1/clock/advance", json={"to": t_pick})  # the vehicle model is behind it

    def post(body, v=vid):  # type: ignore[no-untyped-def]
        return client.post(f"/v1/vehicles/{v}/events", json=body)

    def refused(body, status, field, v=vid):  # type: ignore[no-untyped-def]
        before = [list(e) for e in svc.vehicle_events]
        flags = svc.engine.no_show.copy()
        r = post(body, v)
        assert r.status_code == status, (body, r.text)
        assert r.json()["error"]["field"] == field
        assert [list(e) for e in svc.vehicle_events] == before
        assert (svc.engine.no_show == flags).all()

    refused({"type": "no_show", "request": 0, "t": t_pick}, 409, "type")  # not arrived
    assert post({"type": "arrived", "stop": "s5", "t": t_pick}).status_code == 201
    refused({"type": "no_show", "request": 99, "t": t_pick}, 422, "request")
    refused({"type": "no_show", "request": 0, "t": T0 + 5}, 409, "t")  # out of order
    refused({"type": "acknowledged", "version": 1, "t": t_pick}, 409, "type")  # not asked for
    r = post({"type": "no_show", "request": 0, "t": t_pick})
    assert r.status_code == 201, r.text
    refused({"type": "no_show", "request": 0, "t": t_pick}, 409, "request")  # twice
    refused({"type": "picked_up", "request": 0, "t": t_pick}, 409, "request")
    client.post("/v1/clock/advance", json={"to": t_pick + 60})
    assert client.get("/v1/requests/0").json()["status"] == "no_show"
    trips = client.get("/v1/log").json()["trips"]
    row = dict(zip(trips["columns"], trips["data"][0], strict=True))
    assert (row["status"], row["no_show"], row["t_no_show"]) == ("no_show", True, t_pick)
    # the journal gives the same day back
    again = open_service(lookahead="none")
    assert again.get("/v1/log").json()["trips"] == client.get("/v1/log").json()["trips"]


def test_a_no_show_reported_after_the_vehicle_model_played_the_pickup_is_refused(
        open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service()  # lookahead "epoch": the vehicle model runs ahead of the clock
    assert client.post("/v1/requests", json={**PLACES, "t_request": T0 + 10}).status_code == 201
    client.post("/v1/clock/advance", json={"to": T0 + 90})
    vid, t_pick = first_pickup(client)
    client.post("/v1/clock/advance", json={"to": t_pick})
    client.post(f"/v1/vehicles/{vid}/events", json={"type": "arrived", "stop": "s5", "t": t_pick})
    r = client.post(f"/v1/vehicles/{vid}/events",
                    json={"type": "no_show", "request": 0, "t": t_pick})
    assert r.status_code == 409
    assert r.json()["error"]["field"] == "request"
    assert "--lookahead none" in r.json()["error"]["message"]
    assert not client.app.state.service.engine.no_show[0]


def test_options_stay_with_the_store(open_service) -> None:  # type: ignore[no-untyped-def]
    from microtransit.errors import InputError

    open_service(lookahead="none")
    with pytest.raises(InputError) as err:
        open_service()
    assert err.value.field == "--lookahead"
