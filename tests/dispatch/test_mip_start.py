"""The final MIP's reported objective is checked against its solution (highspy 1.16 defect).

With ``setSolution`` and presolve, highspy 1.16 can misprice the MIP start and stop at it,
reporting "Optimal" with an objective the returned solution does not have. The instance
below (seed 47 of the reproduction's random generator: 7 stops, 2 vehicles with one assigned
request each, 4 pending requests, default ``DispatchParams``) is one where that happened:
the dispatcher returned the start (4353.8, "optimal") although 3947.1 is optimal; HiGHS
reported 1622.6 for a solution whose columns cost 4353.8.
"""

from __future__ import annotations

import functools
import logging
import math

import numpy as np
import pytest

from microtransit.config import DispatchParams
from microtransit.dispatch import ColumnGenerationDispatcher, HighsSolver, MIPOutcome
from microtransit.dispatch.master import Column, MasterProblem, objective_mismatch, penalty
from microtransit.dispatch.ortools_backend import OrToolsSolver
from microtransit.dispatch.routes import evaluate_route
from microtransit.dispatch.types import VehicleState, Visit

from .bruteforce import optimum
from .helpers import dispatch_once, make_requests

# ----- the seed-47 instance, as literals -------------------------------------------------

TIMES = np.array([
    [0.0, 66.9, 82.5, 155.6, 231.9, 271.3, 87.2],
    [66.9, 0.0, 38.2, 209.8, 246.5, 325.2, 102.6],
    [82.5, 38.2, 0.0, 236.1, 284.2, 312.4, 78.7],
    [155.6, 209.8, 236.1, 0.0, 158.3, 295.4, 229.5],
    [231.9, 246.5, 284.2, 158.3, 0.0, 448.0, 319.0],
    [271.3, 325.2, 312.4, 295.4, 448.0, 0.0, 236.0],
    [87.2, 102.6, 78.7, 229.5, 319.0, 236.0, 0.0],
])
# (pickup, dropoff, passengers, t_request); 0 and 1 are assigned, 2..5 pending
TRIPS = [
    (4, 5, 2, 29815.774645891932),
    (5, 2, 4, 29737.949694938696),
    (4, 1, 1, 29692.27761252216),
    (5, 0, 1, 29290.251668121207),
    (2, 5, 3, 29699.46474218255),
    (6, 2, 1, 29542.52480725858),
]
T_EPOCH = 30000.0
VEHICLES = [
    VehicleState(0, 6, 30030.0, plan=(Visit(0, True), Visit(0, False))),
    VehicleState(1, 3, 30030.0, plan=(Visit(1, True), Visit(1, False))),
]
PENDING = [2, 3, 4, 5]
OPTIMUM = 3947.1  # brute force, to 0.1

# The final MIP of that run: the penalties g_2..g_5, the 24 generated columns (vehicle,
# cost, pending requests served) and the start the dispatcher gave HiGHS (columns 2 and 3:
# 2731.2 + 1622.6 = 4353.8). Its optimum is columns 14 and 3: 2324.5 + 1622.6 = 3947.1.
PENALTIES = [855.1222109696516, 2164.8829228607296, 841.0394774843627, 1208.6349299706205]
COLUMNS = [
    (0, 533.2253541080681, ()), (1, 587.4503050613057, ()),
    (0, 2731.1581921447796, (2, 4, 5)), (1, 1622.5986369400998, (3,)),
    *[(0, 3260.8841365457374, (3, 4, 5))] * 3, *[(0, 3346.084136545738, (3, 4, 5))] * 2,
    *[(1, 2671.473829681523, (3, 5))] * 5, *[(0, 2324.4581921447825, (2, 4, 5))] * 5,
    *[(0, 3965.1065240235766, (2, 3, 4, 5))] * 2, *[(0, 3204.484136545736, (3, 4, 5))] * 3,
]
START = [0.0] * 4 + [0.0, 0.0, 1.0, 1.0] + [0.0] * 20
MIP_OPTIMUM = 2324.4581921447825 + 1622.5986369400998





def requests():
    return make_requests(TIMES, TRIPS, DispatchParams())


def final_master(solver) -> MasterProblem:
    # the route codes are placeholders: only vehicle, cost and requests enter the MIP
    master = MasterProblem(PENDING, [0, 1], PENALTIES, solver)
    master.add([Column(v, (k,), cost, reqs) for k, (v, cost, reqs) in enumerate(COLUMNS)])
    return master


@functools.cache
def brute_force_optimum() -> float:
    return optimum(VEHICLES, PENDING, requests(), TIMES, DispatchParams(), T_EPOCH)


def costs() -> np.ndarray:
    return np.array(PENALTIES + [c for _, c, _ in COLUMNS])


# ----- end to end -----------------------------------------------------------------------


def test_instance_literals_are_the_recorded_final_mip():
    params = DispatchParams()
    req = requests()
    assert req.max_ride_s.tolist() == [1048.0, 912.4, 846.5, 871.3, 912.4, 678.7]
    assert [penalty(T_EPOCH, TRIPS[n][3], params)[0] for n in PENDING] == pytest.approx(
        PENALTIES, rel=1e-12)


