"""Dispatch options in whole runs: plan latency, re-assignment, fleet start, parking anywhere.

Tiny grids with hand-checked timelines: ``grid_zone(rows, cols)`` has a stop at every
intersection (stop ``r * cols + c``), 40 s per block, no congestion, dwell 30 s. Epochs
are 30 s from 06:00 (T0); a request is seen by the first epoch starting after it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from microtransit.config import SFLS, DispatchParams, EngineParams, RebalanceParams, Scenario
from microtransit.dispatch.types import DispatchResult, DispatchStats, Visit
from microtransit.sim.engine import Engine, start_stops
from microtransit.zone import grid_zone

from ..conftest import check_sound
from .conftest import simulate_kept as simulate

T0 = 6 * 3600.0
RESPONSES = np.array([10.0, 18.0, 40.0, 120.0])


def scenario(**kw) -> Scenario:
    base = dict(zone="grid", fleet=1, sfl="II", seed=0)
    base.update(kw)
    return Scenario(**base)


def check_served_once(res) -> None:
    """Every request picked up and dropped off, and the tables pass the audit (which a
    copy with a rider lost or a ride stretched fails)."""
    trips = res.trips
    assert trips.t_pickup.notna().all()
    assert trips.t_dropoff.notna().all()
    assert (trips.t_dropoff > trips.t_pickup).all()
    assert (trips.vehicle_id >= 0).all()
    check_sound(res.zone, res.demand, res, response_times=res.response_times)


# ----- plan latency -------------------------------------------------------------------------


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
@pytest.mark.parametrize("sfl", ["II", "III"])
def test_latency_none_picks_up_one_epoch_earlier(dispatcher, sfl, demand_of):
    # One idle vehicle at stop 0; request at 06:10:10 from stop 4 to stop 8 (two blocks
    # each). It is seen by the epoch starting 06:10:30 (not on an epoch boundary: which
    # epoch sees a request asked exactly at an epoch start is not tested here).
    #   latency "epoch": the plan applies at 06:11:00; pickup 80 s later at 06:12:20;
    #                    dwell 30 s, two blocks: drop-off at 06:13:30
    #   latency "none":  the plan applies at 06:10:30: pickup 06:11:50, drop-off 06:13:00
    zone = grid_zone(3, 3, idle_stops=(0,))
    t_req = T0 + 610
    got = {}
    for latency in ("epoch", "none"):
        sc = scenario(sfl=sfl, dispatcher=dispatcher, engine=EngineParams(latency=latency))
        res = simulate(zone, demand_of([(4, 8, t_req)]), sc)
        check_served_once(res)
        got[latency] = res.trips.iloc[0]
        # the vehicle leaves stop 0 when the plan applies
        first = res.legs.iloc[0]
        assert first.from_stop == "s0"
        assert first.to_stop == "s4"
        assert first.t_depart == got[latency].t_assigned
    epoch, none = got["epoch"], got["none"]
    assert (epoch.t_assigned, epoch.t_pickup, epoch.t_dropoff) == (
        T0 + 660, T0 + 740, T0 + 850)
    assert (none.t_assigned, none.t_pickup, none.t_dropoff) == (
        T0 + 630, T0 + 710, T0 + 820)
    assert epoch.t_pickup - none.t_pickup == 30.0


def test_request_at_an_epoch_start(demand_of, append_dispatcher):
    # a request asked exactly at 06:10:30, an epoch start: under the paper's latency the
    # epoch starting then sees only requests that arrived before it (docs/simulation.md), so the
    # 06:11:00 epoch takes it; without latency the decision is made at 06:10:30 itself,
    # and the request is in it
    zone = grid_zone(3, 3, idle_stops=(0,))
    for latency, t_seen in (("epoch", T0 + 660), ("none", T0 + 630)):
        d = append_dispatcher()
        res = simulate(zone, demand_of([(4, 8, T0 + 630)]),
                       scenario(engine=EngineParams(latency=latency)), dispatcher=d)
        t_epoch, _states, pending = d.calls[0]
        assert (t_epoch, pending) == (t_seen, [0])
        check_served_once(res)


def test_latency_none_dispatches_at_the_epoch_start(demand_of, append_dispatcher):
    # the dispatcher sees the vehicles as they are at the epoch start (t_ready = t_tau),
    # not one epoch later
    zone = grid_zone(3, 3, idle_stops=(0,))
    for latency, lag in (("epoch", 30.0), ("none", 0.0)):
        d = append_dispatcher()
        simulate(zone, demand_of([(4, 8, T0 + 610)]),
                 scenario(engine=EngineParams(latency=latency)), dispatcher=d)
        t_epoch, states, pending = d.calls[0]
        assert (t_epoch, pending) == (T0 + 630, [0])
        assert states[0].t_ready == T0 + 630 + lag
        assert states[0].origin_stop == 0


# ----- re-assignment ---------------------------------------------------------------------------

# A straight street of 9 stops (grid 1 x 9), idle stops 2 and 7: vehicle A (0) starts at
# stop 2, B (1) at stop 7. X (request 0) asks at 06:10:00 for 4 -> 5: A is 80 s away, B
# 120 s, so the epoch of 06:10:30 gives X to A, which leaves stop 2 at 06:11:00. Y
# (request 1) asks at 06:10:40 for 1 -> 0; at the decision time 06:11:30 A is 30 s out,
# 10 s before stop 3. Serving Y first (via 3 and 2: at stop 1 at 06:13:00) and leaving X
# to B (at stop 4 at 06:13:30) waits 140 + 210 = 350 s; A serving both waits at least
# 140 + 250 = 390 s. So X moves to B.
LINE_ROWS = [(4, 5, T0 + 600), (1, 0, T0 + 640)]


def line_zone():
    return grid_zone(1, 9, idle_stops=(2, 7))


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
@pytest.mark.parametrize("reassign", ["always", "sav"])
def test_request_moves_to_the_vehicle_that_gets_nearer(dispatcher, reassign, demand_of):
    sc = scenario(fleet=2, sfl="III", dispatcher=dispatcher,
                  engine=EngineParams(reassign=reassign))
    res = simulate(line_zone(), demand_of(LINE_ROWS), sc, audit=True)
    check_served_once(res)
    x, y = res.trips.iloc[0], res.trips.iloc[1]
    # X: first assigned at 06:11:00 (kept), served by B: 06:11:30 + 3 blocks = 06:13:30
    assert x.vehicle_id == 1
    assert x.t_assigned == T0 + 660
    assert (x.t_pickup, x.t_dropoff) == (T0 + 810, T0 + 880)
    # Y: A drives on to stop 3, back through 2 to 1 (10 + 40 + 40 s), then to 0
    assert y.vehicle_id == 0
    assert y.t_assigned == T0 + 690
    assert (y.t_pickup, y.t_dropoff) == (T0 + 780, T0 + 850)
    # one re-assignment, counted in the epoch that saw Y (06:11:00)
    ep = res.epochs
    assert ep.reassigned.sum() == 1
    assert ep.loc[ep.reassigned > 0, "t"].tolist() == [T0 + 660]
    assert res.summary["fallbacks"] == 0
    # the legs: the trip's vehicle is the one standing at the pickup and drop-off stops
    for trip in (x, y):
        legs = res.legs[res.legs.vehicle_id == trip.vehicle_id]
        assert ((legs.to_stop == trip.pickup_stop) & (legs.t_arrive == trip.t_pickup)).any()
        assert ((legs.to_stop == trip.dropoff_stop)
                & (legs.t_arrive == trip.t_dropoff)).any()
    # A never reaches stop 4: its leg towards X is cut on the road
    a_legs = res.legs[res.legs.vehicle_id == 0]
    assert not (a_legs.to_stop == "s4").any()
    assert (a_legs.to_stop == "").sum() == 1


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
@pytest.mark.parametrize(("sfl", "reassign"), [("III", "never"), ("II", "sav"),
                                               ("I", "sav")])
def test_no_reassignment_when_not_allowed(dispatcher, sfl, reassign, demand_of):
    sc = scenario(fleet=2, sfl=sfl, dispatcher=dispatcher, seed=3,
                  engine=EngineParams(reassign=reassign))
    res = simulate(line_zone(), demand_of(LINE_ROWS), sc, response_times=RESPONSES)
    check_served_once(res)
    assert res.epochs.reassigned.sum() == 0
    assert res.trips.iloc[0].vehicle_id == 0  # X stays with A
    if sfl == "III":
        # A picks up X at 06:12:20, goes back for Y (06:14:50) and drops Y before X
        x, y = res.trips.iloc[0], res.trips.iloc[1]
        assert (x.t_pickup, y.t_pickup, y.vehicle_id) == (T0 + 740, T0 + 890, 0)


class MoveDispatcher:
    """A double: request 0 goes to vehicle 0 when first pending; at the first later epoch
    where vehicle 0's state lists it as movable, it moves to vehicle 1."""

    def __init__(self) -> None:
        self.calls: list[tuple[float, list, list[int]]] = []
        self.moved_at: float | None = None

    def prepare(self, day):
        pass  # nothing of the day is needed: request 0 and vehicles 0 and 1 are fixed

    def dispatch(self, *, t_epoch, vehicles, pending):
        self.calls.append((t_epoch, list(vehicles), list(pending)))
        plans = {v.vid: tuple(v.plan) for v in vehicles}
        assigned = {}
        for n in pending:
            plans[0] = plans[0] + (Visit(n, True), Visit(n, False))
            assigned[n] = 0
        stats = DispatchStats(status="optimal")
        a = next(v for v in vehicles if v.vid == 0)
        if self.moved_at is None and 0 in a.movable:
            plans[0] = tuple(x for x in plans[0] if x.request != 0)
            plans[1] = plans[1] + (Visit(0, True), Visit(0, False))
            assigned[0] = 1
            self.moved_at = t_epoch
        return DispatchResult(plans, assigned, stats)


