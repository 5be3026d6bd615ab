"""MPCRebalancer: the epoch decision composed from demand, ratio model and relocation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from microtransit.config import RebalanceParams
from microtransit.control import (
    IdleVehicle,
    MPCRebalancer,
    Rebalancer,
    allocate,
    relocate,
)
from microtransit.control.ratio import recent_demand
from microtransit.control.rebalancer import ALLOCATIONS

from .helpers import bad_argument

IDLE = np.array([10, 20, 30])  # zone stop indices of the idle stops
T_NOW = 8 * 3600.0


def call(rebalancer, moving, *, parked=(0, 0, 0), t_request=(), pickup_idle=()):
    return rebalancer.rebalance(
        t_now=T_NOW, idle_stops=IDLE, moving=moving, parked=np.array(parked),
        t_request=np.array(t_request, dtype=np.float64),
        pickup_idle=np.array(pickup_idle, dtype=np.int64),
    )


def test_meets_the_rebalancer_contract():
    # the Rebalancer contract, checked on what rebalance() returns: one target for exactly
    # the given moving vehicles (ids not 0..n-1 and not sorted), each an idle stop
    reb: Rebalancer = MPCRebalancer()
    assert MPCRebalancer().params == RebalanceParams()
    moving = [IdleVehicle(8, np.array([900.0, 600.0, 60.0])),
              IdleVehicle(3, np.array([45.0, 300.0, 700.0]), target=30),
              IdleVehicle(5, np.array([400.0, 20.0, 500.0]), target=99)]  # 99: not idle
    targets = call(reb, moving, parked=[1, 0, 2])
    assert set(targets) == {8, 3, 5}
    assert all(isinstance(s, int) for s in targets.values())
    assert set(targets.values()) <= set(IDLE.tolist())
    # no demand in the window: each vehicle to its nearest idle stop (3 leaves target 30)
    assert targets == {8: 30, 3: 10, 5: 20}
    # a subset of the vehicles gets targets for that subset only
    assert call(reb, moving[1:], parked=[1, 0, 2]) == {3: 10, 5: 20}


def test_vehicles_follow_recent_demand():
    # demand in the last hour only near stop 30; one old request near 10 is outside L
    moving = [IdleVehicle(1, np.array([60.0, 300.0, 900.0]))]
    targets = call(MPCRebalancer(), moving, t_request=[T_NOW - 100, T_NOW - 4000],
                   pickup_idle=[2, 0])
    assert targets == {1: 30}


def test_no_demand_means_nearest_idle_stop():
    moving = [IdleVehicle(1, np.array([60.0, 30.0, 90.0])),
              IdleVehicle(2, np.array([10.0, 30.0, 90.0]))]
    assert call(MPCRebalancer(), moving) == {1: 20, 2: 10}


def test_unchanged_target_is_kept_among_equal_optima():
    # two vehicles equally far from the two demanded stops: swapping costs the same,
    # so each keeps its current target, whatever the vid order
    t = np.array([300.0, 300.0, 900.0])
    demand = {"t_request": [T_NOW] * 2, "pickup_idle": [0, 1]}
    moving = [IdleVehicle(1, t, target=20), IdleVehicle(2, t, target=10)]
    assert call(MPCRebalancer(), moving, **demand) == {1: 20, 2: 10}
    moving = [IdleVehicle(1, t, target=10), IdleVehicle(2, t, target=20)]
    assert call(MPCRebalancer(), moving, **demand) == {1: 10, 2: 20}


def test_a_target_no_longer_idle_counts_as_none():
    moving = [IdleVehicle(7, np.array([50.0, 40.0, 90.0]), target=99)]
    assert call(MPCRebalancer(), moving) == {7: 20}


def test_disabled_sends_each_vehicle_to_its_nearest_idle_stop():
    off = MPCRebalancer(RebalanceParams(enabled=False))
    moving = [IdleVehicle(1, np.array([60.0, 30.0, 90.0])),
              IdleVehicle(2, np.array([60.0, 30.0, 90.0])),
              IdleVehicle(3, np.array([5.0, 5.0, 90.0]), target=20)]
    # all demand at stop 30 would pull vehicles there if rebalancing were on
    demand = {"t_request": [T_NOW] * 5, "pickup_idle": [2] * 5}
    assert call(off, moving, **demand) == {1: 20, 2: 20, 3: 20}
    assert set(call(MPCRebalancer(), moving, **demand).values()) == {30}


def test_parked_aware_counts_parked_vehicles():
    moving = [IdleVehicle(1, np.array([100.0, 100.0, 100.0]))]
    demand = {"t_request": [T_NOW] * 7, "pickup_idle": [0, 0, 0, 0, 1, 1, 1]}
    paper = MPCRebalancer(RebalanceParams(mode="paper"))
    aware = MPCRebalancer(RebalanceParams(mode="parked-aware"))
    assert call(paper, moving, parked=[2, 0, 0], **demand) == {1: 10}
    assert call(aware, moving, parked=[2, 0, 0], **demand) == {1: 20}


def test_no_moving_vehicles():
    assert call(MPCRebalancer(), []) == {}


def test_decision_details():
    moving = [IdleVehicle(4, np.array([60.0, 30.0, 90.0]), target=20)]
    d = MPCRebalancer().decide(
        t_now=T_NOW, idle_stops=IDLE, moving=moving, parked=np.zeros(3, np.int64),
        t_request=np.array([T_NOW]), pickup_idle=np.array([1]),
    )
    assert d.targets == {4: 20}
    assert d.gamma.tolist() == [0, 1, 0]
    assert d.allocation is not None
    assert d.allocation.base.tolist() == [0, 1, 0]
    assert d.kept == 1
    assert d.travel_s == 30.0


@pytest.mark.parametrize(
    "kwargs",
    [
        {"parked": np.zeros(2, np.int64)},
        {"moving": [IdleVehicle(1, np.zeros(2))]},
        {"moving": [IdleVehicle(1, np.zeros(3)), IdleVehicle(1, np.zeros(3))]},
        {"idle_stops": np.zeros(0, np.int64)},
    ],
)

def test_bad_input(kwargs):
    args = {"t_now": T_NOW, "idle_stops": IDLE, "moving": [IdleVehicle(1, np.zeros(3))],
            "parked": np.zeros(3, np.int64), "t_request": np.zeros(0),
            "pickup_idle": np.zeros(0, np.int64)}
    args.update(kwargs)
    with bad_argument():
        MPCRebalancer().rebalance(**args)


@st.composite
def epochs(draw):
    n_s = draw(st.integers(1, 4))
    n_v = draw(st.integers(0, 7))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    idle = np.sort(rng.choice(50, size=n_s, replace=False))
    moving = [
        IdleVehicle(int(vid), rng.integers(0, 5, size=n_s).astype(np.float64) * 60.0,
                    target=None if rng.random() < 0.3 else int(rng.choice(idle)))
        for vid in rng.choice(100, size=n_v, replace=False)
    ]
    n_req = int(rng.integers(0, 15))
    return (idle, moving, rng.integers(0, 3, size=n_s),
            T_NOW - rng.uniform(-600, 5400, size=n_req), rng.integers(0, n_s, size=n_req),
            draw(st.sampled_from(["paper", "parked-aware"])), rng)


@settings(max_examples=150, deadline=None)
@given(epochs())
def test_decision_invariants(epoch):
    idle, moving, parked, t_req, p_idle, mode, rng = epoch
    reb = MPCRebalancer(RebalanceParams(mode=mode))

    def run(vehicles):
        return reb.rebalance(t_now=T_NOW, idle_stops=idle, moving=vehicles, parked=parked,
                             t_request=t_req, pickup_idle=p_idle)

    targets = run(moving)
    assert set(targets) == {v.vid for v in moving}
    assert set(targets.values()) <= set(idle.tolist())
    # the counts are an optimum of the ratio model
    gamma = recent_demand(T_NOW, 3600.0, t_req, p_idle, len(idle))
    alloc = allocate(gamma, len(moving), parked=parked if mode == "parked-aware" else None)
    index = {int(s): i for i, s in enumerate(idle)}
    counts = np.bincount([index[s] for s in targets.values()], minlength=len(idle))
    assert alloc.is_optimal(counts)
    # as fast as the relocation optimum, and no more changes than needed
    vs = sorted(moving, key=lambda v: v.vid)
    rho = np.array([v.times_to_idle for v in vs]).reshape(len(vs), len(idle))
    cur = np.array([index.get(v.target, -1) if v.target is not None else -1 for v in vs],
                   dtype=np.int64)
    best = relocate(rho, alloc.base, alloc.upper, current=cur)
    assert [targets[v.vid] for v in vs] == [int(idle[j]) for j in best]
    # the order of `moving` does not matter
    shuffled = [moving[i] for i in rng.permutation(len(moving))]
    assert run(shuffled) == targets


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.lists(st.integers(0, 3), min_size=3, max_size=3),
                          st.integers(1, 4), st.sampled_from(["paper", "parked-aware"])),
                min_size=1, max_size=12),
       st.lists(st.integers(0, 2), min_size=3, max_size=3))
def test_memoized_ratio_model_decides_as_a_fresh_one(epochs, parked):
    # one rebalancer over a day of epochs whose demand and fleet counts repeat decides,
    # epoch by epoch, exactly what the ratio model and the relocation decide unmemoized
    ALLOCATIONS.clear()  # the process-wide memo: its hits are counted from empty
    memo = {mode: MPCRebalancer(RebalanceParams(mode=mode)) for mode in ("paper", "parked-aware")}
    for demand, n_vehicles, mode in epochs:
        pickup_idle = [s for s, count in enumerate(demand) for _ in range(count)]
        times = [T_NOW - 60.0] * len(pickup_idle)
        moving = [IdleVehicle(v, np.array([100.0 + 37 * v, 200.0 + 11 * v, 150.0]))
                  for v in range(n_vehicles)]
        kwargs = dict(t_now=T_NOW, idle_stops=IDLE, moving=moving, parked=np.array(parked),
                      t_request=np.array(times, dtype=np.float64),
                      pickup_idle=np.array(pickup_idle, dtype=np.int64))
        got = memo[mode].decide(**kwargs)
        gamma = recent_demand(T_NOW, RebalanceParams().window_s, kwargs["t_request"],
                              kwargs["pickup_idle"], 3)
        fresh = allocate(gamma, n_vehicles,
                         parked=np.array(parked) if mode == "parked-aware" else None)
        assert got.allocation is not None
        for name in ("base", "tied", "upper"):
            assert np.array_equal(getattr(got.allocation, name), getattr(fresh, name))
        assert got.allocation.k == fresh.k
        assert got.allocation.objective == fresh.objective
        rho = np.array([v.times_to_idle for v in moving])
        best = relocate(rho, fresh.base, fresh.upper, current=np.full(n_vehicles, -1))
        assert got.targets == {v.vid: int(IDLE[j]) for v, j in zip(moving, best, strict=True)}
    repeats = len(epochs) - len({(tuple(d), k, m, tuple(parked) if m != "paper" else None)
                                 for d, k, m in epochs})
    assert sum(r.memo_hits for r in memo.values()) == repeats
