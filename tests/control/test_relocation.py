"""Relocation (paper Models 3 and 4): against brute force and a HiGHS MIP."""

from __future__ import annotations

import itertools

import highspy
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment

from microtransit.control import allocate, relocate
from microtransit.control.relocation import (
    _lexicographic_costs,
    _lexicographically_smallest,
    assignment_cost,
    nearest,
)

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


def fix_and_resolve(rho, lower, upper, current):
    """Step 3 the slow way: fix one row at a time to its lowest stop and re-solve the
    whole assignment, keeping a fix only when the optimal value is unchanged."""
    cost = _lexicographic_costs(np.asarray(rho, dtype=np.float64), current, 1e-3)
    n_v, n_s = cost.shape
    best = _fixed_optimum(cost, lower, upper, [])
    fixed: list[int] = []
    for _ in range(n_v):
        for j in range(n_s):
            if _fixed_optimum(cost, lower, upper, [*fixed, j]) == best:
                fixed.append(j)
                break
    return np.array(fixed)


def _fixed_optimum(cost, lower, upper, fixed):
    """The least total of ``cost`` with rows ``0..len(fixed)-1`` at ``fixed``, or None."""
    n_s = cost.shape[1]
    counts = np.bincount(fixed, minlength=n_s) if fixed else np.zeros(n_s, dtype=np.int64)
    if np.any(counts > upper):
        return None
    lo, up = np.maximum(lower - counts, 0), upper - counts
    rest = cost[len(fixed):]
    if not lo.sum() <= len(rest) <= up.sum():
        return None
    head = int(sum(cost[i, s] for i, s in enumerate(fixed)))
    if len(rest) == 0:
        return head
    slot_stop = np.repeat(np.arange(n_s), up)
    rank = np.arange(len(slot_stop)) - np.repeat(np.cumsum(up) - up, up)
    full = np.zeros((len(slot_stop), len(slot_stop)))
    full[: len(rest)] = rest[:, slot_stop]
    full[len(rest):] = np.where(rank < lo[slot_stop], np.inf, 0.0)
    try:
        rows, cols = linear_sum_assignment(full)
    except ValueError:
        return None
    return head + int(full[rows[: len(rest)], cols[: len(rest)]].sum())


@st.composite
def crowded_instances(draw):
    """Up to 40 vehicles on a few origins (equal rows) and small integer times: many optima."""
    n_v = draw(st.integers(2, 40))
    n_s = draw(st.integers(1, 6))
    n_origins = draw(st.integers(1, 4))
    times = np.array(draw(st.lists(st.integers(0, 3), min_size=n_origins * n_s,
                                   max_size=n_origins * n_s))).reshape(n_origins, n_s)
    origin = np.array(draw(st.lists(st.integers(0, n_origins - 1), min_size=n_v,
                                    max_size=n_v)))
    rho = times[origin].astype(np.float64)
    if draw(st.booleans()):  # Model 4 with the ratio model's ties
        alloc = allocate(draw(st.lists(st.integers(0, 4), min_size=n_s, max_size=n_s)), n_v)
        lower, upper = alloc.base, alloc.upper
    else:  # Model 3 with a given zeta
        zeta = draw(st.lists(st.integers(0, n_s - 1), min_size=n_v, max_size=n_v))
        lower = upper = np.bincount(zeta, minlength=n_s)
    current = np.array(draw(st.lists(st.integers(-1, n_s - 1), min_size=n_v, max_size=n_v)))
    return rho, lower, upper, current


@settings(max_examples=200, deadline=None)
@given(crowded_instances())
def test_lexicographic_step_equals_fixing_and_resolving(instance):
    rho, lower, upper, current = instance
    assign = relocate(rho, lower, upper, current=current)
    np.testing.assert_array_equal(assign, fix_and_resolve(rho, lower, upper, current))


@settings(max_examples=200, deadline=None)
@given(integer_instances())
def test_lexicographic_step_from_every_optimum(instance):
    """Step 3 reaches the smallest optimum from whichever optimum the assignment gave."""
    rho, lower, upper, current = instance
    cost = _lexicographic_costs(rho, current, 1e-3)
    n_v, n_s = rho.shape
    feasible = [a for a in itertools.product(range(n_s), repeat=n_v)
                if np.all((c := np.bincount(a, minlength=n_s)) >= lower) and np.all(c <= upper)]
    total = {a: int(cost[np.arange(n_v), a].sum()) for a in feasible}
    optima = sorted(a for a in feasible if total[a] == min(total.values()))
    for start in optima:
        got = _lexicographically_smallest(cost, np.array(start), lower, upper)
        assert tuple(got.tolist()) == optima[0]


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
        # one vehicle (its own path, docs in relocation._few_vehicles): the same refusals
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


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_two_vehicles_at_the_millisecond_resolution(data):
    # the two-vehicle path (relocation._few_vehicles) against enumeration over the general
    # rule's integer costs (_lexicographic_costs): rounding, current targets, bounds
    n_s = data.draw(st.integers(1, 5))
    values = [0.0, 0.0005, 0.0015, 0.0025, 12.3456, 12.3465, 900.0, 900.0004]
    rho = np.array([data.draw(st.lists(st.sampled_from(values), min_size=n_s, max_size=n_s))
                    for _ in range(2)])
    upper = np.array(data.draw(st.lists(st.integers(0, 2), min_size=n_s, max_size=n_s)))
    while upper.sum() < 2:
        upper[data.draw(st.integers(0, n_s - 1))] += 1
    lower = np.minimum(upper, data.draw(st.lists(st.integers(0, 1), min_size=n_s,
                                                 max_size=n_s)))
    while lower.sum() > 2:
        lower[np.flatnonzero(lower)[0]] -= 1
    current = data.draw(st.one_of(st.none(), st.lists(st.integers(-1, n_s - 1), min_size=2,
                                                       max_size=2).map(np.array)))
    cost = _lexicographic_costs(rho, current, 1e-3)
    feasible = [a for a in itertools.product(range(n_s), repeat=2)
                if np.all((c := np.bincount(a, minlength=n_s)) >= lower) and np.all(c <= upper)]
    want = min(feasible, key=lambda a: (int(cost[0, a[0]] + cost[1, a[1]]), a))
    assert relocate(rho, lower, upper, current=current).tolist() == list(want)
