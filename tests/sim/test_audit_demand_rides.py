"""The audit's rules on the day's demand and on ride limits (docs/simulation.md "Outputs and
the audit", rules 1 and 2), each shown on a sound run tampered as a hostile user would, and
the shipped zones' small runs, which must still pass.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from microtransit.config import DispatchParams, Scenario
from microtransit.errors import AuditError
from microtransit.sim import audit_run, make_dispatcher, simulate
from microtransit.sim.run import scenario_demand
from microtransit.zone import grid_zone, load_zone

from .conftest import AppendDispatcher, make_demand

T0 = 6 * 3600.0


def audit(zone, run, demand, trips=None, legs=None):  # type: ignore[no-untyped-def]
    return audit_run(zone, run.trips if trips is None else trips,
                     run.legs if legs is None else legs, scenario=run.scenario, demand=demand,
                     responses=run.responses)


# ----- ride limits ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def lane():
    """Three stops 46.5 s apart; the one shuttle starts and parks at s2."""
    return grid_zone(1, 3, spacing_m=465.0, idle_stops=(2,))


@pytest.fixture(scope="module")
def one_ride(lane):
    # r0 s0 -> s2: direct 93 s, limit max(2 x 93, 93 + 600) = 693 s. The shuttle drives
    # s2 -> s0, picks up, drives back and parks at s2, where it stands for the rest of the day.
    demand = make_demand([(0, 2, T0 + 10, 1)])
    sc = Scenario(zone="grid", fleet=1, sfl="II", dispatcher="insertion")
    run = simulate(lane, demand, sc, dispatcher=make_dispatcher(sc))
    return run, demand


def test_one_ride_by_hand(lane, one_ride):
    run, demand = one_ride
    r0 = run.trips.iloc[0]
    # seen by the 06:00:30 decision, which takes effect one epoch later; 93 s to s0, a
    # 30 s dwell, 93 s back
    assert (r0.t_pickup, r0.t_dropoff, r0.direct_time_s) == (T0 + 153, T0 + 153 + 30 + 93, 93.0)
    assert audit(lane, run, demand) == []


def test_a_ride_stretched_past_its_limit(lane, one_ride):
    # The case: a rider on board 1,844 s against a 693 s limit. The shuttle parks
    # at the drop-off stop, so the later drop-off agrees with every other table.
    run, demand = one_ride
    trips = run.trips.copy()
    trips.loc[0, "t_dropoff"] = trips.loc[0, "t_pickup"] + 1844.0
    assert audit(lane, run, demand, trips=trips) == [
        "request r0: on board 1844.0 s, above its ride limit 693.0 s "
        "(max(2 x direct 93.0 s, direct + 600 s))"]


def test_a_falsified_direct_time(lane, one_ride):
    # A direct time that would make the long ride look allowed (1300 + 600 > 1844) is
    # recomputed from the raw graph: both lies are named.
    run, demand = one_ride
    trips = run.trips.copy()
    trips.loc[0, "t_dropoff"] = trips.loc[0, "t_pickup"] + 1844.0
    trips.loc[0, "direct_time_s"] = 1300.0
    assert audit(lane, run, demand, trips=trips) == [
        "request r0: direct_time_s 1300.000 s, the raw graph says 93.000 s",
        "request r0: on board 1844.0 s, above its ride limit 693.0 s "
        "(max(2 x direct 93.0 s, direct + 600 s))"]


def test_a_dispatcher_that_breaks_ride_limits_fails_the_run():
    # Every table is what the engine did; only the ride rule can tell. A dispatcher that puts
    # each new pickup first keeps r0 (s0 -> s1, direct 40 s, limit 640 s) on board while it
    # fetches the others. simulate() raises, and the failed run is there to inspect.
    street = grid_zone(1, 9, idle_stops=(0,))
    rows = [(0, 1, T0 + 10, 1)] + [(8 if k % 2 == 0 else 0, 4, T0 + 40 + 130 * k, 1)
                                   for k in range(6)]
    demand = make_demand(rows)
    sc = Scenario(zone="grid", fleet=1, sfl="II", dispatch=DispatchParams(capacity=8))
    with pytest.raises(AuditError, match=r"on board 1360\.0 s, above its ride limit") as err:
        simulate(street, demand, sc, dispatcher=AppendDispatcher(front=True))
    failed = err.value.result
    assert failed.summary["audit"] == "failed"
    assert failed.summary["audit_violations"] == err.value.violations
    ride = failed.trips.t_dropoff - failed.trips.t_pickup
    over = failed.trips.request_id[ride > np.maximum(2 * failed.trips.direct_time_s,
                                                      failed.trips.direct_time_s + 600)]
    assert [v.split(":")[0] for v in err.value.violations] == [f"request {r}" for r in over]
    assert err.value.violations[0] == ("request r0: on board 1360.0 s, above its ride limit "
                                       "640.0 s (max(2 x direct 40.0 s, direct + 600 s))")


# ----- the day's demand ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def grid():
    return grid_zone(3, 3, idle_stops=(0, 8))


@pytest.fixture(scope="module")
def four(grid):
    rows = [(4, 8, T0 + 600, 3), (1, 5, T0 + 610, 2), (6, 2, T0 + 900, 1), (3, 7, T0 + 1500, 4)]
    demand = make_demand(rows)
    sc = Scenario(zone="grid", fleet=2, sfl="II", dispatcher="insertion")
    run = simulate(grid, demand, sc, dispatcher=make_dispatcher(sc))
    assert audit(grid, run, demand) == []
    return run, demand


def without(run, rid: str) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``run``'s trips without request ``rid``, and its legs without that rider's load."""
    trips, legs = run.trips.copy(), run.legs.copy()
    row = trips[trips.request_id == rid].iloc[0]
    on = ((legs.vehicle_id == row.vehicle_id) & (legs.t_depart >= row.t_pickup)
          & (legs.t_arrive <= row.t_dropoff))
    assert on.any()
    legs.loc[on, "onboard_passengers"] -= int(row.passengers)
    legs.loc[on, "onboard_requests"] -= 1
    return trips[trips.request_id != rid].reset_index(drop=True), legs


