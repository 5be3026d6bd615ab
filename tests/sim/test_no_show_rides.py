"""Ride limits with no-shows (docs/operating-rules.md "Cancellations and no-shows"): a
no-show's wait, which no planner foresees, may lengthen the rides of the riders on board
beyond their limits, by that wait beyond the planned dwell and by nothing more."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from microtransit.audit import AuditContext
from microtransit.audit.trips import check_rides, no_show_delays
from microtransit.config import DispatchParams, EngineParams, Scenario
from microtransit.demand.model import Demand
from microtransit.sim import audit_run, simulate
from microtransit.zone import grid_zone

T0 = 6 * 3600.0


def requests(rows, *, no_show, t_booked=None):  # type: ignore[no-untyped-def]
    """A day from ``(pickup, dropoff, t_request, passengers)`` rows."""
    n = len(rows)
    return Demand("grid", tuple(f"q{k:03d}" for k in range(n)),
                  tuple(f"u{k % 7}" for k in range(n)),
                  np.array([r[3] for r in rows], dtype=np.int64),
                  np.array([r[0] for r in rows]), np.array([r[1] for r in rows]),
                  np.array([r[2] for r in rows], dtype=float), ("",) * n,
                  t_booked=np.array(t_booked if t_booked is not None else [math.nan] * n,
                                    dtype=float),
                  t_cancel=np.full(n, math.nan), no_show=np.array(no_show, dtype=bool))


def context(zone, res, scenario, demand):  # type: ignore[no-untyped-def]
    """What the audit's rules read, for one rule at a time (the ride limits need no ``D``)."""
    return AuditContext(zone=zone, scenario=scenario, demand=demand, trips=res.trips,
                        legs=res.legs, responses=res.responses, response_times=np.array([]))


@pytest.fixture(scope="module")
def street_run():  # type: ignore[no-untyped-def]
    """r0 rides 1 -> 8 (direct 280 s, limit 1.5 x 280 = 420 s); r1 (4 -> 8), on its way,
    does not show up."""
    street = grid_zone(1, 9, idle_stops=(0,))
    demand = requests([(1, 8, T0 + 10, 1), (4, 8, T0 + 10, 1)], no_show=[False, True])
    scenario = Scenario(zone="grid", fleet=1, sfl="II", seed=0,
                        dispatch=DispatchParams.from_preset("paper", ride_factor=1.5,
                                                            ride_slack_s=0.0),
                        engine=EngineParams.from_preset("paper"))
    return street, demand, scenario, simulate(street, demand, scenario, audit=False)


def test_a_no_show_on_the_way_lengthens_the_ride_by_its_wait_beyond_the_dwell(street_run):  # type: ignore[no-untyped-def]
    # 40 s a hop, dwell 30 s, no_show_wait_s 120 s. The plan: r0 on board at 06:01:40 at
    # stop 1, r1's pickup at stop 4 at 06:04:10 (dwell to 06:04:40), at stop 8 at 06:07:20:
    # a ride of 340 s. r1 is not there: the shuttle waits to 06:06:10, 90 s longer than
    # the planned dwell, and r0 rides 430 s, 10 s over its limit and 80 s within 420 + 90.
    street, demand, scenario, res = street_run
    r0, r1 = res.trips.itertuples(index=False)
    assert (r0.status, r0.t_pickup - T0, r0.t_dropoff - T0) == ("served", 100.0, 530.0)
    assert (r1.status, r1.t_no_show - T0) == ("no_show", 250.0)
    assert r0.direct_time_s == 280.0
    ctx = context(street, res, scenario, demand)
    delays = no_show_delays(ctx)
    assert delays(0, r0.t_pickup, r0.t_dropoff) == 90.0
    assert delays(0, T0 + 300, r0.t_dropoff) == 70.0  # only what lies within the span
    assert delays(0, r0.t_pickup, T0 + 280) == 0.0  # the dwell was planned
    assert delays(1, r0.t_pickup, r0.t_dropoff) == 0.0  # another vehicle's
    assert audit_run(street, res.trips, res.legs, scenario=scenario, demand=demand) == []
    assert res.summary["rides_over_limit"] == 1  # the ride as it happened


