"""The engine's idle-vehicle rules, each on a hand-built day (docs/design.md §6, §7):

- V_idle_hat is "idle and not at an idle stop": a human driver on its way to an idle stop
  is in it, with its times running through the end of its leg;
- every unoccupied human-driven shuttle, standing or on its way to an idle stop, acts on
  new work after a sampled response delay;
- equally good vehicles share the work (least-used first), not the lowest id.
"""

from __future__ import annotations

import numpy as np
import pytest

from microtransit.config import EngineParams, Scenario
from microtransit.control import MPCRebalancer
from microtransit.sim import simulate
from microtransit.zone import grid_zone

from .conftest import make_demand

T0 = 6 * 3600.0


class RecordingRebalancer:
    """The paper's MPC, remembering what it was given each epoch."""

    def __init__(self) -> None:
        self.inner = MPCRebalancer()
        self.calls: list[tuple[float, dict[int, np.ndarray], np.ndarray]] = []

    def rebalance(self, *, t_now, idle_stops, moving, parked, t_request, pickup_idle):
        self.calls.append((t_now, {v.vid: np.array(v.times_to_idle) for v in moving},
                           np.array(parked)))
        return self.inner.rebalance(t_now=t_now, idle_stops=idle_stops, moving=moving,
                                    parked=parked, t_request=t_request,
                                    pickup_idle=pickup_idle)


@pytest.fixture(scope="module")
def street():
    """Nine stops in a row, 40 s apart; idle stops at both ends."""
    return grid_zone(1, 9, idle_stops=(0, 8))


def test_a_human_driver_on_its_way_to_an_idle_stop_is_in_v_idle_hat(street, check_sound):
    # SFL II: one shuttle (starting at idle stop 0) takes a rider 8 -> 4, then heads for
    # idle stop 8, where the recent demand is.
    rec = RecordingRebalancer()
    demand = make_demand([(8, 4, T0)])
    res = simulate(street, demand, Scenario(zone="grid", fleet=1, sfl="II"), rebalancer=rec)
    reloc = res.legs[res.legs.kind == "relocate"]
    assert list(reloc.from_stop) == ["s4"]
    assert list(reloc.to_stop) == ["s8"]
    t_dep, t_arr = float(reloc.iloc[0].t_depart), float(reloc.iloc[0].t_arrive)
    times = street.time_s
    # every epoch while it drives to stop 8, it is among the moving idle vehicles, never
    # counted as parked there, and its times to the idle stops run through stop 8
    on_the_way = [(t, m, p) for t, m, p in rec.calls if t_dep < t + 30.0 < t_arr]
    assert len(on_the_way) >= 3
    for t_now, moving, parked in on_the_way:
        assert list(moving) == [0]
        assert parked.tolist() == [0, 0]
        left = t_arr - (t_now + 30.0)  # the decision applies at t_{tau+1}
        np.testing.assert_allclose(moving[0], [left + times[8, 0], left + times[8, 8]])
    check_sound(street, demand, res)


def _relocation(res):
    leg = res.legs[res.legs.kind == "relocate"].iloc[0]
    return float(leg.t_depart), float(leg.t_arrive)


def test_an_unoccupied_driver_on_the_road_responds_to_a_trip_after_a_delay(street, check_sound):
    # SFL I, every response 200 s. The rider 8 -> 4 is served, then the shuttle heads back
    # to idle stop 8 (160 s); a request at stop 8 arrives just after it sets off.
    sc = Scenario(zone="grid", fleet=1, sfl="I")
    delays = np.array([200.0])
    alone = simulate(street, make_demand([(8, 4, T0)]), sc, response_times=delays)
    a, b = _relocation(alone)
    rows = [(8, 4, T0), (8, 2, a + 1.0)]
    res = simulate(street, make_demand(rows), sc, response_times=delays)
    assert _relocation(res)[0] == a
    t_arr = b
    draws = res.responses["t"].to_numpy()
    # the first trip, the relocation, the trip given on the road (and the relocation after)
    assert len(draws) == 4
    told = draws[2]
    assert a < told < t_arr  # told while driving to stop 8
    # it could not act before reaching stop 8, nor before t + d: it boards then
    assert told + 200.0 > t_arr  # (so the delay costs the rider something)
    assert float(res.trips.iloc[1].t_pickup) == pytest.approx(told + 200.0)
    check_sound(street, make_demand(rows), res, response_times=delays)


