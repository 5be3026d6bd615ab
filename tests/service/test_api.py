"""The API v1 on a grid zone: booking, idempotency, the clock, bad input, restart."""

from __future__ import annotations

import json
import os
import time

import pandas as pd
import pytest

from microtransit.config import DispatchParams
from microtransit.demand.response import scenario_response_times
from microtransit.errors import InputError
from microtransit.service.core import Service
from microtransit.service.store import SCHEMA_VERSION, Store, sqlite_url
from microtransit.sim.engine import Engine
from microtransit.sim.run import make_dispatcher

from ..sim.conftest import make_demand
from .conftest import T0, day_rows, grid_scenario


def book(client, p: int, d: int, t: float, pax: int = 1, key: str | None = None):  # type: ignore[no-untyped-def]
    headers = {} if key is None else {"Idempotency-Key": key}
    return client.post("/v1/requests", json={"pickup": {"stop": f"s{p}"},
                                             "dropoff": {"stop": f"s{d}"},
                                             "passengers": pax, "t_request": t},
                       headers=headers)


def drive_day(client, rows) -> None:  # type: ignore[no-untyped-def]
    for k, (p, d, t, pax) in enumerate(rows):
        assert client.post("/v1/clock/advance", json={"to": t}).status_code == 200
        r = book(client, p, d, t, pax, key=f"k{k}")
        assert r.status_code == 201, r.text
        assert r.json()["id"] == k


def service_of(client) -> Service:  # type: ignore[no-untyped-def]
    svc: Service = client.app.state.service
    return svc


def frames(day):  # type: ignore[no-untyped-def]
    ids = tuple(f"r{k}" for k in range(len(day.requests)))
    trips = day.log.trips_frame(day.requests, ids, ids)
    return trips, day.log.legs_frame(), day.log.epochs_frame().drop(columns=["solve_s"])


def assert_the_simulators_day(svc, grid, scenario, rows):  # type: ignore[no-untyped-def]
    """The served day's trips and legs equal the simulator's on ``rows`` (each request
    arriving at its time), and its epochs up to the simulator's last; returns the served
    frames and the simulator's epoch count (the service's clock may run on past it)."""
    whole = Engine(grid, make_demand(rows), scenario, dispatcher=make_dispatcher(scenario),
                   response_times=scenario_response_times(scenario)).run()
    served = frames(svc.day_log())
    (trips, legs, epochs), (s_trips, s_legs, s_epochs) = frames(whole), served
    pd.testing.assert_frame_equal(trips, s_trips)
    pd.testing.assert_frame_equal(legs, s_legs)
    pd.testing.assert_frame_equal(epochs, s_epochs.iloc[:len(epochs)])
    return served, len(epochs)