@pytest.mark.parametrize(("sfl", "delay"), [("III", 0.0), ("I", 50.0)])
def test_engine_bookkeeping_of_a_move(sfl, delay, demand_of):
    # grid 3 x 3, idle stops 0 and 8: A at 0, B at 8. Request 0 (8 -> 5) asks at 06:10:00,
    # goes to A at 06:11:00 (the epoch of 06:10:30); the next epoch (06:11:00) sees it
    # movable in A's plan (an SAV on its way, or at SFL I a driver still to respond) and
    # moves it to B, effective 06:11:30. B stands at stop 8: it picks up as soon as it
    # may leave (at once, or after its driver's response delay), then 30 + 40 s to stop 5.
    zone = grid_zone(3, 3, idle_stops=(0, 8))
    d = MoveDispatcher()
    sc = scenario(fleet=2, sfl=sfl, engine=EngineParams(reassign="always"))
    res = simulate(zone, demand_of([(8, 5, T0 + 600)]), sc, dispatcher=d,
                   response_times=np.array([delay]) if sfl == "I" else None)
    check_served_once(res)
    assert d.moved_at == T0 + 660
    # the move happened in an epoch with nothing pending: the engine still dispatched
    moving_call = next(c for c in d.calls if c[0] == T0 + 660)
    assert moving_call[2] == []
    trip = res.trips.iloc[0]
    assert trip.vehicle_id == 1
    assert trip.t_assigned == T0 + 660  # the first assignment's time
    assert (trip.t_pickup, trip.t_dropoff) == (T0 + 690 + delay, T0 + 760 + delay)
    ep = res.epochs
    assert ep.reassigned.sum() == 1
    assert ep.loc[ep.reassigned > 0, "t"].tolist() == [T0 + 660]
    # movable while not picked up (B's state lists it until then), never after
    for t, states, _ in d.calls:
        b = next(s for s in states if s.vid == 1)
        if t > T0 + 660:
            assert (0 in b.movable) == (t + 30 < trip.t_pickup), t
            assert all(0 not in s.movable for s in states if s.vid == 0)


