"""The wait-time quote is the pickup the insertion dispatcher then plans, when nothing else
happens, and asking for it changes nothing of the running day."""

from __future__ import annotations

import jsonschema
import numpy as np
import pandas as pd
import pytest

from microtransit.config import Scenario
from microtransit.demand.model import Demand
from microtransit.demand.response import scenario_response_times
from microtransit.errors import InputError
from microtransit.gofs import schema, wait_time_document
from microtransit.gofs.wait_time import Quote, nearest_other_stop, quote_pickup
from microtransit.sim.engine import Engine
from microtransit.sim.run import make_dispatcher
from microtransit.zone import grid_zone

T0 = 6 * 3600.0


def make_demand(rows: list[tuple[int, int, float, int]]) -> Demand:
    """Requests from ``(pickup, dropoff, t_request, passengers)``, ids r0, r1, ..."""
    ids = tuple(f"r{k}" for k in range(len(rows)))
    return Demand(zone="grid", request_id=ids, user_id=ids,
                  passengers=np.array([r[3] for r in rows], dtype=np.int64),
                  pickup=np.array([r[0] for r in rows], dtype=np.int64),
                  dropoff=np.array([r[1] for r in rows], dtype=np.int64),
                  t_request=np.array([r[2] for r in rows], dtype=float),
                  kind=("",) * len(rows))


def _engine(scenario: Scenario, rows: list[tuple[int, int, float, int]], zone=None,  # type: ignore[no-untyped-def]
            ) -> Engine:
    zone = zone if zone is not None else grid_zone(4, 4, idle_stops=(0, 15))
    return Engine(zone, make_demand(rows), scenario, dispatcher=make_dispatcher(scenario),
                  response_times=scenario_response_times(scenario))


def _planned(engine: Engine, n: int) -> tuple[int, float] | None:
    from microtransit.gofs.wait_time import _planned_pickup

    return _planned_pickup(engine, n)


def test_a_quote_checked_by_hand() -> None:
    # one shuttle parked at stop 0 of a 3 x 3 grid (40 s an edge), SFL II, paper latency
    zone = grid_zone(3, 3, idle_stops=(0,))
    scenario = Scenario(zone="grid", fleet=1, sfl="II", dispatcher="insertion")
    live = _engine(scenario, [], zone)
    live.advance_to(T0 + 100)  # epochs 06:00:00 to 06:01:30 done; next at 06:02:00
    quote = quote_pickup(live, pickup=8, dropoff=2, t_request=T0 + 100)
    # shown at 06:02:00, planned for the decision time 06:02:30 (one epoch of latency),
    # then 4 edges from stop 0 to stop 8: 160 s
    assert quote == Quote(T0 + 100, T0 + 150 + 160, 0, 8, 2)
    assert quote.wait_s == 210
    live.add_request(pickup=8, dropoff=2, passengers=1, t_request=T0 + 100)
    live.step()
    while np.isnan(live.log.t_pickup[0]):
        live.step()
    assert live.log.t_pickup[0] == quote.t_pickup
    doc = wait_time_document(quote.wait_s, last_updated=1_765_000_000)
    jsonschema.Draft7Validator(schema("wait_time")).validate(doc)
    assert doc["data"]["wait_times"][0]["wait_time"] == 210


def _busy_rows(seed: int) -> list[tuple[int, int, float, int]]:
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(25):
        p, d = rng.choice(16, size=2, replace=False)
        rows.append((int(p), int(d), T0 + float(rng.uniform(0, 1500)), int(rng.integers(1, 3))))
    return sorted(rows, key=lambda r: r[2])


#: Column generation with time to converge: a decision stopped by the clock may stop
#: elsewhere in the copy than in the day (the quote's rule holds for decisions that end)
CG_UNHURRIED = {"dispatch.time_limit_s": 600.0, "dispatch.mip_time_limit_s": 300.0}


@pytest.mark.parametrize(("sfl", "preset", "dispatcher", "by"), [
    ("II", "paper", "insertion", "insertion"), ("I", "paper", "insertion", "insertion"),
    ("III", "paper", "insertion", "insertion"), ("III", "service", "insertion", "insertion"),
    ("II", "service", "insertion", "insertion"),
    ("II", "paper", "cg", "dispatcher"), ("I", "paper", "cg", "dispatcher"),
    ("III", "service", "cg", "dispatcher")])
