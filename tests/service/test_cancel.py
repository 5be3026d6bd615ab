"""``DELETE /v1/requests/{id}``: a rider cancels before pickup, by the engine's own
cancellation (docs/service.md "API v1"), journalled and rebuilt on restart; a replay of a
day with ``t_cancel`` equals ``run``."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

from microtransit.demand import read_requests
from microtransit.demand.response import scenario_response_times
from microtransit.service.replay import replay
from microtransit.service.store import sqlite_url
from microtransit.sim import simulate
from microtransit.sim.engine import Engine
from microtransit.sim.run import make_dispatcher

from ..sim.conftest import make_demand
from .conftest import T0, assert_replay_equals_run, day_rows, grid_scenario
from .test_api import book, frames, service_of
from .test_replay import write_day


def picked_up_at(client, n: int) -> float:  # type: ignore[no-untyped-def]
    """When the engine's vehicle model picked request ``n`` up (NaN: not yet)."""
    eng = service_of(client).engine
    return float(eng.log.t_pickup[n]) if n < eng.n else math.nan


def cancels_in_store(client) -> int:  # type: ignore[no-untyped-def]
    return sum(inp.kind == "cancel" for inp in service_of(client).store.inputs())


def test_cancel_before_pickup_frees_the_place_as_the_engine_does(open_service, grid,
                                                                  tmp_path) -> None:  # type: ignore[no-untyped-def]
    scenario = grid_scenario(fleet=1)
    rows = [(1, 14, T0 + 10.0, 1), (2, 13, T0 + 20.0, 1)]
    db = sqlite_url(tmp_path / "svc")
    client = open_service(scenario, db=db)
    for p, d, t, pax in rows:
        assert book(client, p, d, t, pax).status_code == 201
    client.post("/v1/clock/advance", json={"to": T0 + 90})
    assert client.get("/v1/requests/1").json()["status"] == "assigned"
    t_cancel = T0 + 90
    r = client.delete("/v1/requests/1")
    assert r.status_code == 200, r.text
    first = r.json()
    assert first == {"id": 1, "request_id": "r1", "status": "cancelled", "t_cancel": t_cancel}
    assert client.get("/v1/requests/1").json()["status"] == "cancelled"
    # the plan no longer shows the cancelled rider
    plan = client.get("/v1/vehicles/0/plan").json()
    assert all(1 not in s["board"] + s["alight"] for s in plan["stops"])
    # idempotent: the same answer, one effect
    again = client.delete("/v1/requests/1", params={"at": T0 + 500})
    assert again.status_code == 200
    assert again.json() == first
    assert cancels_in_store(client) == 1
    client.post("/v1/clock/advance", json={"to": T0 + 4 * 3600})
    svc = service_of(client)
    assert svc.engine.finished
    assert svc.engine.log.status[1] == "cancelled"
    # the same day in the engine, the cancellation in the request table from the start
    demand = dataclasses.replace(make_demand([r[:3] for r in rows]),
                                 t_cancel=np.array([np.nan, t_cancel]))
    whole = Engine(grid, demand, scenario, dispatcher=make_dispatcher(scenario),
                   response_times=scenario_response_times(scenario)).run()
    (trips, legs, _), (s_trips, s_legs, _) = frames(whole), frames(svc.day_log())
    pd.testing.assert_frame_equal(trips, s_trips)
    pd.testing.assert_frame_equal(legs, s_legs)
    assert trips["status"].tolist() == ["served", "cancelled"]
    # a restart rebuilds the cancellation from the store
    state = client.get("/v1/state").json()
    again_client = open_service(scenario, db=db)
    assert again_client.get("/v1/requests/1").json()["status"] == "cancelled"
    assert again_client.get("/v1/state").json() == state
    for a, b in zip(frames(svc.day_log()), frames(service_of(again_client).day_log()),
                    strict=True):
        pd.testing.assert_frame_equal(a, b)