def test_movable_only_where_reassignment_is_on(demand_of, append_dispatcher):
    zone = grid_zone(3, 3, idle_stops=(0, 8))
    rows = [(4, 8, T0 + 600), (1, 2, T0 + 610)]
    for sfl, reassign, expect in (("II", "sav", False), ("III", "sav", True),
                                  ("IV", "sav", True), ("II", "always", True),
                                  ("III", "never", False), ("I", "never", False)):
        d = append_dispatcher(choose=lambda n, states: 0)
        simulate(zone, demand_of(rows), scenario(fleet=2, sfl=sfl,
                                                 engine=EngineParams(reassign=reassign)),
                 dispatcher=d)
        listed = any(s.movable for _t, states, _p in d.calls for s in states)
        assert listed == expect, (sfl, reassign)


# ----- fleet start ---------------------------------------------------------------------------


def test_start_stops_idle_stops_round_robin():
    times = np.asarray(grid_zone(3, 3).time_s)
    idle = np.array([3, 7])
    assert start_stops("idle-stops", 5, idle, times) == [3, 7, 3, 7, 3]
    assert start_stops("idle-stops", 1, idle, times) == [3]


def test_start_stops_spread_farthest_point_by_hand():
    # 3 x 3 grid from the centre (4): the corners (80 s from 4, ties by index) 0, then
    # 2, 6, 8 (each 80 s from the nearest chosen), then the edge midpoints (40 s)
    times = np.asarray(grid_zone(3, 3).time_s)
    idle = np.array([4, 0])
    order = [4, 0, 2, 6, 8, 1, 3, 5, 7]
    for fleet in range(1, 10):
        assert start_stops("spread", fleet, idle, times) == order[:fleet]
    assert start_stops("spread", 11, idle, times) == [*order, 4, 0]


