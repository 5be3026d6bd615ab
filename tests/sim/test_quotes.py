"""Quotes at request time (``dispatch.quote = "at-request"``): the offer, its window and
rejection at once, by hand on a straight street and over whole random days (Hypothesis).

``grid_zone(1, 9)``: stops 0..8 in a row, 40 s (400 m) apart, idle stop 0; one shuttle
starts there. Epochs are 30 s from 06:00 (T0); the dwell is 30 s.
"""

from __future__ import annotations

import dataclasses
import math
from unittest.mock import patch

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from microtransit.config import DispatchParams, EngineParams, Scenario
from microtransit.sim import engine, simulate
from microtransit.zone import grid_zone

from .test_engine_properties import DispatcherName, cases

T0 = 6 * 3600.0
DISPATCHERS = ("cg", "insertion")


@pytest.fixture
def street():
    return grid_zone(1, 9, idle_stops=(0,))


def scenario(preset: str = "paper", dispatcher: str = "cg", sfl: str = "II", **dispatch):
    return Scenario(zone="grid", fleet=1, sfl=sfl, seed=0, dispatcher=dispatcher,
                    dispatch=DispatchParams.from_preset(preset, quote="at-request", **dispatch),
                    engine=EngineParams.from_preset(preset))


@pytest.mark.parametrize("dispatcher", DISPATCHERS)
@pytest.mark.parametrize(("preset", "decided"), [("paper", 60.0), ("service", 30.0)])
def test_the_second_riders_quote_and_window(street, demand_of, dispatcher, preset, decided):
    # r0 0 -> 4 at 06:00:10, r1 4 -> 0 at 06:00:40. Paper preset: r0 is decided at the
    # 06:00:30 epoch for the shuttle as it is at 06:01:00 (plan latency), where it stands:
    # quoted 06:01:00. r1 is decided at 06:01:00 for 06:01:30: the shuttle boards r0 at
    # 06:01:00, dwells 30 s, drives four blocks (160 s) and is at stop 4 at 06:04:10, where
    # r1 boards: quoted 06:04:10. Service preset (no latency): 30 s earlier each.
    # Each window ends 300 s (quote_slack_s) after its quote.
    demand = demand_of([(0, 4, T0 + 10), (4, 0, T0 + 40)])
    res = simulate(street, demand, scenario(preset, dispatcher))
    t = res.trips
    q0, q1 = T0 + decided, T0 + decided + 30 + 160
    assert list(t.quoted_pickup) == [q0, q1]
    assert list(t.promised_pickup_by) == [q0 + 300, q1 + 300]
    assert list(t.t_assigned) == [T0 + decided, T0 + decided + 30]
    assert list(t.t_pickup) == [q0, q1]
    assert list(t.status) == ["served", "served"]
    assert res.summary["audit"] == "passed"
    # a window of no slack is the quote itself
    tight = simulate(street, demand, scenario(preset, dispatcher, quote_slack_s=0.0))
    assert list(tight.trips.promised_pickup_by) == [q0, q1]
    # capped by max_wait_s: r0's window ends 200 s after its request
    capped = simulate(street, demand, scenario(preset, dispatcher, max_wait_s=250.0))
    assert list(capped.trips.promised_pickup_by) == [T0 + 10 + 250, min(q1 + 300, T0 + 290)]


@pytest.mark.parametrize("dispatcher", DISPATCHERS)
def test_no_feasible_insertion_is_rejected_at_once(street, demand_of, dispatcher):
    # paper preset, max_wait_s = 200: r1's only pickup (06:04:10 above) is 210 s after its
    # request: rejected at its first decision, never assigned, no quote; r0 is served
    demand = demand_of([(0, 4, T0 + 10), (4, 0, T0 + 40)])
    res = simulate(street, demand, scenario("paper", dispatcher, max_wait_s=200.0))
    t = res.trips
    assert list(t.status) == ["served", "rejected"]
    r1 = t.iloc[1]
    assert math.isnan(r1.quoted_pickup)
    assert math.isnan(r1.t_assigned)
    assert r1.vehicle_id == -1
    assert math.isnan(r1.t_pickup)
    assert res.summary["requests_rejected"] == 1
    assert res.summary["audit"] == "passed"
    # nothing can reach r0 (8 -> 7: 320 s of driving) within 100 s: nothing is driven
    far = simulate(street, demand_of([(8, 7, T0 + 10)]),
                   scenario("paper", dispatcher, max_wait_s=100.0))
    assert list(far.trips.status) == ["rejected"]
    assert (far.legs.kind != "service").all()


def test_quotes_off_change_nothing(street, demand_of):
    # quote = "none" (the default): no quoted_pickup column, the same trips as before
    demand = demand_of([(0, 4, T0 + 10), (4, 0, T0 + 40)])
    plain = Scenario(zone="grid", fleet=1, sfl="II", seed=0,
                     dispatch=DispatchParams.from_preset("paper"),
                     engine=EngineParams.from_preset("paper"))
    res = simulate(street, demand, plain)
    assert "quoted_pickup" not in res.trips.columns
    assert np.isnan(res.trips.promised_pickup_by).all()


N_EXAMPLES = 5


@pytest.mark.parametrize(("sfl", "dispatcher"),
                         [(s, d) for s in ("I", "II", "III") for d in DISPATCHERS])
@settings(max_examples=N_EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=st.data())
def test_quotes_are_kept_over_whole_days(sfl: str, dispatcher: DispatcherName,
                                         data: st.DataObject) -> None:
    # every request is quoted at its first decision or rejected then; every later plan
    # (re-assignment included, at SFL III) picks it up by the end of its window, with and
    # without max_wait_s; the audit checks the same from the tables (at SFL I a driver's
    # response delay, unknown to the planner, may make a pickup late: the audit allows
    # that delay and no more)
    case = data.draw(cases(sfl, dispatcher), label="case")  # type: ignore[arg-type]
    max_wait = data.draw(st.sampled_from([0.0, 300.0, 900.0]), label="max_wait_s")
    slack = data.draw(st.sampled_from([0.0, 60.0, 300.0]), label="quote_slack_s")
    sc = case.scenario.replace(dispatch=dataclasses.replace(
        case.scenario.dispatch, quote="at-request", max_wait_s=max_wait,
        quote_slack_s=slack))
    with patch.object(engine, "MAX_OVERTIME_S", 3 * 3600.0):
        res = simulate(case.zone, case.demand, sc)
    assert res.summary["audit"] == "passed"
    t = res.trips
    status = t.status.to_numpy()
    assert set(status) <= {"served", "rejected"}
    q = t.quoted_pickup.to_numpy()
    served = status == "served"
    assert np.isfinite(q[served]).all()
    assert np.isnan(q[~served]).all()
    if max_wait == 0 and sc.dispatch.penalty_rule == "paper":
        # without a cap (and without the service rule's penalty, which may refuse a costly
        # insertion) the insertion always finds a place: nobody is rejected
        assert served.all()
    by = t.promised_pickup_by.to_numpy()
    cap = t.t_request.to_numpy() + (max_wait if max_wait else np.inf)
    assert np.allclose(by[served], np.minimum(q[served] + slack, cap[served]))
    if not sc.response_delay:
        assert (t.t_pickup.to_numpy()[served] <= by[served] + 1e-3).all()
    assert (q[served] >= t.t_assigned.to_numpy()[served] - 1e-6).all()