def test_cancel_refused_after_pickup_and_for_unknown_ids(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service(grid_scenario(fleet=1))
    assert book(client, 1, 14, T0 + 10).status_code == 201
    assert client.delete("/v1/requests/7").status_code == 404
    r = client.delete("/v1/requests/0", params={"at": T0 - 5})
    assert r.status_code == 422
    assert r.json()["error"]["field"] == "at"
    svc = service_of(client)
    t = T0 + 30.0
    while math.isnan(picked_up_at(client, 0)) or picked_up_at(client, 0) > svc.now:
        t += 30.0
        client.post("/v1/clock/advance", json={"to": t})
    assert client.get("/v1/requests/0").json()["status"] == "onboard"
    r = client.delete("/v1/requests/0")
    assert r.status_code == 409
    assert r.json()["error"]["field"] == "id"
    assert "onboard" in r.json()["error"]["message"]
    client.post("/v1/clock/advance", json={"to": T0 + 3600})
    r = client.delete("/v1/requests/0")
    assert r.status_code == 409
    assert "completed" in r.json()["error"]["message"]
    assert cancels_in_store(client) == 0
    assert client.get("/v1/requests/0").json()["status"] == "completed"


def test_cancel_too_late_within_the_epoch_under_way(open_service) -> None:  # type: ignore[no-untyped-def]
    """The vehicle model carries plans out up to the next epoch start: a pickup it has made
    after the clock is committed, and a cancellation then is refused (409)."""
    client = open_service(grid_scenario(fleet=1))
    svc = service_of(client)
    assert book(client, 1, 14, T0 + 10).status_code == 201
    t = T0 + 5.0
    while math.isnan(picked_up_at(client, 0)):
        t += 5.0
        client.post("/v1/clock/advance", json={"to": t})
    t_pick = picked_up_at(client, 0)
    assert t_pick > svc.now  # made by the vehicle model ahead of the clock
    assert client.get("/v1/requests/0").json()["status"] == "assigned"
    r = client.delete("/v1/requests/0")
    assert r.status_code == 409
    assert "too late" in r.json()["error"]["message"]
    # a cancellation set for after the pickup: the rider rides on, as in a simulated day
    r = client.delete("/v1/requests/0", params={"at": t_pick + 1})
    assert r.status_code == 409
    assert r.json()["error"]["field"] == "at"
    assert cancels_in_store(client) == 0


def test_a_cancellation_set_ahead_takes_effect_at_its_time(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service(grid_scenario(fleet=1))
    assert book(client, 1, 14, T0 + 10).status_code == 201
    assert book(client, 3, 12, T0 + 10).status_code == 201
    r = client.delete("/v1/requests/1", params={"at": T0 + 40})
    assert r.status_code == 200
    assert r.json()["status"] == "pending"  # not yet: the rider cancels at T0 + 40
    assert r.json()["t_cancel"] == T0 + 40
    client.post("/v1/clock/advance", json={"to": T0 + 40})
    assert client.get("/v1/requests/1").json()["status"] == "cancelled"


@pytest.mark.parametrize(("sfl", "preset"), [("II", "paper"), ("III", "service")])
def test_replay_with_cancellations_equals_run(open_service, grid, tmp_path, sfl,
                                              preset) -> None:  # type: ignore[no-untyped-def]
    rows = day_rows(5, 25)
    day = tmp_path / "day.csv"
    write_day(day, rows)
    table = pd.read_csv(day)
    # every third rider cancels: soon after booking (before any decision), a few minutes
    # on (assigned, before the pickup, or too late), or long after (on board or done)
    offsets = [15.0, 240.0, 480.0, 2400.0]
    t_cancel = [round(r[2], 1) + offsets[(k // 3) % 4] if k % 3 == 0 else math.nan
                for k, r in enumerate(rows)]
    table["t_cancel"] = t_cancel
    table.to_csv(day, index=False)
    scenario = grid_scenario(sfl=sfl).with_overrides({"dispatch.preset": preset})
    client = open_service(scenario)
    out = replay(day, client, out_dir=tmp_path / "run", zone=grid)
    demand = read_requests(day, grid, capacity=scenario.dispatch.capacity,
                           service=scenario.service_window)
    run = simulate(grid, demand, scenario)
    got = out.result
    statuses = run.trips["status"].value_counts().to_dict()
    assert statuses.get("cancelled", 0) >= 3  # the case is not empty
    served_late = run.trips[(run.trips["status"] == "served") & run.trips["t_cancel"].notna()]
    assert len(served_late) >= 1  # and some cancellations came too late
    assert_replay_equals_run(run, got)


def test_engine_refuses_a_cancellation_it_could_not_honour(grid) -> None:  # type: ignore[no-untyped-def]
    from microtransit.errors import InputError

    scenario = grid_scenario(fleet=1)
    eng = Engine(grid, make_demand([(1, 14, T0 + 10.0)]), scenario,
                 dispatcher=make_dispatcher(scenario),
                 response_times=scenario_response_times(scenario))
    eng.advance_to(T0 + 91)  # epochs at T0, +30, +60, +90 simulated
    with pytest.raises(InputError, match="current epoch") as err:
        eng.cancel_request(0, T0 + 90)  # the epoch at T0 + 90 would have acted on it
    assert err.value.field == "t_cancel"
    with pytest.raises(InputError, match="no request"):
        eng.cancel_request(5, T0 + 100)
    n = eng.add_request(pickup=2, dropoff=13, passengers=1, t_request=T0 + 100)
    with pytest.raises(InputError, match="before the request"):
        eng.cancel_request(n, T0 + 95)
    assert math.isnan(eng.log.t_cancel[0])  # nothing changed
    eng.cancel_request(n, T0 + 100)
    eng.cancel_request(n, T0 + 500)  # the first cancellation stands
    eng.advance_to(T0 + 200)
    assert eng.log.status[n] == "cancelled"
    assert eng.log.t_cancel[n] == T0 + 100
