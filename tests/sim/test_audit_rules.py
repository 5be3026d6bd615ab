"""Each rule of the stand-alone audit (docs/simulation.md "Outputs and the audit") on a
real small run: the honest run passes, the same run broken in one way is named.

Broken runs are made two ways: by running the engine wrongly (dwell 0, SAV re-routing or
no response delays under a scenario that forbids them, travel times that disagree with the
road graph, a wrong SFL IV rule) and judging the tables by the scenario as it should have
been; or by editing one cell of an honest run's tables.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from microtransit.config import DispatchParams, EngineParams, Scenario
from microtransit.sim import audit_run, make_dispatcher, simulate
from microtransit.zone import grid_zone, zone_from_matrix

from .conftest import make_demand

T0 = 6 * 3600.0
D = np.array([5.0, 250.0])  # the response-time set of the SFL I runs


def judged(run, scenario=None, *, trips=None, legs=None, responses=None, zone=None,
           response_times=D, idle_schedule=None):
    """The audit's findings on ``run`` (its tables, or the ones given), judged by ``scenario``."""
    return audit_run(zone if zone is not None else run.zone,
                     run.trips if trips is None else trips,
                     run.legs if legs is None else legs,
                     scenario=scenario if scenario is not None else run.scenario,
                     demand=run.demand,
                     responses=run.responses if responses is None else responses,
                     response_times=response_times, idle_schedule=idle_schedule)


def named(problems: list[str], text: str) -> bool:
    return any(text in p for p in problems)


@pytest.fixture(scope="module")
def grid():
    return grid_zone(3, 3, idle_stops=(0, 8))


ROWS = [(4, 8, T0 + 600, 3), (1, 5, T0 + 610, 2), (6, 2, T0 + 900, 1), (3, 7, T0 + 1500, 4)]


def day(zone, sfl, rows=ROWS, fleet=2, audit=True, vehicle_order="least-used", **dispatch):
    """A day on ``zone`` with greedy insertion (audited unless ``audit=False``); the zone
    and the demand ride along as ``res.zone`` and ``res.demand`` for :func:`judged`."""
    sc = Scenario(zone="grid", fleet=fleet, sfl=sfl, dispatcher="insertion",
                  dispatch=DispatchParams(**dispatch),
                  engine=EngineParams(vehicle_order=vehicle_order))
    demand = make_demand(rows)
    res = simulate(zone, demand, sc, dispatcher=make_dispatcher(sc),
                   response_times=D if sfl == "I" else None, audit=audit)
    res.zone = zone  # type: ignore[attr-defined]
    res.demand = demand  # type: ignore[attr-defined]
    return res


@pytest.fixture(scope="module")
def human(grid):
    """SFL I: human drivers, response delays drawn from ``D``."""
    return day(grid, "I")


@pytest.fixture(scope="module")
def human_ii(grid):
    return day(grid, "II")


@pytest.fixture(scope="module")
def street():
    """A straight street of 9 stops, 40 s apart; the SAV turns back mid-leg (one cut leg)."""
    return grid_zone(1, 9, idle_stops=(0,))


@pytest.fixture(scope="module")
def sav(street):
    return day(street, "III", rows=[(0, 8, T0, 1), (1, 2, T0 + 100, 1)], fleet=1)


# ----- honest runs pass ------------------------------------------------------------------------
def test_honest_runs_pass(human, human_ii, sav):
    assert len(human.responses) > 0
    assert (sav.legs.to_stop == "").sum() == 1
    for run in (human, human_ii, sav):
        assert judged(run) == []


# ----- dwell -----------------------------------------------------------------------------------
def test_dwell_silently_zero(grid):
    # the engine ran with no dwell; the scenario says 30 s at every stop visit
    # (vehicles offered by index: a day in which no vehicle stands 30 s after any visit)
    broken = day(grid, "II", dwell_s=0.0, vehicle_order="index")
    assert judged(broken) == []  # sound for what it ran
    problems = judged(broken, broken.scenario.replace(
        dispatch=dataclasses.replace(broken.scenario.dispatch, dwell_s=30.0)))
    assert named(problems, "(dwell 30 s)")
    # every pickup and drop-off of the run is named (4 requests, 8 stop events) but the
    # last drop-off of vehicle 0, after which it stays at s8, an idle stop
    assert sum("(dwell 30 s)" in p for p in problems) == 7