@pytest.mark.parametrize(("later", "fails"), [(80.0, False), (81.0, True)])
def test_a_ride_longer_than_the_limit_and_the_no_show_wait_fails(street_run, later, fails):  # type: ignore[no-untyped-def]
    street, demand, scenario, res = street_run
    trips = res.trips.copy()
    trips.loc[0, "t_dropoff"] += later  # a ride of 430 + later s; the limit 420 + 90 s
    ctx = context(street, dataclasses.replace(res, trips=trips), scenario, demand)
    problems = check_rides(ctx)
    assert bool(problems) == fails
    if fails:
        assert problems == ["request q000: on board 511.0 s, above its ride limit 420.0 s "
                            "(max(1.5 x direct 280.0 s, direct + 0 s)) plus the no-show "
                            "waits of its ride 90.0 s"]


def test_without_the_no_show_the_same_ride_fails(street_run):  # type: ignore[no-untyped-def]
    street, demand, scenario, res = street_run
    trips = res.trips.copy()
    trips.loc[1, "t_no_show"] = math.nan  # the tables no longer show the wait
    ctx = context(street, dataclasses.replace(res, trips=trips), scenario, demand)
    assert check_rides(ctx) == [
        "request q000: on board 430.0 s, above its ride limit 420.0 s (max(1.5 x direct "
        "280.0 s, direct + 0 s))"]


def grid_day(seed: int, n: int, *, prebook_every: int) -> Demand:
    """``n`` requests on the 4x4 grid in half an hour (the service tests' day), every 4th
    (k % 4 == 2) a no-show, every ``prebook_every``-th (0: none) booked 20-40 min ahead."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        p, d = rng.choice(16, size=2, replace=False)
        rows.append((int(p), int(d), T0 + float(rng.uniform(0, 1800)), int(rng.integers(1, 3))))
    rows.sort(key=lambda r: r[2])
    rows = [(p, d, round(t, 1), k) for p, d, t, k in rows]
    book = np.random.default_rng(11)
    booked = [round(max(T0, r[2] - float(book.uniform(1200, 2400))), 1)
              if prebook_every and k % prebook_every == 1 else math.nan
              for k, r in enumerate(rows)]
    return requests(rows, no_show=[k % 4 == 2 for k in range(n)], t_booked=booked)


@pytest.mark.parametrize(("sfl", "seed", "prebook_every"),
                         [("II", 3, 0), ("II", 1, 3), ("I", 1, 3), ("I", 2, 3)])
def test_no_show_days_that_failed_their_audit_pass_it(sfl, seed, prebook_every):  # type: ignore[no-untyped-def]
    # the paper preset: these runs exceeded a ride limit after a no-show's wait and failed
    # their own audit ("on board 760.0 s, above its ride limit 680.0 s")
    grid = grid_zone(4, 4, idle_stops=(0, 15))
    scenario = Scenario(zone="grid", fleet=3, sfl=sfl, seed=seed)
    demand = grid_day(5, 25, prebook_every=prebook_every)
    res = simulate(grid, demand, scenario)  # raises AuditError on a violation
    t = res.trips
    p = scenario.dispatch
    limit = np.maximum(p.ride_factor * t.direct_time_s, t.direct_time_s + p.ride_slack_s)
    over = t[t.t_dropoff - t.t_pickup > limit + 1e-3]
    assert len(over) >= 1  # the no-show allowance was needed, not idle
    assert res.summary["rides_over_limit"] == len(over)
    delays = no_show_delays(context(grid, res, scenario, demand))
    for row, lim in zip(over.itertuples(index=False), limit[over.index], strict=True):
        allowed = delays(int(row.vehicle_id), row.t_pickup, row.t_dropoff)
        assert 0 < row.t_dropoff - row.t_pickup - lim <= allowed + 1e-3
