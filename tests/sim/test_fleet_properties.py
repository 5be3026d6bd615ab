"""Fleet rules over random small whole runs (Hypothesis): random groups (types, places,
shifts, breaks), random days with wheelchair riders, both dispatchers, human drivers and
SAVs. Every run finishes and passes the audit (``simulate`` raises otherwise), serves every
request, and, recomputed here from the tables and the configuration alone: never carries
more seats or wheelchair places than the vehicle's type has, serves only within a vehicle's
shifts, and takes each break for its length from a start within its window at an idle
stop."""

from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from microtransit.config import Scenario
from microtransit.fleet import vehicle_specs
from microtransit.sim import simulate
from microtransit.zone import grid_zone

from .conftest import make_demand

T0 = 6 * 3600.0
ZONE = grid_zone(3, 3, idle_stops=(0, 8))


@st.composite
def cases(draw: st.DrawFn):  # type: ignore[no-untyped-def]
    n = draw(st.integers(1, 6))
    rows = []
    for _ in range(n):
        a = draw(st.integers(0, 8))
        b = draw(st.integers(0, 8).filter(lambda s, a=a: s != a))
        rows.append((a, b, T0 + draw(st.integers(0, 1800)), draw(st.integers(1, 3))))
    groups = []
    # a whole-day van always there (every request can be carried and finished)
    groups.append({"type": "van", "count": 1, "seats": 3, "wheelchair_places": 1,
                   "start_stop": f"s{draw(st.integers(0, 8))}"})
    for _ in range(draw(st.integers(0, 2))):
        g = {"type": draw(st.sampled_from(["shuttle", "sedan", "van"])),
             "count": draw(st.integers(1, 2))}
        if draw(st.booleans()):
            start = T0 + draw(st.integers(0, 900))
            end = start + draw(st.integers(900, 2400))
            g["shift"] = [start, end]
            if draw(st.booleans()):
                g["start_stop"] = f"s{draw(st.integers(0, 8))}"
            if draw(st.booleans()):
                early = start + draw(st.integers(0, 300))
                g["breaks"] = [{"length_s": draw(st.sampled_from([60, 300])),
                                "earliest_s": early, "latest_s": early + 300}]
                g["break_rule"] = draw(st.sampled_from(["when-idle", "staggered"]))
        groups.append(g)
    wheel = [draw(st.booleans()) and r[3] <= 3 for r in rows]
    sc = Scenario.from_dict({
        "zone": "grid", "fleet": groups, "sfl": draw(st.sampled_from(["I", "II", "III"])),
        "dispatcher": draw(st.sampled_from(["cg", "insertion"])),
        "dispatch": {"preset": draw(st.sampled_from(["paper", "service"]))}})
    demand = dataclasses.replace(make_demand(rows), wheelchair=np.asarray(wheel, dtype=bool))
    return demand, sc


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_fleet_rules_hold_over_whole_runs(case):  # type: ignore[no-untyped-def]
    demand, sc = case
    res = simulate(ZONE, demand, sc, response_times=np.array([5.0, 40.0]))
    trips, legs = res.trips, res.legs
    assert np.isfinite(trips["t_dropoff"]).all()
    specs = vehicle_specs(sc.fleet_groups, fleet=sc.fleet, seats=sc.dispatch.capacity,
                          stop_index=ZONE.stop_index)
    wc = demand.wheelchair.astype(np.int64)
    pax = trips["passengers"].to_numpy()
    for sp in specs:
        mine = (trips["vehicle_id"] == sp.vid).to_numpy()
        pick, drop = trips["t_pickup"].to_numpy()[mine], trips["t_dropoff"].to_numpy()[mine]
        for leg in legs[legs.vehicle_id == sp.vid].itertuples():
            on = (pick <= leg.t_depart + 1e-6) & (drop >= leg.t_arrive - 1e-6)
            assert int((pax[mine] - wc[mine])[on].sum()) <= sp.seats
            assert int(wc[mine][on].sum()) <= sp.wheelchair_places
        if sp.shifts:
            (s, e), = sp.shifts
            assert ((pick >= s) & (drop <= e)).all()
        row = res.vehicles.set_index("vehicle_id").loc[sp.vid]
        for (b0, b1), cfg in zip(row["breaks"], sp.breaks, strict=False):
            # SFL I: a response delay (at most 40 s here) may make it later
            slack = 40.0 if sc.sfl == "I" else 0.0
            assert cfg.earliest_s <= b0 <= cfg.latest_s + slack
            assert b1 - b0 == cfg.length_s
            # where it stood then: an idle stop, and nothing served meanwhile
            before = legs[(legs.vehicle_id == sp.vid) & (legs.t_arrive <= b0 + 1e-6)]
            after = legs[(legs.vehicle_id == sp.vid) & (legs.t_depart > b0 + 1e-6)]
            mine_legs = legs[legs.vehicle_id == sp.vid]
            if len(before):
                assert before.to_stop.iloc[-1] in ("s0", "s8")
            elif len(mine_legs):  # where it started the day
                assert mine_legs.from_stop.iloc[0] in ("s0", "s8")
            assert not len(after) or after.t_depart.min() >= b1 - 1e-6
            assert not (((pick > b0) & (pick < b1)) | ((drop > b0) & (drop < b1))).any()