@pytest.mark.parametrize(("rows", "cols", "idle"), [(3, 3, (8,)), (4, 4, (0, 15)),
                                                    (1, 9, (2, 7)), (4, 4, (5,))])
def test_start_stops_spread_invariants(rows, cols, idle):
    zone = grid_zone(rows, cols, idle_stops=idle)
    times = np.asarray(zone.time_s)
    sym = np.minimum(times, times.T)
    n = times.shape[0]
    idle_arr = np.asarray(idle)
    for fleet in (1, 2, 3, n - 1, n):
        got = start_stops("spread", fleet, idle_arr, times)
        assert got == start_stops("spread", fleet, idle_arr.copy(), times.copy())
        assert len(got) == fleet
        assert len(set(got)) == fleet
        assert got[0] == idle[0]
        # each next stop is as far as any stop left from the ones chosen before it
        for k in range(1, fleet):
            d_k = min(sym[got[k], s] for s in got[:k])
            best = max(min(sym[s, c] for c in got[:k]) for s in range(n) if s not in got[:k])
            assert d_k == best
    assert sorted(start_stops("spread", n, idle_arr, times)) == list(range(n))
    twice = start_stops("spread", 2 * n + 1, idle_arr, times)
    assert twice == start_stops("spread", n, idle_arr, times) * 2 + [idle[0]]


def test_start_stops_index_by_hand():
    # vehicle v at stop floor(v * stops / fleet), whatever the idle stops
    times = np.asarray(grid_zone(4, 4).time_s)  # 16 stops
    idle = np.array([15])
    assert start_stops("index", 5, idle, times) == [0, 3, 6, 9, 12]
    assert start_stops("index", 1, idle, times) == [0]
    assert start_stops("index", 16, idle, times) == list(range(16))
    # more vehicles than stops: floor(v * 16 / 20) = 0 0 1 2 3 4 4 5 6 7 8 8 9 ...
    assert start_stops("index", 20, idle, times) == [
        0, 0, 1, 2, 3, 4, 4, 5, 6, 7, 8, 8, 9, 10, 11, 12, 12, 13, 14, 15]


@pytest.mark.parametrize("rule", ["idle-stops", "spread", "index"])
def test_engine_starts_the_fleet_where_the_rule_says(rule, demand_of, append_dispatcher):
    zone = grid_zone(4, 4, idle_stops=(0, 15))
    sc = scenario(fleet=3, engine=EngineParams(fleet_start=rule))
    eng = Engine(zone, demand_of([(1, 2, T0 + 60)]), sc, dispatcher=append_dispatcher())
    expect = start_stops(rule, 3, np.array([0, 15]), np.asarray(zone.time_s))
    assert [v.stop for v in eng.vehicles] == expect
    if rule == "idle-stops":
        assert expect == [0, 15, 0]
    elif rule == "index":
        assert expect == [0, 5, 10]  # floor(v * 16 / 3)
    else:
        assert expect[0] == 0
        assert len(set(expect)) == 3
    # each vehicle's first leg starts at its start stop
    res = simulate(zone, demand_of([(1, 2, T0 + 60), (14, 13, T0 + 300), (5, 10, T0 + 900)]),
                   sc)
    check_served_once(res)
    for vid, legs in res.legs.groupby("vehicle_id"):
        assert legs.iloc[0].from_stop == f"s{expect[vid]}"


# ----- parking anywhere -----------------------------------------------------------------------