@pytest.mark.parametrize("dispatcher", ["insertion", "cg"])
def test_equally_good_vehicles_share_the_work(dispatcher):
    # Two shuttles parked at the one idle stop 0; four riders 0 -> 2, far apart in time:
    # each time both shuttles are equally good. Least-used first alternates them; by
    # index, shuttle 0 would take every rider.
    street = grid_zone(1, 9, idle_stops=(0,))
    rows = [(0, 2, T0 + k * 1800.0) for k in range(4)]
    sc = Scenario(zone="grid", fleet=2, sfl="II", dispatcher=dispatcher)
    fair = simulate(street, make_demand(rows), sc)
    assert fair.trips["vehicle_id"].tolist() == [0, 1, 0, 1]
    km = fair.summary["km_per_vehicle"]
    assert km[0] == pytest.approx(km[1])
    by_index = simulate(street, make_demand(rows), sc.replace(
        engine=EngineParams(vehicle_order="index")))
    assert by_index.trips["vehicle_id"].tolist() == [0, 0, 0, 0]


@pytest.mark.parametrize("commit_s", [0.0, 600.0])
def test_a_committed_relocation_target_is_kept(street, commit_s, check_sound):
    # SFL III: after the drop-off at stop 4 the SAV heads for idle stop 8. With
    # rebalance.commit_s, every other idle stop costs 1e6 s more in the relocation model
    # for commit_s after the target was set; without, the model sees plain times.
    from microtransit.config import RebalanceParams
    from microtransit.sim.engine import COMMIT_PENALTY_S

    rec = RecordingRebalancer()
    sc = Scenario(zone="grid", fleet=1, sfl="III", rebalance=RebalanceParams(commit_s=commit_s))
    res = simulate(street, make_demand([(8, 4, T0)]), sc, rebalancer=rec)
    t_dep, t_arr = _relocation(res)
    on_the_way = [(t, m) for t, m, _ in rec.calls if t_dep <= t < t_arr - 30.0 and 0 in m]
    assert on_the_way
    for _, moving in on_the_way:
        to_0, to_8 = moving[0]
        assert to_8 < 1000.0
        assert (to_0 >= COMMIT_PENALTY_S) == (commit_s > 0)
    check_sound(street, make_demand([(8, 4, T0)]), res)


@pytest.mark.parametrize("move_parked", [False, True])
def test_parked_shuttles_move_only_with_move_parked(street, move_parked, check_sound):
    # Three shuttles: 0 and 2 parked at idle stop 0, 1 at idle stop 8. The only demand is
    # at stop 8. The paper moves only V_idle_hat (idle, not at an idle stop), so the parked
    # shuttles stay; with rebalance.move_parked they join it and follow the demand.
    from microtransit.config import RebalanceParams

    rec = RecordingRebalancer()
    sc = Scenario(zone="grid", fleet=3, sfl="II",
                  rebalance=RebalanceParams(move_parked=move_parked))
    res = simulate(street, make_demand([(8, 6, T0)]), sc, rebalancer=rec)
    moved = res.legs[(res.legs.kind == "relocate") & (res.legs.from_stop == "s0")]
    if move_parked:
        assert sorted(moved.vehicle_id) == [0, 2]
        assert set(moved.to_stop) == {"s8"}
        assert any({0, 2} <= set(m) for _, m, _ in rec.calls)  # parked ones were offered
    else:
        assert moved.empty
        assert all(not ({0, 2} & set(m)) for _, m, _ in rec.calls)
    check_sound(street, make_demand([(8, 6, T0)]), res)
