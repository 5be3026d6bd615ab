"""``--acknowledge required``: a human driver given work acts once it acknowledges."""

from __future__ import annotations

import pandas as pd
import pytest

from microtransit.demand import read_requests
from microtransit.errors import InputError
from microtransit.service.core import Service
from microtransit.service.replay import frame, replay
from microtransit.sim import simulate

from .conftest import T0, assert_replay_equals_run, day_rows, grid_scenario
from .test_replay import write_day


@pytest.mark.parametrize("sfl", ["I", "II"])
def test_replay_acknowledging_by_the_driver_model_equals_run(open_service, grid, tmp_path,
                                                            sfl) -> None:  # type: ignore[no-untyped-def]
    day = tmp_path / "day.csv"
    # six shuttles: work given to several at one epoch, acknowledged in another order
    write_day(day, day_rows(7, 30))
    scenario = grid_scenario(sfl=sfl, fleet=6)
    client = open_service(scenario, acknowledge="required")
    out = replay(day, client, zone=grid)
    demand = read_requests(day, grid, capacity=scenario.dispatch.capacity,
                           service=scenario.service_window)
    run = simulate(grid, demand, scenario)
    got = out.result
    assert_replay_equals_run(run, got, responses=True)
    svc: Service = client.app.state.service
    acks = [e for evs in svc.vehicle_events for e in evs if e["type"] == "acknowledged"]
    # every response of the day was an acknowledgement (SFL II's model takes no delay:
    # its drivers acknowledge at once, and nothing is recorded)
    assert acks
    if sfl == "I":
        assert len(acks) == len(run.responses)
    else:
        assert run.responses.empty


def one_ride(open_service, late_s: float):  # type: ignore[no-untyped-def]
    """One shuttle at SFL I, one ride; its driver acknowledges ``late_s`` after the driver
    model would. Returns the trip's row, when the work was given, the model's delay."""
    client = open_service(grid_scenario(sfl="I", fleet=1), acknowledge="required")
    r = client.post("/v1/requests", json={"pickup": {"stop": "s5"}, "dropoff": {"stop": "s10"},
                                          "t_request": T0 + 10})
    assert r.status_code == 201
    client.post("/v1/clock/advance", json={"to": T0 + 90})
    plan = client.get("/v1/vehicles/0/plan").json()
    wait = plan["awaiting_ack"]
    assert wait is not None
    t_ack = wait["since_s"] + wait["model_delay_s"] + late_s
    client.post("/v1/clock/advance", json={"to": t_ack})
    r = client.post("/v1/vehicles/0/events", json={"type": "acknowledged", "t": t_ack,
                                                   "version": plan["version"]})
    assert r.status_code == 201, r.text
    t = t_ack
    while not client.post("/v1/clock/advance", json={"to": t}).json()["finished"]:
        later = client.get("/v1/vehicles/0/plan").json()
        if later["awaiting_ack"]:  # sent home after the ride: acknowledged at once
            assert client.post("/v1/vehicles/0/events", json={
                "type": "acknowledged", "t": t,
                "version": later["version"]}).status_code == 201
        t += 30.0
    log = client.get("/v1/log").json()
    trips = log["trips"]
    return (dict(zip(trips["columns"], trips["data"][0], strict=True)), wait["since_s"],
            wait["model_delay_s"], log["responses"]["data"])


def test_a_late_acknowledgement_delays_the_ride_by_exactly_that(open_service, grid, tmp_path,
                                                                 ) -> None:  # type: ignore[no-untyped-def]
    on_time, given, d, responses = one_ride(open_service, 0.0)
    (tmp_path / "svc").rename(tmp_path / "svc-on-time")
    late, given_late, d_late, responses_late = one_ride(open_service, 60.0)
    assert (given_late, d_late) == (given, d)  # the same work, the same model delay
    # the shuttle stands at its first stop: it leaves when its driver acknowledges and
    # drives straight to the pickup
    start = grid.stop_index["s0"]
    drive = float(grid.time_s[start, grid.stop_index["s5"]])
    assert on_time["t_pickup"] == given + d + drive
    assert late["t_pickup"] == on_time["t_pickup"] + 60.0
    assert late["t_dropoff"] == on_time["t_dropoff"] + 60.0
    assert responses[0] == [0, given, d]
    assert responses_late[0] == [0, given, d + 60.0]