def test_park_anywhere_stays_where_it_dropped_off(demand_of):
    zone = grid_zone(3, 3, idle_stops=(0,))
    rows = [(4, 8, T0 + 600), (8, 6, T0 + 1500), (2, 1, T0 + 3000)]
    stay = scenario(rebalance=RebalanceParams(enabled=False, park="anywhere"))
    res = simulate(zone, demand_of(rows), stay, audit=True)
    check_served_once(res)
    legs = res.legs
    assert (legs.kind == "service").all()  # no relocation at all
    assert res.epochs.relocations.sum() == 0
    # it starts each trip from where the last one ended: 0 -> 4 -> 8 | 8 -> 6 | 6 -> 2 -> 1
    assert list(legs.from_stop) == ["s0", "s4", "s8", "s6", "s2"]
    assert list(legs.to_stop) == ["s4", "s8", "s6", "s2", "s1"]
    assert legs.iloc[-1].to_stop == "s1"  # the day ends away from the idle stop
    # request 1 is picked up at stop 8 where the vehicle stood: at once when the plan
    # applies (seen 06:25:30, applied 06:26:00), no drive
    assert res.trips.iloc[1].t_pickup == T0 + 1560
    # without "anywhere" (rebalance off) the vehicle goes back to its idle stop
    off = simulate(zone, demand_of(rows), scenario(rebalance=RebalanceParams(enabled=False)))
    assert (off.legs.kind == "relocate").any()
    assert off.legs.iloc[-1].to_stop == "s0"


def test_park_anywhere_with_spread_start_and_several_vehicles(demand_of):
    zone = grid_zone(4, 4, idle_stops=(0, 15))
    sc = scenario(fleet=3, sfl="III",
                  engine=EngineParams(fleet_start="spread", reassign="always"),
                  rebalance=RebalanceParams(enabled=False, park="anywhere"))
    res = simulate(zone, demand_of([(1, 12, T0 + 100), (12, 1, T0 + 130), (7, 15, T0 + 700),
                                    (8, 11, T0 + 720), (5, 7, T0 + 2000)]), sc)
    check_served_once(res)
    assert (res.legs.kind == "service").all()


def test_park_anywhere_needs_rebalancing_off():
    with pytest.raises(ValueError, match="anywhere"):
        RebalanceParams(enabled=True, park="anywhere")
    with pytest.raises(ValueError, match="park"):
        RebalanceParams(enabled=False, park="somewhere")


# ----- every option with every SFL -----------------------------------------------------------

GRID_ROWS = [(1, 12, 21652.0, 2), (12, 1, 21864.0, 1), (7, 15, 22171.0, 3), (8, 11, 22420.0, 2),
             (5, 7, 22671.0, 3), (9, 6, 22865.0, 2), (3, 6, 23106.0, 3), (0, 13, 23313.0, 2),
             (2, 12, 23562.0, 1), (14, 7, 23841.0, 3), (3, 11, 24056.0, 2), (8, 0, 24329.0, 3),
             (11, 13, 24596.0, 2), (14, 4, 24729.0, 2)]


def grid_run(sfl, dispatch, demand_of, **kw):
    zone = grid_zone(4, 4, idle_stops=(0, 15))
    kw.setdefault("engine", EngineParams.from_preset(dispatch.preset))
    sc = Scenario(zone="grid", fleet=2, sfl=sfl, seed=1, dispatch=dispatch, **kw)
    return simulate(zone, demand_of(GRID_ROWS), sc, response_times=RESPONSES)


KPIS = ["requests", "users", "wait_mean_s", "wait_p95_s", "travel_mean_s", "km_total",
        "empty_km", "shared_km", "ridesharing_rate", "km_per_vehicle", "fallbacks",
        "day_end_s"]


