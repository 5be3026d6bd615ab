"""Relocation (paper Models 3 and 4): against brute force and a HiGHS MIP."""

from __future__ import annotations

import itertools

import highspy
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from microtransit.control import allocate, relocate
from microtransit.control.relocation import assignment_cost, nearest

from .helpers import bad_argument


def brute_force(rho, lower, upper, current):
    """The lexicographic optimum (time, changed targets, assignment) by enumeration."""
    n_v, n_s = rho.shape
    best = None
    for assign in itertools.product(range(n_s), repeat=n_v):
        counts = np.bincount(assign, minlength=n_s)
        if np.any(counts < lower) or np.any(counts > upper):
            continue
        key = (
            sum(rho[v, s] for v, s in enumerate(assign)),
            sum(s != current[v] for v, s in enumerate(assign)),
            assign,
        )
        if best is None or key < best:
            best = key
    assert best is not None
    return best


def highs_model(rho, lower, upper):
    """Model 4 (Model 3 when lower == upper) as a MIP solved by HiGHS; its optimal value."""
    n_v, n_s = rho.shape
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    w = {(v, s): h.addBinary(obj=float(rho[v, s])) for v in range(n_v) for s in range(n_s)}
    for v in range(n_v):
        h.addConstr(sum(w[v, s] for s in range(n_s)) == 1)
    for s in range(n_s):
        total = sum(w[v, s] for v in range(n_v))
        h.addConstr(total >= int(lower[s]))
        h.addConstr(total <= int(upper[s]))
    h.setMinimize()
    h.run()
    assert h.getModelStatus() == highspy.HighsModelStatus.kOptimal
    return h.getInfo().objective_function_value


@st.composite
def integer_instances(draw):
    """Small integer travel times (many equal-cost optima) with bounds from Model 2."""
    n_v = draw(st.integers(1, 5))
    n_s = draw(st.integers(1, 4))
    rho = np.array(draw(st.lists(st.integers(0, 3), min_size=n_v * n_s, max_size=n_v * n_s)),
                   dtype=np.float64).reshape(n_v, n_s)
    gamma = draw(st.lists(st.integers(0, 4), min_size=n_s, max_size=n_s))
    alloc = allocate(gamma, n_v)
    current = np.array(draw(st.lists(st.integers(-1, n_s - 1), min_size=n_v, max_size=n_v)))
    return rho, alloc.base, alloc.upper, current


@settings(max_examples=300, deadline=None)
@given(integer_instances())
def test_tie_breaking_relocation_equals_brute_force(instance):
    rho, lower, upper, current = instance
    assign = relocate(rho, lower, upper, current=current)
    cost, changed, lexmin = brute_force(rho, lower, upper, current)
    assert assignment_cost(rho, assign) == cost
    assert int(np.sum(assign != current)) == changed
    assert tuple(assign.tolist()) == lexmin  # the documented deterministic rule, exactly


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_assignment_equals_highs_mip(seed):
    rng = np.random.default_rng(seed)
    n_v, n_s = int(rng.integers(1, 8)), int(rng.integers(1, 5))
    rho = rng.uniform(0.0, 900.0, size=(n_v, n_s))
    if rng.random() < 0.5:  # Model 4 with the ratio model's ties
        alloc = allocate(rng.integers(0, 4, size=n_s), n_v)
        lower, upper = alloc.base, alloc.upper
    else:  # Model 3 with a given zeta
        lower = upper = np.bincount(rng.integers(0, n_s, size=n_v), minlength=n_s)
    assign = relocate(rho, lower, upper)
    counts = np.bincount(assign, minlength=n_s)
    assert np.all(counts >= lower)
    assert np.all(counts <= upper)
    # equal up to the 1 ms comparison resolution per vehicle
    assert assignment_cost(rho, assign) == pytest.approx(highs_model(rho, lower, upper),
                                                         abs=1e-3 * n_v)


def test_paper_appendix_example():
    # s_a, s_b tied with two vehicles each, one tied unit; three vehicles near s_a,
    # none near s_b, two far from both: the majority goes to s_a
    alloc = allocate([6, 6], 5)
    rho = np.array([[60.0, 600.0], [70.0, 610.0], [65.0, 620.0], [1200.0, 1200.0],
                    [1300.0, 1300.0]])
    assign = relocate(rho, alloc.base, alloc.upper)
    assert np.bincount(assign, minlength=2).tolist() == [3, 2]
    assert assign.tolist() == [0, 0, 0, 1, 1]
    # breaking the tie early, in s_b's favour, costs more
    worse = relocate(rho, np.array([2, 3]), np.array([2, 3]))
    assert assignment_cost(rho, worse) > assignment_cost(rho, assign)


def test_zero_gain_sends_each_vehicle_to_its_nearest_stop():
    alloc = allocate([0, 0, 0], 4)
    rho = np.array([[5.0, 1.0, 9.0], [2.0, 8.0, 3.0], [7.0, 6.0, 4.0], [1.0, 1.5, 2.0]])
    assert relocate(rho, alloc.base, alloc.upper).tolist() == [1, 0, 2, 0]