def test_dwell_cut_short_at_one_stop(human_ii):
    legs = human_ii.legs.copy()
    trips = human_ii.trips
    pick = trips.iloc[0]
    # the leg leaving the first pickup stop departs 10 s early (and arrives 10 s early)
    k = legs.index[(legs.vehicle_id == pick.vehicle_id) & (legs.from_stop == pick.pickup_stop)
                   & (legs.t_depart >= pick.t_pickup)][0]
    assert legs.loc[k, "t_depart"] == pick.t_pickup + 30.0
    legs.loc[k, ["t_depart", "t_arrive"]] -= 10.0
    problems = judged(human_ii, legs=legs)
    assert problems == [f"request {pick.request_id}: pickup at {pick.pickup_stop} at "
                        f"{pick.t_pickup:.1f}, but vehicle {pick.vehicle_id} left 20.0 s later "
                        "(dwell 30 s)"]


# ----- t_assigned ------------------------------------------------------------------------------
def test_assigned_after_pickup(human_ii):
    trips = human_ii.trips.copy()
    trips.loc[1, "t_assigned"] = trips.loc[1, "t_pickup"] + 30.0
    assert named(judged(human_ii, trips=trips), "after its pickup")


def test_assigned_before_request_or_off_the_epoch_grid(human_ii):
    trips = human_ii.trips.copy()
    trips.loc[0, "t_assigned"] = trips.loc[0, "t_request"] - 30.0 - 7.0
    problems = judged(human_ii, trips=trips)
    assert named(problems, "before its request")
    assert named(problems, "not an epoch boundary")


def test_never_assigned(human_ii):
    trips = human_ii.trips.copy()
    trips.loc[2, "t_assigned"] = np.nan
    assert named(judged(human_ii, trips=trips), "never assigned")


# ----- human drivers are never re-routed mid-leg -------------------------------------------------
def test_human_drivers_rerouted_mid_leg(street, sav):
    # the SAV run, judged as the human-driver scenario it should have been (SFL II)
    problems = judged(sav, sav.scenario.replace(sfl="II"))
    assert named(problems, "a human driver's leg cut mid-road")
    assert sum("cut mid-road" in p for p in problems) == 2  # the cut leg and the one after


def test_human_leg_turned_into_a_cut_leg(human_ii):
    legs = human_ii.legs.copy()
    k = int(np.flatnonzero(legs.kind.to_numpy() == "service")[0])
    legs.loc[k, "to_stop"] = ""
    assert named(judged(human_ii, legs=legs), "a human driver's leg cut mid-road")


# ----- response delays ---------------------------------------------------------------------------
def test_response_delays_silently_dropped(grid, human_ii):
    # the engine drew no delays (SFL II), but the scenario has human drivers who respond (SFL I)
    problems = judged(human_ii, human_ii.scenario.replace(sfl="I"))
    assert named(problems, "with no response delay")
    # every vehicle starts the day idle, so the first departure of each one that moves is named
    moved = {str(v) for v in human_ii.legs.vehicle_id.unique()}
    assert {p.split()[1] for p in problems if "no response delay" in p} == moved


def test_one_response_row_dropped(human):
    responses = human.responses.iloc[1:].reset_index(drop=True)
    r = human.responses.iloc[0]
    problems = judged(human, responses=responses)
    assert len(problems) == 1
    assert problems[0].startswith(f"vehicle {int(r.vehicle_id)} left ")
    assert problems[0].endswith("after standing idle, with no response delay")


def test_response_delay_not_in_the_set(human):
    responses = human.responses.copy()
    responses.loc[0, "delay_s"] = 7.0
    problems = judged(human, responses=responses)
    assert named(problems, "response delay 7 s at")
    assert named(problems, "is not in the response-time set")


def test_departure_before_the_response(human):
    responses = human.responses.copy()
    k = int(np.flatnonzero(responses.delay_s.to_numpy() == 5.0)[0])
    responses.loc[k, "delay_s"] = 250.0  # a member of D, but the vehicle left sooner
    assert named(judged(human, responses=responses), "before its response at")