def test_a_request_deleted_from_trips_and_loads(grid, four):
    run, demand = four
    trips, legs = without(run, "r2")
    assert audit(grid, run, demand, trips=trips, legs=legs) == [
        "request r2: in the day's demand but not in trips"]


def test_a_request_time_changed(grid, four):
    run, demand = four
    trips = run.trips.copy()
    trips.loc[1, "t_request"] -= 60.0
    assert audit(grid, run, demand, trips=trips) == [
        f"request r1: trips say t_request {T0 + 550:.3f}, the demand {T0 + 610:.3f}"]


def test_a_user_changed(grid, four):
    run, demand = four
    trips = run.trips.copy()
    trips.loc[3, "user_id"] = "u9"
    assert audit(grid, run, demand, trips=trips) == [
        "request r3: trips say user_id u9, the demand u3"]


def test_a_group_made_smaller_with_its_loads(grid, four):
    # r3 travels as 4; the tables claim 1, loads and all
    run, demand = four
    trips, legs = run.trips.copy(), run.legs.copy()
    row = trips.iloc[3]
    on = ((legs.vehicle_id == row.vehicle_id) & (legs.t_depart >= row.t_pickup)
          & (legs.t_arrive <= row.t_dropoff))
    legs.loc[on, "onboard_passengers"] -= 3
    trips.loc[3, "passengers"] = 1
    assert audit(grid, run, demand, trips=trips, legs=legs) == [
        "request r3: trips say passengers 1, the demand 4"]


def test_stops_changed(grid, four):
    run, demand = four
    trips = run.trips.copy()
    trips.loc[0, "pickup_stop"] = "s5"
    problems = audit(grid, run, demand, trips=trips)
    assert problems[0] == "request r0: trips say pickup_stop s5, the demand s4"


def test_a_request_twice_and_one_not_asked_for(grid, four):
    run, demand = four
    trips = pd.concat([run.trips, run.trips.iloc[[1]]], ignore_index=True)
    assert "request r1: 2 rows in trips, one expected" in audit(grid, run, demand, trips=trips)
    trips = run.trips.copy()
    trips.loc[2, "request_id"] = "r9"
    assert audit(grid, run, demand, trips=trips) == [
        "request r2: in the day's demand but not in trips",
        "request r9: in trips but not in the day's demand"]


