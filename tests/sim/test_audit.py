"""The run audit accepts sound runs and rejects each kind of corrupted table."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from microtransit.config import Scenario
from microtransit.sim import audit_run, simulate
from microtransit.zone import grid_zone

T0 = 6 * 3600.0


@pytest.fixture(scope="module")
def zone():
    return grid_zone(3, 3, idle_stops=(0, 8))


@pytest.fixture
def run(zone, demand_of, append_dispatcher):
    rows = [(4, 8, T0 + 600, 3), (1, 5, T0 + 610, 2), (6, 2, T0 + 900, 1), (3, 7, T0 + 1500, 4)]
    sc = Scenario(zone="grid", fleet=2, sfl="II")
    demand = demand_of(rows)
    res = simulate(zone, demand, sc, dispatcher=append_dispatcher())
    res.demand = demand  # type: ignore[attr-defined]
    return res


def problems(zone, run, trips=None, legs=None, **dispatch):
    sc = run.scenario.replace(dispatch=dataclasses.replace(run.scenario.dispatch, **dispatch))
    return audit_run(zone, run.trips if trips is None else trips,
                     run.legs if legs is None else legs, scenario=sc, demand=run.demand,
                     responses=run.responses)


def test_sound_run_passes(zone, run):
    assert problems(zone, run) == []


def test_missing_pickup(zone, run):
    trips = run.trips.copy()
    trips.loc[0, "t_pickup"] = np.nan
    assert any("not picked up" in p for p in problems(zone, run, trips=trips))


def test_negative_wait(zone, run):
    trips = run.trips.copy()
    trips.loc[1, "t_pickup"] = trips.loc[1, "t_request"] - 5
    assert any("negative wait" in p for p in problems(zone, run, trips=trips))


def test_dropoff_before_pickup(zone, run):
    trips = run.trips.copy()
    trips.loc[2, "t_dropoff"] = trips.loc[2, "t_pickup"]
    assert any("not after pickup" in p for p in problems(zone, run, trips=trips))


def test_other_vehicle(zone, run):
    trips = run.trips.copy()
    trips.loc[0, "vehicle_id"] = 1 - trips.loc[0, "vehicle_id"]
    assert any("was not at" in p for p in problems(zone, run, trips=trips))


def test_capacity(zone, run):
    assert run.legs.onboard_passengers.max() >= 3
    assert any("persons on board" in p for p in problems(zone, run, capacity=2))


def test_reported_load_mismatch(zone, run):
    legs = run.legs.copy()
    k = int(np.flatnonzero(legs.onboard_passengers.to_numpy() > 0)[0])
    legs.loc[k, "onboard_passengers"] += 1
    assert any("reports" in p for p in problems(zone, run, legs=legs))


def test_leg_not_continuous_in_place(zone, run):
    legs = run.legs.copy()
    v0 = legs.index[legs.vehicle_id == legs.vehicle_id.iloc[0]]
    legs.loc[v0[1], "from_stop"] = "s3" if legs.loc[v0[1], "from_stop"] != "s3" else "s5"
    assert any("did not end" in p for p in problems(zone, run, legs=legs))


def test_two_places_at_once(zone, run):
    legs = run.legs.copy()
    v0 = legs.index[legs.vehicle_id == legs.vehicle_id.iloc[0]]
    shift = legs.loc[v0[1], "t_depart"] - legs.loc[v0[0], "t_arrive"] + 10
    legs.loc[v0[1], ["t_depart", "t_arrive"]] -= shift
    assert any("two places" in p for p in problems(zone, run, legs=legs))


def test_leg_time_differs_from_zone(zone, run):
    legs = run.legs.copy()
    legs.loc[0, "t_arrive"] += 7
    assert any("the raw graph says" in p for p in problems(zone, run, legs=legs))


def test_leg_distance_differs_from_zone(zone, run):
    legs = run.legs.copy()
    legs.loc[0, "distance_m"] *= 1.1
    assert any("m, the raw graph says" in p for p in problems(zone, run, legs=legs))


def test_idle_away_from_idle_stops(zone, run):
    legs = run.legs.copy()
    last = legs.groupby("vehicle_id").tail(1)
    relocations = last[last.kind == "relocate"]
    assert len(relocations) > 0
    legs = legs.drop(index=relocations.index[:1])
    assert any("not an idle stop" in p for p in problems(zone, run, legs=legs))


def test_audit_applies_every_rule_of_the_registry_in_order(zone, run, monkeypatch):
    """A new rule is one function added to ``microtransit.audit.RULES``: it sees the run
    under audit and its messages come after the earlier rules'."""
    import microtransit.audit as audit

    seen = []

    def no_vehicle_zero(ctx: audit.AuditContext) -> list[str]:
        seen.append((ctx.trips is trips, sorted(ctx.by_vehicle)))
        return [f"vehicle 0 drove {int((ctx.legs.vehicle_id == 0).sum())} legs"]

    trips = run.trips.copy()
    trips.loc[0, "t_pickup"] = np.nan  # a violation of an existing rule (check_trips)
    monkeypatch.setattr(audit, "RULES", (*audit.RULES, no_vehicle_zero))
    found = problems(zone, run, trips=trips)
    legs0 = int((run.legs.vehicle_id == 0).sum())
    assert legs0 > 0
    assert found[-1] == f"vehicle 0 drove {legs0} legs"
    assert any("not picked up" in p for p in found[:-1])
    assert seen == [(True, sorted(set(run.legs.vehicle_id.tolist())))]
    monkeypatch.setattr(audit, "RULES", (no_vehicle_zero,))
    assert problems(zone, run) == [f"vehicle 0 drove {legs0} legs"]