def test_dispatcher_reaches_brute_force_optimum(factory):
    params = DispatchParams()
    req = requests()
    best = brute_force_optimum()
    assert best == pytest.approx(OPTIMUM, abs=0.1)
    d = ColumnGenerationDispatcher(solver_factory=factory)
    res = dispatch_once(
        d, t_epoch=T_EPOCH, vehicles=VEHICLES, pending=PENDING, requests=req, times=TIMES)
    assert res.stats.status == "optimal", res.stats.fallback_reason
    assert res.stats.objective == pytest.approx(best, abs=1e-6)
    assert res.stats.objective == pytest.approx(OPTIMUM, abs=0.1)
    # and the plans really cost that
    total = 0.0
    for v in VEHICLES:
        ev = evaluate_route(v, res.plans[v.vid], req, TIMES, params)
        assert ev.feasible, ev.reason
        total += ev.cost
    total += sum(penalty(T_EPOCH, TRIPS[n][3], params)[0] for n in PENDING
                 if n not in res.assigned)
    assert total == pytest.approx(best, abs=1e-6)


# ----- the MIP on its own ---------------------------------------------------------------


def test_mip_from_the_start_returns_a_consistent_optimum(factory):
    solver = factory()
    master = final_master(solver)
    out = solver.solve_mip(5.0, START)
    assert out.status == "optimal", out.message
    assert out.col_value is not None
    # the objective returned is the one its solution has
    ties = sum(master.tie_cost(c) for c, y in zip(master.columns, out.col_value[master.n_x:],
                                                   strict=True) if y > 0.5)
    assert out.objective == pytest.approx(
        float(costs() @ np.array(out.col_value)) + ties, rel=1e-9, abs=1e-9)
    assert out.objective == pytest.approx(MIP_OPTIMUM + ties, abs=1e-6)
    if isinstance(solver, HighsSolver):
        # whether HiGHS misprices this start with presolve (the highspy 1.16 release of the
        # reproduction did; 1.16.1 does not), seen on a run of its own: then, and only
        # then, solve_mip counts it, says so and re-solves (the other path: the
        # monkeypatched tests below)
        probe = factory()
        final_master(probe)
        lp = probe._h.getLp()
        first, reported = probe._run_mip(lp, np.asarray(lp.col_cost_, dtype=np.float64), 5.0,
                                         START, presolve=True)
        assert first.col_value is not None
        mispriced = objective_mismatch(reported, first.objective)
        assert solver.objective_mismatches == int(mispriced)
        assert ("objective mismatch" in out.message) == mispriced
        if mispriced:
            assert "re-solved with presolve off" in out.message


def test_master_solve_mip_from_the_start(factory):
    master = final_master(factory())
    start = master.selection({0: master.columns[2], 1: master.columns[3]})
    assert start.objective == pytest.approx(4353.8, abs=0.1)
    status, sel = master.solve_mip(5.0, start)
    assert status == "optimal"
    assert sel.objective == pytest.approx(MIP_OPTIMUM, abs=1e-6)
    assert {v: c.cost for v, c in sel.chosen.items()} == {0: COLUMNS[14][1], 1: COLUMNS[3][1]}


def test_highs_still_inconsistent_is_not_optimal(monkeypatch):
    solver = HighsSolver()
    final_master(solver)
    run = HighsSolver._run_mip
    calls = []

    def lying(self, *args, **kwargs):
        out, _reported = run(self, *args, **kwargs)
        calls.append(kwargs["presolve"])
        return out, out.objective - 100.0  # every run reports a wrong objective

    monkeypatch.setattr(HighsSolver, "_run_mip", lying)
    out = solver.solve_mip(5.0, START)
    assert calls == [True, False]
    assert out.status == "time_limit"
    assert "objective mismatch" in out.message
    assert "not proven optimal" in out.message
    assert solver.objective_mismatches == 1
    assert out.col_value is not None
    assert out.objective == pytest.approx(float(costs() @ np.array(out.col_value)))


def test_ortools_mismatch_is_not_optimal(monkeypatch):
    pytest.importorskip("ortools.linear_solver.pywraplp")
    from microtransit.dispatch import ortools_backend

    monkeypatch.setattr(ortools_backend, "objective_mismatch", lambda reported, obj: True)
    solver = OrToolsSolver()
    final_master(solver)
    out = solver.solve_mip(5.0, START)
    assert out.status == "time_limit"
    assert "objective mismatch" in out.message
    assert out.col_value is not None
    assert out.objective == pytest.approx(float(costs() @ np.array(out.col_value)))


class ReportsWrongObjective(HighsSolver):
    """A backend that says "optimal" with an objective its solution does not have."""

    def solve_mip(self, time_limit_s, start):
        out = super().solve_mip(time_limit_s, start)
        return MIPOutcome(out.status, out.objective - 500.0, out.col_value, out.message)


def test_master_guard_downgrades_an_inconsistent_optimum(caplog):
    master = final_master(ReportsWrongObjective())
    start = master.selection({0: master.columns[2], 1: master.columns[3]})
    with caplog.at_level(logging.WARNING, logger="microtransit"):
        status, sel = master.solve_mip(5.0, start)
    assert status == "time_limit"
    assert math.isclose(sel.objective, MIP_OPTIMUM, abs_tol=1e-6)
    assert "not proven optimal" in caplog.text