def test_a_request_never_served(grid, four):
    run, demand = four
    trips = run.trips.copy()
    trips.loc[2, ["t_pickup", "t_dropoff"]] = np.nan
    assert "request r2: not picked up and dropped off" in audit(grid, run, demand, trips=trips)


# ----- sound runs still pass -----------------------------------------------------------------
@pytest.mark.parametrize("zone_name", ["belvedere", "west-atlanta"])
@pytest.mark.parametrize("sfl", ["I", "II", "III", "IV"])
def test_shipped_zones_small_runs_are_sound(zone_name, sfl):
    zone = load_zone(zone_name)
    sc = Scenario(zone=zone_name, fleet=2, sfl=sfl, dispatcher="insertion", seed=0)
    demand = scenario_demand(sc, zone)
    run = simulate(zone, demand, sc)  # raises on a violation
    assert audit(zone, run, demand) == []
    assert len(run.trips) == len(demand)
    # and the same tables with one rider lost are not (at SFL I the lost rider's vehicle
    # also left a stop it stood idle at with no response delay)
    rid = run.trips.request_id.iloc[len(demand) // 2]
    trips, legs = without(run, rid)
    problems = audit(zone, run, demand, trips=trips, legs=legs)
    assert problems[0] == f"request {rid}: in the day's demand but not in trips"
    assert len(problems) == 1 or sfl == "I"


@pytest.mark.parametrize("sfl", ["I", "III", "IV"])
def test_tight_ride_limits_hold_through_delays_and_reroutes(sfl):
    # Ride limits of 1.2 x direct or direct + 60 s bind (rides at their limit), and hold
    # through SFL I's response delays and SFL III/IV's re-routes: the engine carries out
    # its plans as they were evaluated, so the ride allowance never exceeds the limit.
    zone = load_zone("west-atlanta")
    sc = Scenario(zone="west-atlanta", fleet=2, sfl=sfl, dispatcher="insertion", seed=0,
                  dispatch=DispatchParams(ride_factor=1.2, ride_slack_s=60.0))
    demand = scenario_demand(sc, zone)
    run = simulate(zone, demand, sc)
    assert audit(zone, run, demand) == []
    direct = run.trips.direct_time_s
    slack = np.maximum(1.2 * direct, direct + 60.0) - (run.trips.t_dropoff - run.trips.t_pickup)
    assert float(slack.min()) < 30.0  # below one dwell: some rides took a detour
    if sfl == "I":
        assert len(run.responses) > 0
    else:
        assert (run.legs.from_stop == "").any()  # re-routed mid-road


def test_matrix_zone_direct_times_from_its_raw_matrix():
    # nyc-midtown has no road graph: direct times come from its raw free-flow matrix
    zone = load_zone("nyc-midtown")
    sc = Scenario(zone="nyc-midtown", fleet=3, sfl="III", dispatcher="insertion", seed=0)
    demand = scenario_demand(sc, zone).select(np.arange(40))
    run = simulate(zone, demand, sc)
    assert audit(zone, run, demand) == []
    trips = run.trips.copy()
    trips.loc[5, "direct_time_s"] += 0.5
    problems = audit(zone, run, demand, trips=trips)
    assert problems == [f"request {trips.request_id[5]}: direct_time_s "
                        f"{trips.direct_time_s[5]:.3f} s, the raw graph says "
                        f"{trips.direct_time_s[5] - 0.5:.3f} s"]


def test_scenario_of_a_run_judges_it(grid, four):
    # tighter limits than the run had: the audit reads them from the scenario it is given
    run, demand = four
    tight = run.scenario.replace(dispatch=dataclasses.replace(run.scenario.dispatch,
                                                              ride_slack_s=0.0, ride_factor=1.0))
    problems = audit_run(grid, run.trips, run.legs, scenario=tight, demand=demand,
                         responses=run.responses)
    assert problems
    assert all("above its ride limit" in p for p in problems)