def test_equal_cost_keeps_current_targets():
    rho = np.array([[100.0, 100.0], [100.0, 100.0]])
    one_each = np.array([1, 1])
    assert relocate(rho, one_each, one_each, current=np.array([1, 0])).tolist() == [1, 0]
    assert relocate(rho, one_each, one_each).tolist() == [0, 1]  # no targets: lexicographic
    # differences below the 1 ms resolution count as equal; above it they do not
    rho = np.array([[100.0, 100.0002], [100.0, 100.0]])
    assert relocate(rho, one_each, one_each, current=np.array([1, 0])).tolist() == [1, 0]
    rho = np.array([[100.0, 100.01], [100.0, 100.0]])
    assert relocate(rho, one_each, one_each, current=np.array([1, 0])).tolist() == [0, 1]


def test_nearest():
    rho = np.array([[3.0, 1.0, 1.0], [2.0, 2.0, 5.0]])
    assert nearest(rho).tolist() == [1, 0]
    assert nearest(rho, current=np.array([2, 1])).tolist() == [2, 1]


def test_no_vehicles():
    assert relocate(np.zeros((0, 3)), np.zeros(3, np.int64), np.zeros(3, np.int64)).size == 0


@pytest.mark.parametrize(
    ("rho", "lower", "upper", "current"),
    [
        (np.ones((2, 2)), [2, 1], [2, 1], None),  # more slots required than vehicles
        (np.ones((3, 2)), [0, 0], [1, 1], None),  # too few slots
        (np.ones((2, 2)), [1, 1], [0, 1], None),  # upper < lower
        (np.array([[1.0, np.inf], [1.0, 1.0]]), [1, 1], [1, 1], None),
        (np.array([[1.0, -1.0], [1.0, 1.0]]), [1, 1], [1, 1], None),
        (np.ones((2, 2)), [1, 1], [1, 1], [0, 2]),  # current outside the idle stops
        (np.ones(2), [1, 1], [1, 1], None),
        # one vehicle (its own path, docs in relocation._one_vehicle): the same refusals
        (np.array([[1.0, np.nan]]), [0, 0], [1, 1], None),
        (np.array([[1.0, -0.5]]), [0, 0], [1, 1], None),
        (np.array([[1.0, 2.0]]), [0, 0], [1, 1], [2]),
        (np.array([[1.0, 2.0]]), [0, 0], [1, 1], [-2]),
        (np.array([[1.0, 2.0]]), [0, 0], [1, 1], [0, 1]),
        (np.array([[1e13, 2.0]]), [0, 0], [1, 1], None),  # beyond exact comparison
        (np.array([[1.0, 2.0]]), [1, 1], [1, 1], None),  # two stops to fill, one vehicle
    ],
)

def test_bad_input(rho, lower, upper, current):
    with bad_argument():
        relocate(rho, np.array(lower), np.array(upper),
                 current=None if current is None else np.array(current))


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_one_vehicle_equals_brute_force(data):
    # the one-vehicle shortcut, under any feasible bounds (a stop it must fill, stops with
    # no room) and many equal times
    n_s = data.draw(st.integers(1, 5))
    rho = np.array([data.draw(st.lists(st.integers(0, 2), min_size=n_s, max_size=n_s))],
                   dtype=np.float64)
    upper = np.array(data.draw(st.lists(st.integers(0, 2), min_size=n_s, max_size=n_s)))
    if upper.sum() == 0:
        upper[data.draw(st.integers(0, n_s - 1))] = 1
    lower = np.zeros(n_s, dtype=np.int64)
    if data.draw(st.booleans()):
        must = data.draw(st.sampled_from(np.flatnonzero(upper > 0).tolist()))
        lower[must] = 1
    current = np.array([data.draw(st.integers(-1, n_s - 1))])
    assign = relocate(rho, lower, upper, current=current)
    assert tuple(assign.tolist()) == brute_force(rho, lower, upper, current)[2]


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_one_vehicle_at_the_millisecond_resolution(data):
    # float times compared after rounding to 1 ms (half to even, as np.rint), ties at that
    # resolution kept by the current target, then the lowest index: the general rule's
    # costs (_lexicographic_costs) and the one-vehicle answer computed from them in numpy
    from microtransit.control.relocation import _lexicographic_costs

    n_s = data.draw(st.integers(1, 6))
    base = data.draw(st.lists(st.sampled_from([0.0, 0.0005, 0.0015, 0.0025, 12.3456,
                                               12.3465, 900.0, 900.0004]),
                              min_size=n_s, max_size=n_s))
    rho = np.array([base], dtype=np.float64)
    upper = np.array(data.draw(st.lists(st.integers(0, 2), min_size=n_s, max_size=n_s)))
    if upper.sum() == 0:
        upper[data.draw(st.integers(0, n_s - 1))] = 1
    lower = np.zeros(n_s, dtype=np.int64)
    if data.draw(st.booleans()):
        lower[data.draw(st.sampled_from(np.flatnonzero(upper > 0).tolist()))] = 1
    current = data.draw(st.one_of(st.none(), st.integers(-1, n_s - 1).map(lambda c: np.array([c]))))
    cost = _lexicographic_costs(rho, current, 1e-3)[0]
    forced = np.flatnonzero(lower > 0)
    room = np.flatnonzero(upper > 0)
    want = int(forced[0]) if len(forced) else int(room[np.argmin(cost[room])])
    got = relocate(rho, lower, upper, current=current)
    assert got.dtype == np.int64
    assert got.tolist() == [want]