@pytest.mark.parametrize("sfl", SFLS)
def test_paper_preset_is_the_default(sfl, demand_of):
    # the paper preset, reached back from the service preset, runs the default day exactly
    back = Scenario().with_overrides({"dispatch.preset": "service"}).with_overrides(
        {"dispatch.preset": "paper"})
    assert back == Scenario()
    assert back.dispatch == DispatchParams.from_preset("paper") == DispatchParams()
    back = back.dispatch
    paper = grid_run(sfl, back, demand_of)
    default = grid_run(sfl, DispatchParams(), demand_of)
    check_served_once(paper)
    for k in KPIS:
        assert paper.summary[k] == default.summary[k], k
    pd.testing.assert_frame_equal(paper.trips, default.trips)
    pd.testing.assert_frame_equal(paper.legs, default.legs)


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
@pytest.mark.parametrize("reassign", ["always", "sav"])
@pytest.mark.parametrize("sfl", SFLS)
def test_service_options_work_at_every_sfl(sfl, reassign, dispatcher, demand_of):
    # the service preset (reassign = "always": human drivers' requests may move too), and
    # with reassign = "sav" (only SAVs' requests move: none at SFL I and II)
    dispatch = DispatchParams.from_preset("service")
    engine = EngineParams.from_preset("service", reassign=reassign)
    assert engine.reassigns(sfl) == (reassign == "always" or sfl in ("III", "IV"))
    res = grid_run(sfl, dispatch, demand_of, dispatcher=dispatcher,  # rebalancing on
                   engine=engine)
    check_served_once(res)
    assert res.summary["requests"] == 14
    assert res.summary["fallbacks"] == 0
    assert res.scenario.rebalance.enabled
    if not engine.reassigns(sfl):
        # no request moved: each was picked up by the vehicle it was first assigned to
        assert res.epochs.reassigned.sum() == 0
    if sfl == "I":
        # human drivers' response delays make a move worth it on this day: one request
        # moves when they may (golden), so the two settings run different days
        assert res.epochs.reassigned.sum() == (1 if reassign == "always" else 0)
    # the day ends with every vehicle at an idle stop in force then (rebalancing on)
    final_idle = {f"s{s}" for s in res.summary["idle_schedule"][-1][1]}
    for _vid, legs in res.legs.groupby("vehicle_id"):
        assert legs.iloc[-1].to_stop in final_idle


def random_rows(seed: int, n: int = 20) -> list[tuple[int, int, float, int]]:
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        a, b = rng.choice(16, size=2, replace=False)
        rows.append((int(a), int(b), float(T0 + rng.uniform(0, 3600)), int(rng.integers(1, 4))))
    return rows


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_reassignment_runs_keep_every_invariant(dispatcher, demand_of):
    # re-assignment everywhere, with and without plan latency and rebalancing: every run
    # passes the audit, and moves happen (human drivers' response delays make many)
    zone = grid_zone(4, 4, idle_stops=(0, 15))
    moves = 0
    for seed, sfl, latency, park in ((0, "I", "none", False), (1, "II", "epoch", True),
                                     (2, "III", "none", True), (3, "IV", "epoch", False),
                                     (4, "I", "epoch", True), (5, "III", "epoch", False)):
        rebalance = RebalanceParams(enabled=False, park="anywhere") if park else RebalanceParams()
        sc = Scenario(zone="grid", fleet=3, sfl=sfl, seed=seed, dispatcher=dispatcher,
                      dispatch=DispatchParams.from_preset("service"),
                      engine=EngineParams.from_preset("service", reassign="always",
                                                      latency=latency),
                      rebalance=rebalance)
        res = simulate(zone, demand_of(random_rows(seed)), sc,
                       response_times=np.array([10.0, 60.0, 200.0]))
        check_served_once(res)
        trips = res.trips
        assert (trips.t_assigned >= trips.t_request).all()
        assert (trips.t_assigned <= trips.t_pickup).all()
        assert res.summary["fallbacks"] == 0
        moves += int(res.epochs.reassigned.sum())
        if park:
            assert (res.legs.kind == "service").all()
        # the same scenario without re-assignment moves nothing
        never = simulate(zone, demand_of(random_rows(seed)),
                         sc.replace(engine=dataclasses.replace(sc.engine, reassign="never")),
                         response_times=np.array([10.0, 60.0, 200.0]))
        check_served_once(never)
        assert never.epochs.reassigned.sum() == 0
    assert moves > 0


@pytest.mark.parametrize(("fleet", "want"), [(1, [0]), (3, [0, 5, 10]), (4, [0, 4, 8, 12]),
                                             (16, list(range(16))), (20, [0, 0, 1, 2, 3, 4,
                                                                          4, 5, 6, 7, 8, 8,
                                                                          9, 10, 11, 12, 12,
                                                                          13, 14, 15])])
def test_start_index_puts_vehicle_v_at_stop_v_times_stops_over_fleet(fleet, want):
    # 16 stops: vehicle v at floor(16 v / fleet), by hand
    times = np.zeros((16, 16))
    assert start_stops("index", fleet, np.array([3]), times) == want
    assert want == [v * 16 // fleet for v in range(fleet)]
