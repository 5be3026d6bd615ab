"""Ratio model (paper Model 2) and recent demand: exact, against brute force."""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from microtransit.control import allocate
from microtransit.control.ratio import marginal_gain, ratio_objective, recent_demand

from .helpers import bad_argument


def compositions(total: int, parts: int):
    """Every vector of ``parts`` non-negative integers summing to ``total``."""
    for cuts in itertools.combinations(range(total + parts - 1), parts - 1):
        bounds = (-1, *cuts, total + parts - 1)
        yield tuple(bounds[i + 1] - bounds[i] - 1 for i in range(parts))


def brute_force(gamma, K, parked):
    """Optimal value and the set of all optimal allocations, by enumeration."""
    values = {z: ratio_objective(gamma, z, parked=parked) for z in compositions(K, len(gamma))}
    best = min(values.values())
    return best, {z for z, v in values.items() if v == best}


def test_compositions_helper():
    assert sorted(compositions(2, 2)) == [(0, 2), (1, 1), (2, 0)]
    assert len(list(compositions(7, 4))) == 120  # C(10, 3)


instances = st.integers(1, 4).flatmap(
    lambda n: st.tuples(
        # values from {0, 2, 4} make equal gains (ties) and the zero-gain case frequent
        st.lists(st.integers(0, 6), min_size=n, max_size=n)
        | st.lists(st.sampled_from([0, 2, 4]), min_size=n, max_size=n),
        st.integers(0, 7),
        st.none() | st.lists(st.integers(0, 3), min_size=n, max_size=n),
    )
)


@settings(max_examples=400, deadline=None)
@given(instances)
def test_greedy_equals_brute_force(instance):
    gamma, K, parked = instance
    alloc = allocate(gamma, K, parked=parked)
    best, optima = brute_force(gamma, K, parked)
    assert alloc.objective == best
    assert alloc.units == K
    # the allocation describes exactly the set of optima, no more and no less
    described = {z for z in compositions(K, len(gamma)) if alloc.is_optimal(z)}
    assert described == optima
    # tie structure: X empty iff the optimum is unique; zeta or zeta+1 when gamma > 0
    assert (len(alloc.tied) > 0) == (len(optima) > 1)
    assert np.all(alloc.upper[np.setdiff1d(np.arange(len(gamma)), alloc.tied)]
                  == alloc.base[np.setdiff1d(np.arange(len(gamma)), alloc.tied)])
    for s in alloc.tied:
        expected = alloc.k if gamma[s] == 0 else 1
        assert alloc.upper[s] - alloc.base[s] == expected
    if len(alloc.tied):
        assert alloc.k > 0
        if any(gamma[s] > 0 for s in alloc.tied):
            assert alloc.k < len(alloc.tied)
            assert all(gamma[s] > 0 for s in alloc.tied)  # zero-gain never ties with gain > 0


def test_marginal_gains_paper_mode():
    # 4 / 0.5 - 4 / 1 = 4; 4 / 1 - 4 / 2 = 2; 4 / 2 - 4 / 3 = 2/3
    assert [marginal_gain(4, z) for z in range(3)] == [4, 2, Fraction(2, 3)]
    assert marginal_gain(0, 5) == 0
    # parked-aware: one parked vehicle means the first unit is the stop's second
    assert marginal_gain(4, 0, parked=1) == 2


def test_hand_checked_allocation():
    # gains: s0 = 3, 3/2, 1/2, ...; s1 = 1, 1/2, ...; the 4th unit ties at 1/2
    alloc = allocate([3, 1, 0], 4)
    assert alloc.base.tolist() == [2, 1, 0]
    assert alloc.tied.tolist() == [0, 1]
    assert alloc.k == 1
    assert alloc.upper.tolist() == [3, 2, 0]
    assert alloc.objective == 2  # 3/3 + 1/1 = 3/2 + 1/2


def test_appendix_tie_two_each():
    # s_a and s_b equal demand, five units: two each and one tied unit
    alloc = allocate([6, 6], 5)
    assert alloc.base.tolist() == [2, 2]
    assert alloc.tied.tolist() == [0, 1]
    assert alloc.k == 1


def test_no_recent_demand_is_the_zero_gain_case():
    alloc = allocate([0, 0, 0], 3)
    assert alloc.base.tolist() == [0, 0, 0]
    assert alloc.tied.tolist() == [0, 1, 2]
    assert alloc.k == 3
    assert alloc.upper.tolist() == [3, 3, 3]  # any number of the tied units
    assert alloc.objective == 0


def test_unique_optimum_has_no_tie():
    alloc = allocate([5, 1], 1)
    assert alloc.base.tolist() == [1, 0]
    assert alloc.tied.size == 0
    assert alloc.k == 0
    assert alloc.upper.tolist() == [1, 0]


def test_parked_aware_differs_from_paper():
    # two vehicles already parked at s0: parked-aware sends the unit to s1
    assert allocate([4, 3], 1).base.tolist() == [1, 0]
    assert allocate([4, 3], 1, parked=[2, 0]).base.tolist() == [0, 1]


def test_zero_units():
    alloc = allocate([2, 1], 0)
    assert alloc.base.tolist() == [0, 0]
    assert alloc.tied.size == 0
    assert alloc.objective == 6  # (2 + 1) / 0.5


@pytest.mark.parametrize(
    ("gamma", "K", "parked"),
    [([-1, 2], 1, None), ([1.5, 2], 1, None), ([1, 2], -1, None), ([1, 2], 1, [0]), ([], 1, None)],
)

def test_bad_input(gamma, K, parked):
    with bad_argument():
        allocate(gamma, K, parked=parked)


def test_recent_demand_window_edges_inclusive():
    t_now, L = 10_000.0, 3600.0
    t = np.array([t_now - L - 0.001, t_now - L, t_now - 1800, t_now, t_now + 0.001, 0.0])
    idle = np.array([0, 1, 1, 2, 2, 0])
    gamma = recent_demand(t_now, L, t, idle, 4)
    assert gamma.tolist() == [0, 2, 1, 0]
    assert gamma.dtype == np.int64


def test_recent_demand_empty_and_errors():
    assert recent_demand(0.0, 60.0, np.zeros(0), np.zeros(0, np.int64), 3).tolist() == [0, 0, 0]
    with bad_argument():
        recent_demand(0.0, 60.0, np.zeros(1), np.array([3]), 3)
    with bad_argument():
        recent_demand(0.0, 60.0, np.zeros(2), np.array([0]), 3)
    with bad_argument():
        recent_demand(0.0, 0.0, np.zeros(1), np.array([0]), 3)
