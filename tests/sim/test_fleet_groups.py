"""Fleet groups in whole runs: places per kind, start stops, both dispatchers; by hand.

``grid_zone(3, 3)``: stops 0..8 (``s0``..``s8``) on a 3x3 grid, 40 s per block; epochs of
30 s from 06:00, decisions applied one epoch later (SFL II, the paper's latency).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from microtransit.config import Scenario
from microtransit.errors import InputError
from microtransit.sim import simulate
from microtransit.zone import grid_zone

T0 = 6 * 3600.0


@pytest.fixture
def zone():
    return grid_zone(3, 3, idle_stops=(0,))


def grouped(fleet, **kw):
    data = {"zone": "grid", "sfl": "II", "fleet": fleet,
            "rebalance": {"enabled": False, "park": "anywhere"}}
    data.update(kw)
    return Scenario.from_dict(data)


def wheelchair_day(demand_of, rows, flags):
    return dataclasses.replace(demand_of(rows), wheelchair=np.asarray(flags, dtype=bool))


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_wheelchair_request_goes_to_the_one_vehicle_with_a_place(zone, demand_of, dispatcher):
    # a shuttle parked at s1 (next to the pickup) and a van at s8; r0 needs a wheelchair
    # place: only the van carries it. Seen at 06:10:30, applied 06:11:00; s8 -> s1 is 3
    # blocks (120 s): pickup 06:13:00. r1, the same trip without the wheelchair, takes the
    # shuttle at s1 from 06:11:00 (no travel)
    fleet = [{"type": "shuttle", "count": 1, "start_stop": "s1"},
             {"type": "van", "count": 1, "start_stop": "s8"}]
    sc = grouped(fleet, dispatcher=dispatcher)
    day = wheelchair_day(demand_of, [(1, 2, T0 + 600), (1, 2, T0 + 600)], [True, False])
    res = simulate(zone, day, sc)
    trips = res.trips.set_index("request_id")
    assert trips.loc["r0", "vehicle_id"] == 1
    assert trips.loc["r0", "t_pickup"] == T0 + 660 + 120
    assert trips.loc["r1", "vehicle_id"] == 0
    assert trips.loc["r1", "t_pickup"] == T0 + 660


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_one_wheelchair_place_serves_two_wheelchair_riders_one_after_the_other(
        zone, demand_of, dispatcher):
    # one van (6 seats, 1 wheelchair place) at s0; r0 and r1 both need the place, s0 -> s2
    # (80 s). Without the wheelchair both would ride together (pickups at 06:11:00, one
    # dwell); with it, r1 waits for r0's drop-off at 06:12:50 (+ dwell) and the drive back
    fleet = [{"type": "van", "count": 1, "start_stop": "s0"}]
    rows = [(0, 2, T0 + 600), (0, 2, T0 + 600)]
    together = simulate(zone, demand_of(rows), grouped(fleet, dispatcher=dispatcher))
    assert list(together.trips.t_pickup) == [T0 + 660, T0 + 660]
    res = simulate(zone, wheelchair_day(demand_of, rows, [True, True]),
                   grouped(fleet, dispatcher=dispatcher))
    first, second = sorted(res.trips.t_pickup)
    assert first == T0 + 660
    # r0 dropped at 06:12:50, dwell to 06:13:20, 80 s back to s0: 06:14:40
    assert second == T0 + 660 + 30 + 80 + 30 + 80
    legs = res.legs
    assert legs.onboard_passengers.max() == 1


def test_seats_per_group_beyond_dispatch_capacity(zone, demand_of):
    # a group of 9 fits the minibus (12 seats) though dispatch.capacity is 6
    fleet = [{"type": "minibus", "count": 1, "start_stop": "s0"}]
    res = simulate(zone, demand_of([(0, 2, T0 + 600, 9)]), grouped(fleet))
    assert res.trips.t_pickup.iloc[0] == T0 + 660
    with pytest.raises(InputError, match="request r0 needs 9 seat"):
        simulate(zone, demand_of([(0, 2, T0 + 600, 9)]),
                 grouped([{"type": "van", "count": 2}]))


def test_request_no_vehicle_can_carry_is_refused_before_the_day(zone, demand_of):
    day = wheelchair_day(demand_of, [(0, 2, T0 + 600), (1, 2, T0 + 700)], [False, True])
    with pytest.raises(InputError, match="request r1 needs a wheelchair place"):
        simulate(zone, day, grouped([{"type": "shuttle", "count": 3}]))
    with pytest.raises(InputError, match="request r1 needs a wheelchair place"):
        simulate(zone, day, Scenario(zone="grid", fleet=2, sfl="II"))


def test_groups_of_paper_shuttles_run_as_fleet_n(zone, demand_of):
    # [[fleet]] of plain shuttles is fleet = N, bit for bit
    rows = [(1, 5, T0 + 600), (3, 8, T0 + 640), (7, 2, T0 + 650), (0, 4, T0 + 900)]
    plain = simulate(zone, demand_of(rows), Scenario(zone="grid", fleet=2, sfl="II"))
    groups = simulate(zone, demand_of(rows), Scenario.from_dict(
        {"zone": "grid", "sfl": "II", "fleet": [{"type": "shuttle", "count": 2}]}))
    assert plain.trips.equals(groups.trips)
    assert plain.legs.equals(groups.legs)


# ----- shifts and breaks ------------------------------------------------------------------
@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_vehicle_enters_service_at_its_shift_start(zone, demand_of, dispatcher):
    # one van at s0, shift from 06:30; r0 asks at 06:10 (s0 -> s2): it waits for the shift.
    # The first decision at or after 06:30:00 is at 06:30:00 (the epoch from 06:29:30):
    # picked up there and then, at s0
    fleet = [{"type": "van", "count": 1, "start_stop": "s0", "shift": [T0 + 1800, T0 + 7200]}]
    res = simulate(zone, demand_of([(0, 2, T0 + 600)]), grouped(fleet, dispatcher=dispatcher))
    assert res.trips.t_pickup.iloc[0] == T0 + 1800
    assert res.legs.t_depart.min() >= T0 + 1800


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_a_break_moves_a_pickup(zone, demand_of, dispatcher):
    # one van at s0, a 600 s break from 06:05 at the earliest (latest 06:20). Idle at the
    # decision of 06:05:00, it breaks until 06:15:00; r0 asks at 06:06 (s0 -> s2), seen at
    # 06:06:30: without the break it is picked up at 06:07:00, with it at 06:15:00
    shift = [T0, T0 + 7200]
    plain = [{"type": "van", "count": 1, "start_stop": "s0", "shift": shift}]
    brk = [{**plain[0], "breaks": [{"length_s": 600, "earliest_s": T0 + 300,
                                    "latest_s": T0 + 1200}]}]
    day = demand_of([(0, 2, T0 + 360)])
    assert simulate(zone, day, grouped(plain, dispatcher=dispatcher)).trips.t_pickup.iloc[0] \
        == T0 + 420
    res = simulate(zone, day, grouped(brk, dispatcher=dispatcher))
    assert res.trips.t_pickup.iloc[0] == T0 + 900


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_shift_end_refuses_work_it_cannot_finish(zone, demand_of, dispatcher):
    # van 0 at s0 ends its shift at 06:15 (back at s0); van 1 at s8 works all day. r0
    # (s0 -> s8, at 06:10) would end at s8 at 06:12:20 + dwell, 160 s from s0: home at
    # 06:15:30 > 06:15 - one epoch: only van 1 may take it (s8 -> s0: 160 s, pickup 06:13:40)
    fleet = [{"type": "van", "count": 1, "start_stop": "s0", "shift": [T0, T0 + 900]},
             {"type": "van", "count": 1, "start_stop": "s8"}]
    res = simulate(zone, demand_of([(0, 8, T0 + 600)]), grouped(fleet, dispatcher=dispatcher))
    assert res.trips.vehicle_id.iloc[0] == 1
    assert res.trips.t_pickup.iloc[0] == T0 + 660 + 160
    # with the shift to 06:20 van 0 takes it at once
    fleet[0]["shift"] = [T0, T0 + 1200]
    res = simulate(zone, demand_of([(0, 8, T0 + 600)]), grouped(fleet, dispatcher=dispatcher))
    assert res.trips.vehicle_id.iloc[0] == 0
    assert res.trips.t_pickup.iloc[0] == T0 + 660


def test_vehicles_table_and_group_kpis(zone, demand_of, tmp_path):
    # the van of the break test: one row, its break taken 06:05:00-06:15:00, its shift
    # worked from 06:00:00 until it went home, and the per-type and per-group KPIs
    fleet = [{"type": "van", "count": 1, "start_stop": "s0", "shift": [T0, T0 + 3600],
              "breaks": [{"length_s": 600, "earliest_s": T0 + 300, "latest_s": T0 + 1200}]},
             {"type": "sedan", "count": 1, "start_stop": "s8"}]
    day = wheelchair_day(demand_of, [(0, 2, T0 + 360), (8, 6, T0 + 400)], [True, False])
    res = simulate(zone, day, grouped(fleet))
    v = res.vehicles.set_index("vehicle_id")
    assert list(v["type"]) == ["van", "sedan"]
    assert list(v["seats"]) == [6, 4]
    assert list(v["wheelchair_places"]) == [1, 0]
    assert [list(b) for b in v.loc[0, "breaks"]] == [[T0 + 300, T0 + 900]]
    # on duty from 06:00:00; idle at s2, 80 s from its end stop s0, it goes home at the
    # first decision after which the next would be too late (t + 30 + 80 > 07:00 - 30 s:
    # 06:58:00) and is back at 06:59:20
    assert [list(w) for w in v.loc[0, "service"]] == [[T0, T0 + 3480, T0 + 3560]]
    assert v.loc[0, "hours_in_service"] == pytest.approx(3560 / 3600)
    assert v.loc[0, "km"] == pytest.approx(0.8 + 0.8)  # s0 -> s2 and home, 400 m a block
    kpi = res.summary["by_vehicle_type"]
    assert kpi["van"]["trips"] == 1
    assert kpi["van"]["breaks_taken"] == 1
    assert kpi["sedan"]["trips"] == 1
    groups = res.summary["by_request_group"]
    assert groups["wheelchair"]["trips"] == 1
    assert groups["other"]["trips"] == 1
    assert groups["wheelchair"]["wait_mean_s"] == 900 - 360
    out = res.write(tmp_path / "run")
    assert (out / "vehicles.parquet").is_file()
    import pandas as pd
    back_in = pd.read_parquet(out / "vehicles.parquet")
    assert list(back_in["type"]) == ["van", "sedan"]


@pytest.mark.parametrize(("rule", "starts"), [("when-idle", [T0 + 300, T0 + 300]),
                                              ("staggered", [T0 + 300, T0 + 600])])
def test_break_rules(zone, demand_of, rule, starts):
    # two idle vans share a 300 s break window from 06:05 to 06:15 (latest start): when
    # idle, both at 06:05:00; staggered, the second from halfway through the window
    fleet = [{"type": "van", "count": 2, "start_stop": "s0", "shift": [T0, T0 + 3600],
              "break_rule": rule,
              "breaks": [{"length_s": 300, "earliest_s": T0 + 300, "latest_s": T0 + 900}]}]
    res = simulate(zone, demand_of([(0, 2, T0 + 2000)]), grouped(fleet))
    assert [b[0][0] for b in res.vehicles["breaks"]] == starts
    assert [b[0][1] - b[0][0] for b in res.vehicles["breaks"]] == [300, 300]


def test_a_break_starts_after_the_last_dwell(zone, demand_of):
    # r0 s1 -> s0 at 06:02:30 is decided for 06:03:30: the van (at s0) is at s1 at 06:04:10,
    # boards (30 s dwell), is back at s0 at 06:05:20 and drops off, dwelling to 06:05:50.
    # The break is due from 06:05:00; the decision at 06:05:30 finds the van idle at the
    # idle stop s0, still dwelling: the break starts when the dwell ends, 06:05:50
    fleet = [{"type": "van", "count": 1, "start_stop": "s0", "shift": [T0, T0 + 3600],
              "breaks": [{"length_s": 300, "earliest_s": T0 + 300, "latest_s": T0 + 900}]}]
    res = simulate(zone, demand_of([(1, 0, T0 + 150)]), grouped(fleet))
    assert res.trips.t_dropoff.iloc[0] == T0 + 320
    assert res.vehicles["breaks"].iloc[0] == [[T0 + 350, T0 + 650]]


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
def test_requests_no_shift_can_serve_are_rejected(zone, demand_of, dispatcher):
    # the only van works 06:00-06:15 from s0 (routes end, back at s0, by 06:14:30).
    # r0 (s0 -> s1 at 06:00:10) rides. r1 (s0 -> s8, 160 s, at 06:11:40) is decided for
    # 06:12:30: even picked up then it would be dropped off and done (two 30 s dwells) at
    # 06:16:10, after 06:14:30: rejected at that decision, while the van is on duty. r2
    # (s8 -> s7 at 06:10:00, decided for 06:11:00) fits that bound (06:13:00) but the van
    # cannot fetch it and be back by 06:14:30, so no plan takes it: rejected when the last
    # shift is over. r3 comes at 06:20, after it: rejected at once. The day ends; nothing
    # is driven for the rejected ones.
    fleet = [{"type": "van", "count": 1, "start_stop": "s0", "shift": [T0, T0 + 900]}]
    day = demand_of([(0, 1, T0 + 10), (0, 8, T0 + 700), (8, 7, T0 + 600), (0, 2, T0 + 1200)])
    res = simulate(zone, day, grouped(fleet, dispatcher=dispatcher))
    trips = res.trips.set_index("request_id")
    assert list(trips.status) == ["served", "rejected", "rejected", "rejected"]
    assert trips.vehicle_id.tolist() == [0, -1, -1, -1]
    assert res.summary["requests_rejected"] == 3
    assert res.summary["audit"] == "passed"
    assert (res.legs.onboard_requests[res.legs.t_depart > T0 + 200] == 0).all()


def test_plan_sizes_groups_in_their_shares():
    # plan's fleet sizes keep the groups' pattern: one van in four, at least one of each
    from microtransit.experiments.fleet_sizing import _seed_scenarios
    from microtransit.fleet import parse_fleet, scale_groups

    groups = parse_fleet([{"type": "van", "count": 1}, {"type": "shuttle", "count": 3}])
    counts = {n: [g.count for g in scale_groups(groups, n)] for n in range(1, 10)}
    assert counts == {1: [0, 1], 2: [1, 1], 3: [1, 2], 4: [1, 3], 5: [1, 4], 6: [2, 4],
                      7: [2, 5], 8: [2, 6], 9: [2, 7]}
    base = Scenario.from_dict({"zone": "grid", "fleet": [g.to_dict() for g in groups]})
    (sc,) = _seed_scenarios(base, "II", 8, seeds=3)
    assert sc.fleet == 8
    assert [g.count for g in sc.fleet_groups] == [2, 6]


# ----- the audit's fleet rules can fail ---------------------------------------------------
def test_audit_fleet_rules_catch_tampered_tables(zone, demand_of):
    from microtransit.audit import audit_run

    fleet = [{"type": "van", "count": 1, "start_stop": "s0", "shift": [T0, T0 + 3600],
              "breaks": [{"length_s": 600, "earliest_s": T0 + 300, "latest_s": T0 + 1200}]},
             {"type": "sedan", "count": 1, "start_stop": "s8"}]
    day = wheelchair_day(demand_of, [(0, 2, T0 + 360), (8, 6, T0 + 400)], [True, False])
    sc = grouped(fleet)
    res = simulate(zone, day, sc)

    def judge(trips, legs=res.legs, demand=day):  # type: ignore[no-untyped-def]
        return audit_run(zone, trips, legs, scenario=sc, demand=demand)

    assert judge(res.trips) == []
    # the sedan's rider said to need a wheelchair place: the sedan has none
    both = dataclasses.replace(day, wheelchair=np.array([True, True]))
    tampered = res.trips.copy()
    tampered["wheelchair"] = [True, True]
    assert any("sedan: 4 seats, 0 wheelchair" in v and "1 wheelchair place(s) taken" in v
               for v in judge(tampered, demand=both))
    # a shift that ended before the van's pickup
    late = grouped([{**fleet[0], "shift": [T0, T0 + 800], "breaks": []}, fleet[1]])
    assert any("outside its shifts [21600, 22400]" in v for v in audit_run(
        zone, res.trips, res.legs, scenario=late, demand=day))
    # a break it could not have taken: 1500 s from 06:05-06:05:30, free only until 06:15
    longer = grouped([{**fleet[0], "breaks": [{"length_s": 1500, "earliest_s": T0 + 300,
                                               "latest_s": T0 + 330}]}, fleet[1]])
    assert any("no break of 1500 s" in v for v in audit_run(
        zone, res.trips, res.legs, scenario=longer, demand=day))