def test_response_delay_for_a_busy_vehicle(human):
    # a delay drawn while the vehicle carries passengers: it was not idle
    trips = human.trips
    r = trips.iloc[0]
    busy = pd.DataFrame({"vehicle_id": [int(r.vehicle_id)],
                         "t": [float(r.t_pickup + 10.0)], "delay_s": [5.0]})
    responses = pd.concat([human.responses, busy], ignore_index=True)
    problems = judged(human, responses=responses)
    assert named(problems, f"response delay at {r.t_pickup + 10.0:.1f} while not idle")


def test_no_response_delays_without_human_drivers(human, human_ii):
    problems = judged(human_ii, responses=human.responses)
    assert problems == [f"{len(human.responses)} response delay(s) at SFL II, which has none "
                        f"(first: vehicle {int(human.responses.iloc[0].vehicle_id)} at "
                        f"{float(human.responses.iloc[0].t):.1f})"]


# ----- legs recomputed from the raw graph --------------------------------------------------------
def test_travel_times_that_disagree_with_the_road_graph(grid):
    # a zone whose stop-to-stop tables say 10% more than its own road edges: the engine
    # drives by the tables (Zone.leg), the audit by the edges
    slow = dataclasses.replace(grid, ff_s=grid.ff_s * 1.1)
    broken = day(slow, "II", audit=False)
    problems = judged(broken, zone=grid)
    assert named(problems, "the raw graph says")
    leg = broken.legs.iloc[0]
    i, j = grid.stop_index[leg.from_stop], grid.stop_index[leg.to_stop]
    manhattan = 40.0 * (abs(i // 3 - j // 3) + abs(i % 3 - j % 3))  # 400 m at 10 m/s a block
    assert leg.t_arrive - leg.t_depart == pytest.approx(1.1 * manhattan)
    assert named(problems, f"took {1.1 * manhattan:.3f} s, the raw graph says {manhattan:.3f} s")


def test_leg_a_few_seconds_long(human_ii):
    legs = human_ii.legs.copy()
    legs.loc[3, "t_arrive"] += 3.0
    assert named(judged(human_ii, legs=legs), "the raw graph says")


def test_cut_leg_off_its_path(sav):
    legs = sav.legs.copy()
    k = int(np.flatnonzero(legs.to_stop.to_numpy() == "")[0])
    legs.loc[k, ["to_lat"]] += 1e-5  # about a metre off the street
    legs.loc[k + 1, ["from_lat"]] += 1e-5
    assert named(judged(sav, legs=legs), "cut leg does not end on its path")


def test_cut_leg_with_a_wrong_distance(sav):
    legs = sav.legs.copy()
    k = int(np.flatnonzero(legs.to_stop.to_numpy() == "")[0])
    legs.loc[k, "distance_m"] += 5.0
    assert named(judged(sav, legs=legs), "cut leg does not end on its path")


def test_rerouted_leg_a_few_seconds_long(sav):
    legs = sav.legs.copy()
    k = int(np.flatnonzero(legs.to_stop.to_numpy() == "")[0])
    legs.loc[k + 1, "t_arrive"] += 4.0
    assert named(judged(sav, legs=legs), f"vehicle 0 leg at {legs.loc[k + 1, 't_depart']:.1f}: "
                                         "took")


def test_matrix_zone_turn_back(street):
    # the same street as a matrix-only zone: a position mid-leg may turn back to the stop
    # just left (docs/design.md §2)
    flat = zone_from_matrix("grid", street.ff_s, street.dist_m, stop_lat=street.stop_lat,
                            stop_lon=street.stop_lon, stop_ids=street.stop_id,
                            idle_stops=street.idle_stops)
    run = day(flat, "III", rows=[(0, 8, T0, 1), (1, 2, T0 + 100, 1)], fleet=1)
    cut = run.legs[run.legs.to_stop == ""]
    assert len(cut) == 1
    assert judged(run) == []
    legs = run.legs.copy()
    k = int(cut.index[0])
    legs.loc[k + 1, "t_arrive"] += 2.0
    assert named(judged(run, legs=legs), "the raw graph says")
    legs = run.legs.copy()
    legs.loc[k, "distance_m"] -= 3.0
    assert named(judged(run, legs=legs), "cut leg does not end on its path")


# ----- SFL IV idle stops and parking -------------------------------------------------------------
@pytest.fixture(scope="module")
def shifts():
    z = grid_zone(4, 4, idle_stops=(0, 15))
    morning = [(5, 0, T0 + 60 * k, 1) for k in range(5)] + [(6, 1, T0 + 400 + 60 * k, 1)
                                                            for k in range(3)]
    afternoon = [(10, 3, 13 * 3600 + 60 * k, 1) for k in range(4)] + [
        (9, 2, 13 * 3600 + 900, 1)]
    return z, morning + afternoon


def test_sfl_iv_idle_stops_recomputed(shifts, monkeypatch):
    z, rows = shifts
    honest = day(z, "IV", rows=rows)
    claimed = [(t, tuple(s)) for t, s in honest.summary["idle_schedule"]]
    assert claimed == [(T0, (5, 6)), (13 * 3600.0, (10, 9))]
    assert judged(honest, idle_schedule=claimed) == []
    # an engine that keeps the zone's own idle stops all day: its vehicles park there, and
    # its schedule is not what the day's demand gives
    import microtransit.sim.engine as engine

    monkeypatch.setattr(engine, "shift_idle_stops",
                        lambda pickups, n, *, fallback, times=None: fallback[:n])
    broken = day(z, "IV", rows=rows, audit=False)
    claimed = [(t, tuple(s)) for t, s in broken.summary["idle_schedule"]]
    assert claimed == [(T0, (0, 15)), (13 * 3600.0, (0, 15))]
    problems = judged(broken, idle_schedule=claimed)
    assert named(problems, "SFL IV shift at 21600.0: idle stops [0, 15], the day's demand "
                           "gives [5, 6]")
    assert named(problems, "SFL IV shift at 46800.0: idle stops [0, 15], the day's demand "
                           "gives [10, 9]")
    # judged without the engine's schedule, the parking alone gives it away
    assert named(judged(broken), "ends the day at s0, not an idle stop") or named(
        judged(broken), "ends the day at s15, not an idle stop")


def test_parked_at_a_stop_that_is_not_an_idle_stop(human_ii):
    legs = human_ii.legs.copy()
    last = legs.groupby("vehicle_id").tail(1)
    relocation = last[last.kind == "relocate"].index[0]
    stop = legs.loc[relocation, "from_stop"]
    legs = legs.drop(index=relocation)
    assert named(judged(human_ii, legs=legs), f"ends the day at {stop}, not an idle stop")


def test_fastest_paths_of_unequal_length():
    # two paths of 80 s from stop a to stop b: 2 x 400 m at 10 m/s or 2 x 300 m at 7.5 m/s;
    # the length must lie between the shortest and the longest fastest path's
    from microtransit.zone import RoadGraph, zone_from_graph

    tail = np.array([0, 1, 0, 2, 1, 3, 2, 3])
    head = np.array([1, 0, 2, 0, 3, 1, 3, 2])
    length = np.array([400.0, 400.0, 300.0, 300.0, 400.0, 400.0, 300.0, 300.0])
    speed = np.where(length == 400.0, 10.0, 7.5)
    graph = RoadGraph.from_edges(np.array([33.70, 33.71, 33.69, 33.70]),
                                 np.array([-84.30, -84.29, -84.29, -84.28]), tail, head,
                                 length, speed)
    z = zone_from_graph("grid", graph, np.array([0, 3]), stop_ids=["a", "b"],
                        idle_stops=np.array([0]))
    run = day(z, "II", rows=[(0, 1, T0 + 60, 1)], fleet=1)
    leg = run.legs.iloc[0]
    assert leg.t_arrive - leg.t_depart == 80.0
    assert leg.distance_m in (600.0, 800.0)
    assert judged(run) == []
    for wrong, ok in ((600.0, True), (800.0, True), (550.0, False), (900.0, False)):
        legs = run.legs.copy()
        legs.loc[0, "distance_m"] = wrong
        assert (judged(run, legs=legs) == []) == ok, wrong
