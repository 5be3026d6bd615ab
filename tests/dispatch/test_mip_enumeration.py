"""The final MIP answered by enumeration: the same answer as HiGHS, and only when it is
the unique optimum by a margin (docs/dispatch.md, "Master problem")."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from microtransit.dispatch import HighsSolver
from microtransit.dispatch.master import unique_partition


def brute_force(masks, costs, n_rows):
    """Every exact cover of the rows, cheapest first."""
    full = (1 << n_rows) - 1
    covers = []
    for k in range(1, len(masks) + 1):
        for cols in itertools.combinations(range(len(masks)), k):
            union = 0
            ok = True
            for j in cols:
                if union & masks[j]:
                    ok = False
                    break
                union |= masks[j]
            if ok and union == full:
                covers.append((sum(costs[j] for j in cols), list(cols)))
    return sorted(covers)


def random_master(rng, n_req, n_veh, n_routes):
    """A master of the RTDARS form: x_n per request, then routes (a vehicle and a few
    requests); every vehicle has its "keep the plan" route covering no request."""
    masks = [1 << n for n in range(n_req)]
    costs = [float(rng.uniform(300, 900)) for _ in range(n_req)]
    for v in range(n_veh):
        masks.append(1 << (n_req + v))
        costs.append(float(rng.uniform(0, 50)))
    for _ in range(n_routes):
        v = int(rng.integers(n_veh))
        reqs = rng.choice(n_req, size=int(rng.integers(1, min(3, n_req) + 1)), replace=False)
        masks.append((1 << (n_req + v)) | sum(1 << int(n) for n in reqs))
        costs.append(float(rng.uniform(50, 700)))
    return masks, costs, n_req + n_veh


def no_margin(z):
    return 1e-9


@pytest.mark.parametrize("seed", range(40))
def test_enumeration_is_brute_force(seed):
    rng = np.random.default_rng(seed)
    masks, costs, n_rows = random_master(rng, int(rng.integers(1, 5)), int(rng.integers(1, 4)),
                                         int(rng.integers(0, 9)))
    covers = brute_force(masks, costs, n_rows)
    got = unique_partition(masks, costs, n_rows, 10_000, no_margin)
    unique = len(covers) == 1 or covers[1][0] > covers[0][0] + 1e-9
    assert got == (sorted(covers[0][1]) if unique else None)


def test_a_tie_within_the_margin_is_left_to_the_solver():
    # rows: request 0, vehicle a; a serves 0 at 100 or 100.5, or keeps its plan (0) and
    # leaves 0 unserved (101)
    masks, costs = [0b01, 0b10, 0b11, 0b11], [101.0, 0.0, 100.0, 100.5]
    assert unique_partition(masks, costs, 2, 100, lambda z: 0.1) == [2]
    assert unique_partition(masks, costs, 2, 100, lambda z: 1.0) is None
    assert unique_partition(masks, [101.0, 0.0, 100.0, 100.0], 2, 100, no_margin) is None


def test_node_limit_and_unfit_models_are_left_to_the_solver():
    masks, costs = [0b01, 0b10, 0b11], [101.0, 0.0, 100.0]
    assert unique_partition(masks, costs, 2, 1, no_margin) is None  # the limit
    assert unique_partition(masks, [101.0, -1.0, 100.0], 2, 100, no_margin) is None
    assert unique_partition([0b01], [1.0], 2, 100, no_margin) is None  # row 1: no column


def _solve(solver, masks, costs, n_rows):
    solver.add_rows([1.0] * n_rows, [1.0] * n_rows)
    starts, index = [], []
    for m in masks:
        starts.append(len(index))
        index += [r for r in range(n_rows) if m >> r & 1]
    solver.add_columns(costs, starts, index, [1.0] * len(index))
    return solver.solve_mip(5.0, None)


@pytest.mark.parametrize("seed", range(30))
def test_highs_solver_enumerates_exactly_what_highs_finds(seed):
    rng = np.random.default_rng(100 + seed)
    masks, costs, n_rows = random_master(rng, int(rng.integers(1, 6)), int(rng.integers(1, 5)),
                                         int(rng.integers(0, 14)))
    fast, plain = HighsSolver(), HighsSolver(enumeration_nodes=0)
    a, b = _solve(fast, masks, costs, n_rows), _solve(plain, masks, costs, n_rows)
    assert plain.enumerated == 0
    covers = brute_force(masks, costs, n_rows)
    clear = len(covers) == 1 or covers[1][0] > covers[0][0] + 10 * (1e-6 + 1e-6 * covers[0][0])
    assert fast.enumerated == int(clear)
    assert a.status == b.status == "optimal"
    assert [round(x) for x in a.col_value] == [round(x) for x in b.col_value]
    assert a.objective == pytest.approx(b.objective, abs=1e-6)


def test_a_model_that_is_not_a_partitioning_goes_to_highs():
    s = HighsSolver()
    s.add_rows([0.0], [1.0])  # an inequality row
    s.add_columns([-1.0], [0], [0], [1.0])
    out = s.solve_mip(5.0, None)
    assert s.enumerated == 0
    assert out.status == "optimal"
    assert out.objective == pytest.approx(-1.0)


def test_highs_solver_leaves_a_tie_to_highs():
    # vehicle a serves request 0 by either of two routes of the same cost
    s = HighsSolver()
    out = _solve(s, [0b01, 0b10, 0b11, 0b11], [500.0, 0.0, 100.0, 100.0], 2)
    assert s.enumerated == 0
    assert out.status == "optimal"
    assert out.objective == pytest.approx(100.0)


def test_a_large_master_goes_to_highs():
    # more rows than ENUMERATION_ROWS: no masks kept, HiGHS solves it (the same answer)
    from microtransit.dispatch.master import ENUMERATION_ROWS

    n = ENUMERATION_ROWS + 1
    s = HighsSolver()
    out = _solve(s, [1 << r for r in range(n)], [1.0 + r for r in range(n)], n)
    assert s.enumerated == 0
    assert out.status == "optimal"
    assert out.objective == pytest.approx(sum(1.0 + r for r in range(n)))