def test_acknowledgements_are_checked(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service(grid_scenario(sfl="I", fleet=1), acknowledge="required")
    svc: Service = client.app.state.service
    client.post("/v1/clock/advance", json={"to": T0 + 5})

    def refused(body, status, field):  # type: ignore[no-untyped-def]
        before = [list(e) for e in svc.vehicle_events]
        r = client.post("/v1/vehicles/0/events", json=body)
        assert r.status_code == status, (body, r.text)
        assert r.json()["error"]["field"] == field
        assert [list(e) for e in svc.vehicle_events] == before
        assert svc.engine.vehicles[0].awaiting == awaiting

    awaiting = None
    refused({"type": "acknowledged", "version": 0, "t": T0 + 5}, 409, "type")  # no work
    client.post("/v1/requests", json={"pickup": {"stop": "s5"}, "dropoff": {"stop": "s10"},
                                      "t_request": T0 + 10})
    client.post("/v1/clock/advance", json={"to": T0 + 90})
    plan = client.get("/v1/vehicles/0/plan").json()
    awaiting = svc.engine.vehicles[0].awaiting
    assert awaiting is not None
    version, since = plan["version"], plan["awaiting_ack"]["since_s"]
    refused({"type": "acknowledged", "t": T0 + 90}, 422, "version")
    refused({"type": "acknowledged", "version": version - 1, "t": T0 + 90}, 409, "version")
    refused({"type": "acknowledged", "version": version, "t": since - 1}, 409, "t")
    refused({"type": "acknowledged", "version": version, "t": T0 + 95}, 422, "t")  # future
    assert client.post("/v1/vehicles/0/events", json={
        "type": "acknowledged", "version": version, "t": T0 + 90}).status_code == 201
    assert svc.engine.vehicles[0].awaiting is None
    client.post("/v1/clock/advance", json={"to": T0 + 400})
    # a restart replays the acknowledgement from the journal: the same day
    again = open_service(grid_scenario(sfl="I", fleet=1), acknowledge="required")
    first, second = client.get("/v1/log").json(), again.get("/v1/log").json()
    for table in ("trips", "legs", "responses"):
        assert second[table] == first[table]
    epochs = [frame(x["epochs"]).drop(columns=["solve_s"]) for x in (first, second)]
    pd.testing.assert_frame_equal(*epochs)
    assert again.get("/v1/vehicles").json() == client.get("/v1/vehicles").json()


def test_acknowledgements_need_drivers_and_the_model_behind_the_clock(open_service) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InputError) as err:
        open_service(grid_scenario(sfl="III"), acknowledge="required")
    assert err.value.field == "--acknowledge"
    with pytest.raises(InputError) as err:
        open_service(grid_scenario(sfl="I"), acknowledge="required", lookahead="epoch")
    assert err.value.field == "--lookahead"


def test_a_wait_time_quote_takes_the_driver_models_response(open_service, grid, tmp_path,
                                                            ) -> None:  # type: ignore[no-untyped-def]
    """Nobody acknowledges in the quote's copy of the day: a shuttle waiting for one leaves
    there when the driver model would (the quote is the one of a service without
    acknowledgements), and the day itself still waits."""
    from microtransit.gofs.wait_time import quote_pickup

    quotes = []
    for ack in ("required", "off"):
        client = open_service(grid_scenario(sfl="I", fleet=1), acknowledge=ack,
                              lookahead="none")
        svc: Service = client.app.state.service
        client.post("/v1/requests", json={"pickup": {"stop": "s5"},
                                          "dropoff": {"stop": "s10"}, "t_request": T0 + 10})
        client.post("/v1/clock/advance", json={"to": T0 + 90})
        waiting = svc.engine.vehicles[0].awaiting
        assert (waiting is not None) == (ack == "required")
        quotes.append(quote_pickup(svc.engine, pickup=grid.stop_index["s6"],
                                   dropoff=grid.stop_index["s9"], t_request=svc.now))
        assert svc.engine.vehicles[0].awaiting == waiting
        (tmp_path / "svc").rename(tmp_path / f"svc-{ack}")
    assert quotes[0] is not None
    assert quotes[0] == quotes[1]