def test_the_quote_is_the_pickup_the_day_then_plans(sfl: str, preset: str, dispatcher: str,
                                                    by: str) -> None:
    scenario = Scenario(zone="grid", fleet=3, sfl=sfl, seed=1, dispatcher=dispatcher
                        ).with_overrides({"dispatch.preset": preset, **CG_UNHURRIED})
    rows = _busy_rows(4)
    rng = np.random.default_rng(11)
    checked = 0
    for t_ask in sorted(T0 + rng.uniform(60, 1500, size=6)):
        live = _engine(scenario, [r for r in rows if r[2] < t_ask])
        live.advance_to(t_ask)
        p, d = (int(s) for s in rng.choice(16, size=2, replace=False))
        quote = quote_pickup(live, pickup=p, dropoff=d, t_request=t_ask, passengers=1,
                             by=by)  # type: ignore[arg-type]
        n = live.add_request(pickup=p, dropoff=d, passengers=1, t_request=t_ask)
        planned = None
        for _ in range(6):
            live.step()
            planned = _planned(live, n)
            if planned is not None:
                break
        if quote is None:
            assert planned is None
            continue
        assert planned == (quote.vehicle, quote.t_pickup)
        checked += 1
        if sfl == "II" and preset == "paper":  # no delays, nothing moves: it is the pickup
            while np.isnan(live.log.t_pickup[n]):
                live.step()
            assert live.log.t_pickup[n] == quote.t_pickup
    statuses = set(live.log.epochs_frame()["status"])
    assert not statuses & {"time_limit", "fallback"}, statuses
    assert checked >= 4


def test_the_insertion_quote_on_a_column_generation_day_is_the_greedy_one() -> None:
    # column generation may plan the ride elsewhere than the cheapest insertion (it
    # reorders other visits, SFL III moves assigned riders): on this busy day it does for
    # some asks, where the quote by the day's own dispatcher is still the day's pickup
    scenario = Scenario(zone="grid", fleet=3, sfl="III", seed=1, dispatcher="cg"
                        ).with_overrides(CG_UNHURRIED)
    rows = _busy_rows(4)
    rng = np.random.default_rng(5)
    same = differ = 0
    for t_ask in sorted(T0 + rng.uniform(60, 1500, size=10)):
        live = _engine(scenario, [r for r in rows if r[2] < t_ask])
        live.advance_to(t_ask)
        p, d = (int(s) for s in rng.choice(16, size=2, replace=False))
        greedy = quote_pickup(live, pickup=p, dropoff=d, t_request=t_ask)
        own = quote_pickup(live, pickup=p, dropoff=d, t_request=t_ask, by="dispatcher")
        n = live.add_request(pickup=p, dropoff=d, passengers=1, t_request=t_ask)
        planned = None
        for _ in range(6):
            live.step()
            planned = _planned(live, n)
            if planned is not None:
                break
        assert planned == (None if own is None else (own.vehicle, own.t_pickup))
        if greedy is not None and (greedy.vehicle, greedy.t_pickup) == planned:
            same += 1
        else:
            differ += 1
    # measured: 8 the same, 2 planned 20 and 170 s earlier than the greedy quote
    assert same >= 1, (same, differ)
    assert differ >= 1, (same, differ)


def test_an_unknown_quote_rule_is_refused() -> None:
    live = _engine(Scenario(zone="grid", fleet=1, sfl="II", dispatcher="insertion"), [])
    with pytest.raises(InputError) as exc:
        quote_pickup(live, pickup=5, t_request=T0, by="fastest")  # type: ignore[arg-type]
    assert exc.value.field == "by"


def test_asking_changes_nothing_of_the_running_day() -> None:
    scenario = Scenario(zone="grid", fleet=3, sfl="I", seed=2)  # column generation, delays
    rows = _busy_rows(5)
    plain = _engine(scenario, rows).run()
    asked = _engine(scenario, rows)
    for t in (T0 + 300, T0 + 700, T0 + 1200):
        asked.advance_to(t)
        quote_pickup(asked, pickup=5, t_request=t)
    while not asked.finished:
        asked.step()
    day = asked.day_log()
    ids = tuple(f"r{k}" for k in range(len(rows)))
    pd.testing.assert_frame_equal(plain.log.trips_frame(plain.requests, ids, ids),
                                  day.log.trips_frame(day.requests, ids, ids))
    pd.testing.assert_frame_equal(plain.log.legs_frame(), day.log.legs_frame())


def test_without_a_drop_off_the_ride_is_to_the_nearest_other_stop() -> None:
    live = _engine(Scenario(zone="grid", fleet=2, sfl="II", dispatcher="insertion"), [])
    live.advance_to(T0 + 40)
    assert nearest_other_stop(live, 5) == 1  # stops 1, 4, 6, 9 are one edge away
    quote = quote_pickup(live, pickup=5, t_request=T0 + 40)
    assert quote is not None
    assert quote.dropoff == 1
    with pytest.raises(InputError) as exc:
        quote_pickup(live, pickup=5, dropoff=1, passengers=99, t_request=T0 + 40)
    assert exc.value.field == "passengers"
    assert len(live.requests) == 0