def test_health_and_schema(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service()
    r = client.get("/v1/health")
    assert r.status_code == 200
    assert r.json()["schema_version"] == SCHEMA_VERSION
    assert r.json()["t"] == T0
    assert client.get("/openapi.json").status_code == 200


def test_store_refuses_newer_schema(tmp_path) -> None:  # type: ignore[no-untyped-def]
    url = sqlite_url(tmp_path)
    store = Store(url)
    assert store.version == SCHEMA_VERSION
    store.set_meta("schema_version", str(SCHEMA_VERSION + 1))
    store.close()
    with pytest.raises(Exception, match="newer than this release"):
        Store(url)


def test_day_through_the_api_equals_the_engine_and_survives_restart(open_service, grid,
                                                                    store_url) -> None:  # type: ignore[no-untyped-def]
    rows = day_rows(11, 30)
    scenario = grid_scenario()
    client = open_service(scenario, db=store_url)
    drive_day(client, rows)
    client.post("/v1/clock/advance", json={"to": T0 + 4 * 3600})
    svc = service_of(client)
    assert svc.engine.finished
    served, n_epochs = assert_the_simulators_day(svc, grid, scenario, rows)
    # the service's clock ran on past the end of the day: those epochs decided nothing
    assert (served[2].iloc[n_epochs:]["status"] == "empty").all()
    states = [client.get(f"/v1/requests/{k}").json()["status"] for k in range(len(rows))]
    assert states == ["completed"] * len(rows)

    # a restart replays the journal, taking every decision from the store: same state,
    # and the dispatcher is never asked again
    class Refuse:
        def prepare(self, day) -> None:  # type: ignore[no-untyped-def]
            pass

        def dispatch(self, **kw):  # type: ignore[no-untyped-def]
            raise AssertionError("a recorded epoch was solved again")

    again = open_service(scenario, db=store_url, dispatcher=Refuse())
    for a, b in zip(served, frames(service_of(again).day_log()), strict=True):
        pd.testing.assert_frame_equal(a, b)
    assert again.get("/v1/state").json() == client.get("/v1/state").json()


def test_idempotency_key(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service()
    first = book(client, 1, 5, T0 + 10, key="abc")
    again = book(client, 1, 5, T0 + 10, key="abc")
    assert first.status_code == again.status_code == 201
    assert first.json() == again.json()
    other = book(client, 2, 5, T0 + 10, key="abc")
    assert other.status_code == 409
    assert other.json()["error"]["field"] == "Idempotency-Key"
    assert len(service_of(client).riders) == 1
    assert len(service_of(client).store.inputs()) == 1


BAD = [
    # (what, body or raw bytes, status, field)
    ("malformed JSON", b'{"pickup": ', 400, "body"),
    ("unknown stop", {"pickup": {"stop": "nowhere"}, "dropoff": {"stop": "s1"}}, 422,
     "pickup.stop"),
    ("point outside the zone", {"pickup": {"lat": 40.0, "lon": -74.0},
                                "dropoff": {"stop": "s1"}}, 422, "pickup"),
    ("too many passengers", {"pickup": {"stop": "s0"}, "dropoff": {"stop": "s1"},
                             "passengers": 7}, 422, "passengers"),
    ("passengers not a number", {"pickup": {"stop": "s0"}, "dropoff": {"stop": "s1"},
                                 "passengers": "2"}, 422, "passengers"),
    ("time in the past", {"pickup": {"stop": "s0"}, "dropoff": {"stop": "s1"},
                          "t_request": T0 - 1}, 422, "t_request"),
    ("beyond the booking horizon", {"pickup": {"stop": "s0"}, "dropoff": {"stop": "s1"},
                                    "t_request": T0 + 30 * 3600}, 422, "t_request"),
    ("same stop", {"pickup": {"stop": "s1"}, "dropoff": {"stop": "s1"}}, 422, "dropoff"),
    ("unknown field", {"pickup": {"stop": "s0"}, "dropoff": {"stop": "s1"}, "x": 1}, 422, "x"),
    ("oversized body", {"pickup": {"stop": "s0"}, "dropoff": {"stop": "s1"},
                        "user_id": "u" * 70_000}, 413, "body"),
]


@pytest.mark.parametrize(("what", "body", "status", "field"), BAD, ids=[b[0] for b in BAD])
def test_bad_input_names_the_field_and_changes_nothing(open_service, what, body, status,
                                                        field) -> None:  # type: ignore[no-untyped-def]
    client = open_service()
    before = client.get("/v1/state").json()
    raw = body if isinstance(body, bytes) else json.dumps(body).encode()
    r = client.post("/v1/requests", content=raw, headers={"content-type": "application/json"})
    assert r.status_code == status, r.text
    assert r.json()["error"]["field"] == field
    assert client.get("/v1/state").json() == before
    assert service_of(client).store.inputs() == []


def test_a_point_snaps_to_the_nearest_stop(open_service, grid) -> None:  # type: ignore[no-untyped-def]
    client = open_service()
    # 50 m north of stop s5, and a point just beyond the area (the stops' hull + 400 m)
    lat, lon = float(grid.stop_lat[5]) + 50 / 111_195, float(grid.stop_lon[5])
    r = client.post("/v1/requests", json={"pickup": {"lat": lat, "lon": lon},
                                          "dropoff": {"stop": "s0"}})
    assert r.status_code == 201, r.text
    assert client.get("/v1/requests/0").json()["pickup_stop"] == "s5"
    far = float(grid.stop_lat.min()) - 450 / 111_195
    r = client.post("/v1/requests", json={"pickup": {"lat": far, "lon": lon},
                                          "dropoff": {"stop": "s0"}})
    assert r.status_code == 422
    assert r.json()["error"]["field"] == "pickup"


def test_clock_does_not_go_back(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service()
    assert client.post("/v1/clock/advance", json={"to": T0 + 100}).json()["epochs"] == 4
    r = client.post("/v1/clock/advance", json={"to": T0 + 50})
    assert r.status_code == 409
    assert r.json()["error"]["field"] == "to"
    assert client.post("/v1/clock/advance", json={"to": T0 + 100}).json()["epochs"] == 0
    assert client.get("/v1/requests/0").status_code == 404
    assert client.get("/v1/vehicles/9/plan").status_code == 404


def faulty_dispatcher(scenario, failing: set[int]):  # type: ignore[no-untyped-def]
    """Column generation whose k-th solver (0-based, k in ``failing``) fails to start."""
    from microtransit.dispatch import ColumnGenerationDispatcher, HighsSolver
    from microtransit.errors import SolverError

    made = [0]

    def factory() -> HighsSolver:
        made[0] += 1
        if made[0] - 1 in failing:
            raise SolverError("injected: the solver did not start")
        return HighsSolver()

    return ColumnGenerationDispatcher(scenario.dispatch, solver_factory=factory)


def test_failing_solver_falls_back_as_in_the_simulator(open_service, grid) -> None:  # type: ignore[no-untyped-def]
    rows = day_rows(3, 12)
    scenario = grid_scenario()
    client = open_service(scenario, dispatcher=faulty_dispatcher(scenario, {1, 3}))
    drive_day(client, rows)
    while not client.post("/v1/clock/advance",
                          json={"to": service_of(client).engine.t_epoch + 30}).json()["finished"]:
        pass
    whole = Engine(grid, make_demand(rows), scenario,
                   dispatcher=faulty_dispatcher(scenario, {1, 3}),
                   response_times=scenario_response_times(scenario)).run()
    served = frames(service_of(client).day_log())
    for a, b in zip(frames(whole), served, strict=True):
        pd.testing.assert_frame_equal(a, b)
    epochs = served[2]
    assert (epochs["status"] == "fallback").sum() == 2
    assert epochs.loc[epochs["status"] == "fallback", "fallback_reason"].str.contains(
        "injected").all()
    assert [client.get(f"/v1/requests/{k}").json()["status"] for k in range(len(rows))] == \
        ["completed"] * len(rows)


def test_wall_clock_follows_the_time_of_day(open_service) -> None:  # type: ignore[no-untyped-def]
    import datetime as dt
    import threading

    client = open_service(clock="wall")
    r = client.post("/v1/clock/advance", json={"to": T0 + 60})
    assert r.status_code == 409
    assert r.json()["error"]["field"] == "to"
    svc = service_of(client)
    stop = threading.Event()
    ticker = threading.Thread(target=svc.run_wall_clock, args=(stop,))
    ticker.start()
    try:
        now = dt.datetime.now()
        tod = now.hour * 3600 + now.minute * 60 + now.second
        deadline = time.monotonic() + 120
        while svc.now < min(tod, T0 + 1) and tod > T0 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        stop.set()
        ticker.join(timeout=60)
    assert not ticker.is_alive()
    if tod > T0:  # after the start of service: the clock is the time of day
        assert tod - 5 <= svc.now <= tod + 120
        assert svc.engine.t_epoch >= svc.now  # every epoch started before it decided
    else:
        assert svc.now == T0


def test_vehicle_events_are_checked_against_the_plan(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service()
    assert book(client, 5, 10, T0 + 10).status_code == 201
    assert book(client, 6, 9, T0 + 10).status_code == 201
    client.post("/v1/clock/advance", json={"to": T0 + 90})
    svc = service_of(client)
    vid = client.get("/v1/requests/0").json()["vehicle"]
    other = client.get("/v1/requests/1").json()["vehicle"]
    assert vid is not None
    assert other is not None
    mine, theirs = (0, 1) if vid != other else (0, None)

    def post(body, v=vid):  # type: ignore[no-untyped-def]
        return client.post(f"/v1/vehicles/{v}/events", json=body)

    def refused(body, status, field, v=vid):  # type: ignore[no-untyped-def]
        before = [list(e) for e in svc.vehicle_events]
        r = post(body, v)
        assert r.status_code == status, (body, r.text)
        assert r.json()["error"]["field"] == field
        assert [list(e) for e in svc.vehicle_events] == before  # nothing changed

    refused({"type": "picked_up", "request": mine, "t": T0 + 60}, 409, "type")  # not arrived
    refused({"type": "teleported", "t": T0 + 60}, 422, "type")
    refused({"type": "arrived", "stop": "nowhere", "t": T0 + 60}, 422, "stop")
    refused({"type": "arrived", "stop": "s5", "t": T0 + 500}, 422, "t")  # after the clock
    assert post({"type": "arrived", "stop": "s5", "t": T0 + 70}).status_code == 201
    refused({"type": "departed", "stop": "s6", "t": T0 + 71}, 409, "type")
    refused({"type": "arrived", "stop": "s6", "t": T0 + 60}, 409, "t")  # out of order
    if theirs is not None:  # a request on another vehicle's plan
        refused({"type": "picked_up", "request": theirs, "t": T0 + 75}, 422, "request")
    refused({"type": "picked_up", "request": 99, "t": T0 + 75}, 422, "request")
    refused({"type": "dropped_off", "request": mine, "t": T0 + 75}, 409, "type")
    assert post({"type": "picked_up", "request": mine, "t": T0 + 75}).status_code == 201
    refused({"type": "picked_up", "request": mine, "t": T0 + 76}, 409, "request")  # twice
    assert post({"type": "departed", "stop": "s5", "t": T0 + 80}).status_code == 201
    assert post({"type": "position", "lat": 33.7, "lon": -84.3, "t": T0 + 85}).status_code == 201
    refused({"type": "dropped_off", "request": mine, "t": T0 + 86}, 409, "type")
    assert client.get("/v1/requests/0").json()["reported"] == {"picked_up": T0 + 75}
    refused({"type": "arrived", "stop": "s5", "t": T0 + 60}, 404, "id", v=42)


def test_store_migrates_one_version_at_a_time(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import sqlalchemy as sa

    from microtransit.service import store as store_mod

    url = sqlite_url(tmp_path)
    first = Store(url)
    first.append("advance", {"to": 1.0}, status_code=200, response={})
    first.close()

    def add_note(conn) -> None:  # type: ignore[no-untyped-def]
        conn.execute(sa.text("ALTER TABLE inputs ADD COLUMN note TEXT"))

    monkeypatch.setattr(store_mod, "SCHEMA_VERSION", SCHEMA_VERSION + 1)
    monkeypatch.setattr(store_mod, "MIGRATIONS", [*store_mod.MIGRATIONS,
                                                  (SCHEMA_VERSION + 1, add_note)])
    upgraded = Store(url)
    assert upgraded.version == SCHEMA_VERSION + 1
    assert [i.body for i in upgraded.inputs()] == [{"to": 1.0}]  # the journal kept
    with upgraded.engine.connect() as conn:
        cols = {r[1] for r in conn.execute(sa.text("PRAGMA table_info(inputs)"))}
    assert "note" in cols
    upgraded.close()
    assert Store(url).version == SCHEMA_VERSION + 1  # opening again migrates nothing


def test_store_of_another_scenario_is_refused(open_service, tmp_path) -> None:  # type: ignore[no-untyped-def]
    from microtransit.errors import InputError

    open_service(grid_scenario(fleet=3))
    with pytest.raises(InputError) as exc:
        open_service(grid_scenario(fleet=4))
    assert exc.value.field == "--db"


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_a_booking_carries_the_days_quote_and_promise(open_service, dispatcher,
                                                       tmp_path) -> None:  # type: ignore[no-untyped-def]
    # dispatch.quote = "at-request": the reply is the quote and promise the day then gives
    # the ride at its first decision (nothing else booked meanwhile), and GET shows them
    scenario = grid_scenario(dispatcher=dispatcher,
                             dispatch=DispatchParams(quote="at-request", max_wait_s=400.0))
    client = open_service(scenario)
    replies = []
    for k, (p, d, _, pax) in enumerate(day_rows(5, 6)):
        t = T0 + 10.0 + 150.0 * k  # one booking at a time: each decided before the next
        client.post("/v1/clock/advance", json={"to": t})
        r = book(client, p, d, t, pax, key=f"q{k}")
        assert r.status_code == 201, r.text
        replies.append(r.json())
        client.post("/v1/clock/advance", json={"to": t + 120})  # past its decision
    trips = frames(service_of(client).day_log())[0]
    for k, reply in enumerate(replies):
        row, view = trips.iloc[k], client.get(f"/v1/requests/{k}").json()
        if reply["quoted_pickup_s"] is None:
            assert row.status == "rejected"
            assert view["status"] == "rejected"
            continue
        assert reply["quoted_pickup_s"] == row.quoted_pickup == view["quoted_pickup_s"]
        assert reply["promised_pickup_by_s"] == row.promised_pickup_by
        assert row.promised_pickup_by == min(row.quoted_pickup + 300.0, row.t_request + 400.0)
    assert any(r["quoted_pickup_s"] is not None for r in replies)
    # one shuttle at stop 0 cannot reach stop 15 (240 s) within 60 s: no offer, rejected
    far = open_service(grid_scenario(fleet=1, dispatcher=dispatcher, dispatch=DispatchParams(
        quote="at-request", max_wait_s=60.0)), db=sqlite_url(tmp_path / "far"))
    reply = book(far, 15, 14, T0 + 10).json()
    assert reply["quoted_pickup_s"] is None
    assert reply["promised_pickup_by_s"] is None
    far.post("/v1/clock/advance", json={"to": T0 + 120})
    assert far.get("/v1/requests/0").json()["status"] == "rejected"


def _quote_from_scratch(svc: Service, pickup: int, t_req: float) -> float:
    """The booking quote's rule computed vehicle by vehicle, nothing kept between calls."""
    from microtransit.dispatch.routes import evaluate_route

    eng = svc.engine
    epoch_s = svc.scenario.dispatch.epoch_s
    t_dec = eng.service_start_s + (int((t_req - eng.service_start_s) // epoch_s) + 1) * epoch_s
    best = float("inf")
    for v in eng.vehicles:
        st, _ = eng._planning_state(v, t_dec)
        end_stop, end_t = st.origin_stop, st.t_ready
        if st.plan:
            ev = evaluate_route(st, st.plan, eng.requests, eng.times, eng.params)
            end_stop, end_t = eng.requests.stop_of(st.plan[-1]), ev.end_s
        row = (st.origin_times if end_stop < 0 and st.origin_times is not None
               else eng.times[end_stop])
        best = min(best, max(end_t, t_dec) + float(row[pickup]))
    return best


@pytest.mark.parametrize("sfl", ["II", "III"])
def test_the_booking_quote_kept_between_changes_is_the_quote_from_scratch(
        open_service, sfl: str) -> None:  # type: ignore[no-untyped-def]
    # the plans' ends are kept per decision time until the vehicles change (an epoch, a
    # cancellation): every quote must be the one computed afresh at that moment
    client = open_service(grid_scenario(sfl=sfl, dispatcher="insertion"))
    svc = service_of(client)
    checked = 0
    for k, (p, d, t, pax) in enumerate(day_rows(21, 40)):
        assert client.post("/v1/clock/advance", json={"to": t}).status_code == 200
        ids = []
        for t_req in (t, t + 95.0):  # now, and for a later decision
            want = _quote_from_scratch(svc, p, t_req)
            r = book(client, p, d, t_req, pax)
            assert r.status_code == 201, r.text
            assert r.json()["quoted_pickup_s"] == want
            ids.append(r.json()["id"])
            checked += 1
        if k % 7 == 3:
            assert client.delete(f"/v1/requests/{ids[0]}").status_code == 200, ids
    assert checked == 80
    assert len({round(x) for x in [_quote_from_scratch(svc, s, svc.now)
                                   for s in range(16)]}) > 1  # the plans differ by stop


@pytest.mark.parametrize("sfl", ["II", "III"])
def test_decisions_in_a_process_of_their_own_are_the_same(open_service, grid,
                                                          sfl: str) -> None:  # type: ignore[no-untyped-def]
    # --decisions process: the scenario's dispatcher (column generation here) and MPC
    # rebalancer in a child process, the same day row for row as the engine's
    rows = day_rows(11, 30)
    scenario = grid_scenario(sfl=sfl)
    client = open_service(scenario, decisions="process", decisions_nice=5)
    svc = service_of(client)
    try:
        assert svc.decider is not None
        assert svc.decider.ready  # built before the service answers
        child = svc.decider.pid
        assert child is not None
        assert child != os.getpid()
        drive_day(client, rows)
        # it decides at the lower scheduling priority asked for (the API first)
        assert os.getpriority(os.PRIO_PROCESS, child) == min(
            19, os.getpriority(os.PRIO_PROCESS, 0) + 5)
        client.post("/v1/clock/advance", json={"to": T0 + 4 * 3600})
        assert svc.engine.finished
        assert svc.decider._proc.is_alive()  # it decided throughout: nothing fell back
        served = frames(svc.day_log())
    finally:
        svc.close()
    assert not svc.decider._proc.is_alive()
    whole = Engine(grid, make_demand(rows), scenario, dispatcher=make_dispatcher(scenario),
                   response_times=scenario_response_times(scenario)).run()
    trips, legs, epochs = frames(whole)
    pd.testing.assert_frame_equal(trips, served[0])
    pd.testing.assert_frame_equal(legs, served[1])
    pd.testing.assert_frame_equal(epochs, served[2].iloc[:len(epochs)])


def test_decisions_in_a_process_fall_back_to_this_one_when_the_child_dies(
        open_service, grid) -> None:  # type: ignore[no-untyped-def]
    rows = day_rows(12, 20)
    scenario = grid_scenario(dispatcher="insertion")
    client = open_service(scenario, decisions="process")
    svc = service_of(client)
    try:
        drive_day(client, rows[:10])
        svc.decider._proc.kill()  # type: ignore[union-attr]
        svc.decider._proc.join()  # type: ignore[union-attr]
        for k, (p, d, t, pax) in enumerate(rows[10:], start=10):
            assert client.post("/v1/clock/advance", json={"to": t}).status_code == 200
            assert book(client, p, d, t, pax, key=f"k{k}").status_code == 201
        client.post("/v1/clock/advance", json={"to": T0 + 4 * 3600})
        assert svc.engine.finished
        served = frames(svc.day_log())
    finally:
        svc.close()
    whole = Engine(grid, make_demand(rows), scenario, dispatcher=make_dispatcher(scenario),
                   response_times=scenario_response_times(scenario)).run()
    pd.testing.assert_frame_equal(frames(whole)[0], served[0])
    pd.testing.assert_frame_equal(frames(whole)[1], served[1])


def test_decisions_in_a_process_take_no_dispatcher_of_the_callers(tmp_path, grid) -> None:  # type: ignore[no-untyped-def]
    store = Store(sqlite_url(tmp_path / "svc"))
    for kw in ({"decisions": "elsewhere"},
               {"decisions": "process", "dispatcher": make_dispatcher(grid_scenario())}):
        with pytest.raises(InputError) as exc:
            Service(grid, grid_scenario(), store, **kw)  # type: ignore[arg-type]
        assert exc.value.field == "--decisions"
    with pytest.raises(InputError) as exc:
        Service(grid, grid_scenario(), store, decisions="process", decisions_nice=20)
    assert exc.value.field == "--decisions-nice"
    store.close()


def test_a_sqlite_store_syncs_as_asked(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import sqlalchemy as sa

    for asked, pragma in (("full", 2), ("normal", 1)):
        store = Store(sqlite_url(tmp_path / asked), synchronous=asked)
        with store.engine.connect() as conn:
            assert conn.execute(sa.text("PRAGMA synchronous")).scalar() == pragma
            assert conn.execute(sa.text("PRAGMA journal_mode")).scalar() == "wal"
        store.close()
    with pytest.raises(InputError) as exc:
        Store(sqlite_url(tmp_path / "x"), synchronous="off")
    assert exc.value.field == "--sqlite-synchronous"
    assert not (tmp_path / "x").exists()  # refused before anything is made
