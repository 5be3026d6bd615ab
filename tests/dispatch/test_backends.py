"""Every installed solver backend gives brute force's optimum and LP-optimal duals."""

from __future__ import annotations

import functools
import sys

import pytest

from microtransit.dispatch import ColumnGenerationDispatcher, HighsSolver
from microtransit.dispatch.ortools_backend import SOLVERS, OrToolsSolver, solver_factory
from microtransit.errors import InputError, SolverError

from .bruteforce import all_routes, optimum
from .helpers import assert_no_negative_reduced_cost, dispatch_once
from .test_cg import CASES, T3, check_plans, exhaustive, generous, random_case


@functools.cache
def brute_force(seed: int, n_pending: int, busy: bool):
    """Every vehicle's feasible routes and the optimum, computed once per case."""
    params, req, vehicles, pending, t_epoch = random_case(seed, n_pending, busy=busy)
    params = generous(params, n_pending)
    routes = [all_routes(v, pending, req, T3, params) for v in vehicles]
    return routes, optimum(vehicles, pending, req, T3, params, t_epoch, routes)




@pytest.mark.parametrize(("seed", "n_pending", "busy"), CASES[::2])
def test_backend_reaches_brute_force_optimum(factory, seed, n_pending, busy):
    params, req, vehicles, pending, t_epoch = random_case(seed, n_pending, busy=busy)
    params = generous(params, n_pending)
    d = ColumnGenerationDispatcher(exhaustive(params), solver_factory=factory)
    res = dispatch_once(
        d, t_epoch=t_epoch, vehicles=vehicles, pending=pending, requests=req, times=T3)
    assert res.stats.status == "optimal", res.stats.fallback_reason
    check_plans(res, vehicles, pending, req, params)
    routes, best = brute_force(seed, n_pending, busy)
    assert res.stats.objective == pytest.approx(best, abs=1e-6)
    # the final duals price every feasible route of every vehicle non-negatively
    assert_no_negative_reduced_cost(d, vehicles, routes)


def small_master(solver):
    """Rows: request 0, vehicles a and b. Columns: x_0 (500), a idle (0), a serves 0
    (100), b idle (0), b serves 0 (50)."""
    solver.add_rows([1.0] * 3, [1.0] * 3)
    solver.add_columns([500.0], [0], [0], [1.0])
    solver.add_columns([0.0, 100.0, 0.0, 50.0], [0, 1, 3, 4], [1, 0, 1, 2, 0, 2], [1.0] * 6)
    return solver


def test_lp_and_mip_outcomes_by_hand(factory):
    s = small_master(factory())
    lp = s.solve_lp(5.0)
    assert lp.ok
    assert lp.objective == pytest.approx(50.0)
    assert lp.col_value == pytest.approx([0.0, 1.0, 0.0, 0.0, 1.0])
    # the duals may be degenerate; they must make every reduced cost c - A^T y >= 0 and
    # give the objective (strong duality: every row is "= 1")
    pi, mu_a, mu_b = lp.row_dual
    assert sum(lp.row_dual) == pytest.approx(50.0)
    for c, rc in [(500.0, 500.0 - pi), (0.0, -mu_a), (100.0, 100.0 - pi - mu_a),
                  (0.0, -mu_b), (50.0, 50.0 - pi - mu_b)]:
        assert rc >= -1e-9, c
    mip = s.solve_mip(5.0, [1.0, 1.0, 0.0, 1.0, 0.0])  # start: leave request 0 unserved
    assert mip.status == "optimal"
    assert mip.objective == pytest.approx(50.0)
    assert mip.col_value == pytest.approx([0.0, 1.0, 0.0, 0.0, 1.0])


def test_columns_added_after_a_solve_are_used(factory):
    s = factory()
    s.add_rows([1.0, 1.0], [1.0, 1.0])
    s.add_columns([500.0, 0.0], [0, 1], [0, 1], [1.0, 1.0])
    assert s.solve_lp(5.0).objective == pytest.approx(500.0)
    s.add_columns([70.0], [0], [0, 1], [1.0, 1.0])
    lp = s.solve_lp(5.0)
    assert lp.objective == pytest.approx(70.0)
    assert lp.row_dual[0] + lp.row_dual[1] == pytest.approx(70.0)
    assert s.solve_mip(5.0, None).col_value == pytest.approx([0.0, 0.0, 1.0])


def test_infeasible_model_is_reported_not_raised(factory):
    s = factory()
    s.add_rows([1.0, 1.0], [1.0, 1.0])
    s.add_columns([1.0], [0], [0, 1], [1.0, 2.0])  # row 1 would need y = 1/2
    assert not s.solve_lp(5.0).ok
    out = s.solve_mip(5.0, None)
    assert out.status == "failed"
    assert out.col_value is None


def test_registry():
    assert set(SOLVERS) == {"highs", "ortools"}
    assert solver_factory("highs") is HighsSolver
    assert solver_factory(" HiGHS ") is HighsSolver
    with pytest.raises(InputError, match="unknown solver 'gurobi'"):
        solver_factory("gurobi")


def test_registry_without_ortools(monkeypatch):
    # a None entry in sys.modules makes the import fail as if OR-Tools were not installed
    monkeypatch.setitem(sys.modules, "ortools.linear_solver.pywraplp", None)
    monkeypatch.setitem(sys.modules, "ortools.linear_solver", None)
    with pytest.raises(InputError, match=r"pip install 'microtransit\[ortools\]'"):
        solver_factory("ortools")
    with pytest.raises(SolverError, match="not installed"):
        OrToolsSolver()


def test_registry_with_ortools():
    pytest.importorskip("ortools.linear_solver.pywraplp")
    assert solver_factory("ortools") is OrToolsSolver
    with pytest.raises(SolverError, match="SCIP or CBC"):
        OrToolsSolver(mip_solver="GUROBI")


def test_bad_start_is_ignored(factory):
    s = small_master(factory())
    s.solve_lp(5.0)
    # serves request 0 twice: violates row 0, so it cannot be the incumbent
    mip = s.solve_mip(5.0, [0.0, 0.0, 1.0, 0.0, 1.0])
    assert mip.status == "optimal"
    assert mip.objective == pytest.approx(50.0)


def test_backend_is_deterministic(factory):
    params, req, vehicles, pending, t_epoch = random_case(3, 5, busy=True)
    runs = []
    for order in (pending, pending[::-1]):
        d = ColumnGenerationDispatcher(params, solver_factory=factory)
        res = dispatch_once(
            d, t_epoch=t_epoch, vehicles=vehicles, pending=order, requests=req, times=T3)
        runs.append((res.plans, res.assigned, res.stats.objective, res.stats.columns,
                     res.stats.cg_iterations, res.stats.lp_iterations, d.last_duals))
    assert runs[0] == runs[1]
