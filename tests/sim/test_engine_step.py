"""The engine driven epoch by epoch with requests added while it runs (the service's way)
decides exactly as :meth:`Engine.run` over the whole day."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from microtransit.config import Scenario
from microtransit.demand.response import scenario_response_times
from microtransit.errors import InputError
from microtransit.sim.engine import Engine
from microtransit.sim.run import make_dispatcher
from microtransit.zone import grid_zone

from .conftest import make_demand

T0 = 6 * 3600.0


def random_rows(seed: int, n: int, stops: int) -> list[tuple[int, int, float, int]]:
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        p, d = rng.choice(stops, size=2, replace=False)
        # whole epochs now and then, so that arrivals exactly at an epoch start are tried
        t = T0 + (30.0 * int(rng.integers(0, 60)) if rng.random() < 0.3
                  else float(rng.uniform(0, 1800)))
        rows.append((int(p), int(d), t, int(rng.integers(1, 3))))
    rows.sort(key=lambda r: r[2])
    return rows


def engine(zone, demand, scenario: Scenario) -> Engine:  # type: ignore[no-untyped-def]
    return Engine(zone, demand, scenario, dispatcher=make_dispatcher(scenario),
                  response_times=scenario_response_times(scenario))


def tables(day) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:  # type: ignore[no-untyped-def]
    trips = day.log.trips_frame(day.requests, tuple(f"r{k}" for k in range(len(day.requests))),
                                tuple(f"u{k}" for k in range(len(day.requests))))
    epochs = day.log.epochs_frame().drop(columns=["solve_s"])
    return trips, day.log.legs_frame(), epochs


# not SFL IV: its idle stops of a shift are set from the whole day's requests in that
# shift (docs/design.md §7), which a day fed request by request does not know ahead
@pytest.mark.parametrize(("sfl", "preset"), [("II", "paper"), ("I", "paper"), ("III", "paper"),
                                             ("III", "service"), ("II", "service")])
def test_stepping_with_added_requests_equals_run(sfl: str, preset: str) -> None:
    zone = grid_zone(4, 4, idle_stops=(0, 15))
    rows = random_rows(7, 40, 16)
    scenario = Scenario(zone="grid", fleet=3, sfl=sfl, seed=3).with_overrides(
        {"dispatch.preset": preset})
    whole = engine(zone, make_demand(rows), scenario).run()

    live = engine(zone, make_demand([]), scenario)
    for p, d, t, pax in rows:  # each request given when the clock reaches its time
        live.advance_to(t)
        live.add_request(pickup=p, dropoff=d, passengers=pax, t_request=t)
    while not live.finished:
        live.step()
    for a, b in zip(tables(whole), tables(live.day_log()), strict=True):
        pd.testing.assert_frame_equal(a, b)
    assert whole.idle_schedule == live.day_log().idle_schedule


def test_reading_the_log_between_epochs_changes_nothing() -> None:
    # the service reads the day (GET /v1/log: Engine.day_log) between bookings and clock
    # advances; that merges the added requests early, and the next epoch must still show
    # them to the dispatcher (it once did not: the booking stayed pending for ever)
    zone = grid_zone(4, 4, idle_stops=(0, 15))
    rows = random_rows(11, 25, 16)
    scenario = Scenario(zone="grid", fleet=3, sfl="II", seed=1)
    whole = engine(zone, make_demand(rows), scenario).run()
    live = engine(zone, make_demand([]), scenario)
    for p, d, t, pax in rows:
        live.advance_to(t)
        live.add_request(pickup=p, dropoff=d, passengers=pax, t_request=t)
        live.day_log()  # read after every booking
    while not live.finished:
        live.step()
    for a, b in zip(tables(whole), tables(live.day_log()), strict=True):
        pd.testing.assert_frame_equal(a, b)


def test_add_request_refuses_what_run_would_have_dispatched_already() -> None:
    zone = grid_zone(3, 3, idle_stops=(0,))
    live = engine(zone, make_demand([]), Scenario(zone="grid", fleet=1, sfl="II", seed=0))
    live.advance_to(T0 + 95)  # epochs at 06:00:00, :30, 01:00, 01:30 simulated
    assert live.t_epoch == T0 + 120
    with pytest.raises(InputError) as exc:
        live.add_request(pickup=1, dropoff=2, passengers=1, t_request=T0 + 80)
    assert exc.value.field == "t_request"
    # at the last epoch's start: under plan latency it is shown at the next epoch
    assert live.add_request(pickup=1, dropoff=2, passengers=1, t_request=T0 + 90) == 0
    for kw, field in [({"pickup": 9}, "pickup"), ({"dropoff": -1}, "dropoff"),
                      ({"dropoff": 1}, "dropoff"), ({"passengers": 0}, "passengers"),
                      ({"passengers": 7}, "passengers"),
                      ({"t_request": float("nan")}, "t_request")]:
        args = {"pickup": 1, "dropoff": 2, "passengers": 1, "t_request": T0 + 100.0, **kw}
        with pytest.raises(InputError) as exc:
            live.add_request(**args)
        assert exc.value.field == field, kw
    live.step()
    assert len(live.requests) == 1
    assert live.unassigned == []
    assert live.log.vehicle[0] == 0
