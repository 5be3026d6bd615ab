"""A shuttle picking up riders who keep arriving at a stop that is not an idle stop.

The nyc-midtown morning of 2013-01-02 (100 shuttles, SFL II, service preset, rebalancing
off) failed its audit with "vehicle 38 stood 120 s at 42435663, not an idle stop": the
shuttle stood there 120 s, but picked up a new rider every 30 s (each asked for while it
dwelt after the last), so it never waited. The audit's rule 8 judged the whole stand;
it now judges the longest stretch without a pickup or drop-off (docs/simulation.md).

Hand timeline on ``grid_zone(3, 3)`` (40 s per block, dwell 30 s, epochs of 30 s from
06:00 = T0, no plan latency): the shuttle starts at idle stop 0; r0 (stop 4 -> 8, asked
at T0+5) is dispatched at T0+30, picked up at T0+110 (two blocks); r1, r2, r3 ask at
stop 4 at T0+115, 145, 175, are seen at T0+120, 150, 180 while the shuttle still dwells
there, and are picked up at T0+140, 170, 200. It leaves at T0+230 and drops all four at
stop 8 at T0+310: a 120 s stand at stop 4 with a stop event every 30 s.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from microtransit.audit import assert_valid_run, audit_run
from microtransit.config import DispatchParams, EngineParams, RebalanceParams, Scenario
from microtransit.demand import load_demand
from microtransit.errors import AuditError
from microtransit.sim import simulate
from microtransit.zone import grid_zone, load_zone

T0 = 6 * 3600.0
ROWS = [(4, 8, T0 + 5), (4, 8, T0 + 115), (4, 8, T0 + 145), (4, 8, T0 + 175)]


def busy_stop_run(dispatcher: str, demand_of):  # type: ignore[no-untyped-def]
    zone = grid_zone(3, 3, idle_stops=(0,))
    sc = Scenario(zone="grid", fleet=1, sfl="II", seed=0, dispatcher=dispatcher,
                  dispatch=DispatchParams.from_preset("service"),
                  engine=EngineParams.from_preset("service"),
                  rebalance=RebalanceParams(enabled=False))  # --rebalance off
    demand = demand_of(ROWS)
    res = simulate(zone, demand, sc, audit=False)
    res.demand = demand  # type: ignore[attr-defined]
    return zone, sc, res


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_serving_a_stream_of_riders_at_a_stop_is_not_waiting(dispatcher, demand_of):
    zone, sc, res = busy_stop_run(dispatcher, demand_of)
    trips = res.trips
    assert trips.t_pickup.tolist() == [T0 + 110, T0 + 140, T0 + 170, T0 + 200]
    assert trips.t_dropoff.tolist() == [T0 + 310] * 4
    legs = res.legs
    # the 120 s stand at stop 4, longer than a dwell and two epochs (90 s)
    assert legs.to_stop.tolist()[:2] == ["s4", "s8"]
    assert legs.t_depart.iloc[1] - legs.t_arrive.iloc[0] == 120.0
    # then idle at stop 8, it drives to its nearest idle stop
    assert legs.iloc[-1].to_stop == "s0"
    assert legs.iloc[-1].kind == "relocate"
    assert audit_run(zone, trips, legs, scenario=sc, demand=res.demand) == []
    simulate(zone, demand_of(ROWS), sc)  # the audited run does not raise


def shifted(res, vid: int, after: float, by: float) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Vehicle ``vid``'s legs and trips from ``after`` on, ``by`` seconds later."""
    legs, trips = res.legs.copy(), res.trips.copy()
    late = (legs.vehicle_id == vid) & (legs.t_depart >= after)
    legs.loc[late, ["t_depart", "t_arrive"]] += by
    for col in ("t_pickup", "t_dropoff"):
        later = (trips.vehicle_id == vid) & (trips[col] >= after)
        trips.loc[later, col] += by
    return legs, trips


def test_the_rule_still_catches_waiting_after_the_last_rider(demand_of):
    # the same stand with the departure 61 s later: 91 s after the last pickup's dwell
    # began (T0+200) with no stop event, more than a dwell and two epochs
    zone, sc, res = busy_stop_run("cg", demand_of)
    legs, trips = shifted(res, 0, T0 + 230, 61.0)
    problems = audit_run(zone, trips, legs, scenario=sc, demand=res.demand)
    assert problems == ["vehicle 0 stood 181 s at s4 (91 s without a pickup or drop-off), "
                        "not an idle stop"]
    with pytest.raises(AuditError, match="not an idle stop"):
        assert_valid_run(zone, trips, legs, scenario=sc, demand=res.demand)


def test_the_rule_still_catches_waiting_between_riders(demand_of):
    # r2 and r3 picked up 91 s after r1 instead of 30 s: the shuttle waited in between
    zone, sc, res = busy_stop_run("cg", demand_of)
    legs, trips = shifted(res, 0, T0 + 170, 61.0)
    problems = audit_run(zone, trips, legs, scenario=sc, demand=res.demand)
    assert problems == ["vehicle 0 stood 181 s at s4 (91 s without a pickup or drop-off), "
                        "not an idle stop"]
    assert np.isclose(trips.t_pickup.iloc[2] - trips.t_pickup.iloc[1], 91.0)


def test_nyc_midtown_2013_01_02_the_stand_that_failed(data_dir):
    # The morning's first 40 minutes (447 requests): what happens before 06:40 depends
    # only on requests asked for before then, so the run of the issue is reproduced up to
    # there: vehicle 38 stands 120 s at 42435663 and picks up riders at 06:35:33, 06:36:03,
    # 06:36:33 and 06:37:03 (a rider asked for during each dwell), leaving with four
    zone = load_zone("nyc-midtown", data_dir=data_dir)
    day = load_demand(zone, day="2013-01-02", data_dir=data_dir)
    demand = day.select(np.flatnonzero(np.asarray(day.t_request) < T0 + 2400))
    assert len(demand) == 447
    sc = Scenario(zone="nyc-midtown", day="2013-01-02", fleet=100, sfl="II", seed=0,
                  dispatch=DispatchParams.from_preset("service"),
                  engine=EngineParams.from_preset("service"),
                  rebalance=RebalanceParams(enabled=False))
    res = simulate(zone, demand, sc, audit=False)
    legs = res.legs[res.legs.vehicle_id == 38].reset_index(drop=True)
    k = int(np.flatnonzero((legs.to_stop == "42435663") & (legs.t_arrive > T0 + 2100))[0])
    arrive, leave = legs.t_arrive[k], legs.t_depart[k + 1]
    assert leave - arrive == pytest.approx(120.0)
    assert legs.onboard_requests[k + 1] == 4
    trips = res.trips[(res.trips.vehicle_id == 38) & (res.trips.pickup_stop == "42435663")
                      & (res.trips.t_pickup.between(arrive, leave))]
    assert np.allclose(np.sort(trips.t_pickup.to_numpy()) - arrive, [0.0, 30.0, 60.0, 90.0])
    assert audit_run(zone, res.trips, res.legs, scenario=sc, demand=demand) == []
