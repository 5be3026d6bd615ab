"""Column generation against brute force on tiny instances, and its guarantees."""

from __future__ import annotations

import dataclasses
import gc
import math

import numpy as np
import pytest

from microtransit.config import DispatchParams
from microtransit.dispatch import (
    ColumnGenerationDispatcher,
    HighsSolver,
    InsertionDispatcher,
    MIPOutcome,
)
from microtransit.dispatch.master import penalty
from microtransit.dispatch.routes import decode_all, evaluate_route
from microtransit.dispatch.types import DispatchResult, VehicleState, Visit
from microtransit.errors import SolverError

from .bruteforce import all_routes, optimum
from .helpers import (
    assert_no_negative_reduced_cost,
    dispatch_once,
    grid_times,
    make_requests,
)

T3 = grid_times(3, 3)
def exhaustive(params: DispatchParams) -> DispatchParams:
    """``params`` with pricing limits that never bind on these tiny instances."""
    return dataclasses.replace(params, pricing=dataclasses.replace(
        params.pricing, beam_width=10**6, positions=10**6, ordering_bases=10**6))


def generous(params: DispatchParams, n_pending: int) -> DispatchParams:
    return dataclasses.replace(params, pricing=dataclasses.replace(
        params.pricing, max_insertions=n_pending, candidates=100, columns_per_vehicle=50))


def random_case(seed: int, n_pending: int, *, busy: bool, cap: int = 6,
                slack: float = 600.0):
    """Two vehicles on the 3x3 grid; with ``busy`` vehicle 0 carries one rider and has one
    assigned request, vehicle 1 one assigned request."""
    rng = np.random.default_rng(seed)
    params = DispatchParams(capacity=cap, ride_slack_s=slack)
    n_fixed = 3 if busy else 0
    trips = []
    for _ in range(n_fixed + n_pending):
        a, b = rng.choice(9, size=2, replace=False)
        trips.append((int(a), int(b), int(rng.integers(1, 3)), float(rng.integers(0, 300))))
    req = make_requests(T3, trips, params)
    t_epoch, t_ready = 330.0, 360.0
    if busy:
        v0 = VehicleState(0, int(rng.integers(9)), t_ready, onboard=((0, 300.0),),
                          plan=(Visit(1, True), Visit(0, False), Visit(1, False)))
        v1 = VehicleState(1, int(rng.integers(9)), t_ready,
                          plan=(Visit(2, True), Visit(2, False)))
        vehicles = [v0, v1]
        # keeping the plans must be feasible (the simulator's ride_allow guarantees it)
        for v in vehicles:
            assert evaluate_route(v, v.plan, req, T3, params).feasible
    else:
        vehicles = [VehicleState(0, int(rng.integers(9)), t_ready),
                    VehicleState(1, int(rng.integers(9)), t_ready)]
    pending = list(range(n_fixed, n_fixed + n_pending))
    return params, req, vehicles, pending, t_epoch


def plan_objective(res: DispatchResult, vehicles, pending, req, params, t_epoch) -> float:
    """Model 1's objective of the returned plans, recomputed from scratch."""
    total = 0.0
    for v in vehicles:
        ev = evaluate_route(v, res.plans[v.vid], req, T3, params)
        assert ev.feasible, ev.reason
        total += ev.cost
    for n in pending:
        if n not in res.assigned:
            total += penalty(t_epoch, float(req.t_request[n]), params,
                             direct_s=float(req.direct_s[n]))[0]
    return total


def check_plans(res: DispatchResult, vehicles, pending, req, params) -> None:
    """Feasible plans, mandatory visits kept, ``assigned`` consistent with the plans."""
    assert set(res.plans) == {v.vid for v in vehicles}
    for v in vehicles:
        plan = res.plans[v.vid]
        ev = evaluate_route(v, plan, req, T3, params)
        assert ev.feasible, ev.reason  # capacity, ride time, precedence, mandatory visits
        assert set(v.plan) <= set(plan)
        new = {x.request for x in plan} - {x.request for x in v.plan}
        assert new == {n for n, vid in res.assigned.items() if vid == v.vid}
    assert set(res.assigned) <= set(pending)


CASES = [(seed, 4, False) for seed in range(4)] + [(seed, 3, True) for seed in range(4)]


def cg_against_brute_force(params, req, vehicles, pending, t_epoch):  # type: ignore[no-untyped-def]
    """Column generation with exhaustive pricing on a case, checked against the brute-force
    optimum; returns the dispatcher, its result, every vehicle's routes and the optimum."""
    d = ColumnGenerationDispatcher(exhaustive(params))
    res = dispatch_once(
        d, t_epoch=t_epoch, vehicles=vehicles, pending=pending, requests=req, times=T3)
    assert res.stats.status == "optimal"
    check_plans(res, vehicles, pending, req, params)
    routes = [all_routes(v, pending, req, T3, params) for v in vehicles]
    best = optimum(vehicles, pending, req, T3, params, t_epoch, routes)
    assert res.stats.objective == pytest.approx(best, abs=1e-6)
    assert plan_objective(res, vehicles, pending, req, params, t_epoch) == pytest.approx(best)
    return d, res, routes, best


@pytest.mark.parametrize(("seed", "n_pending", "busy"), CASES)
def test_cg_reaches_brute_force_optimum(seed, n_pending, busy):
    params, req, vehicles, pending, t_epoch = random_case(seed, n_pending, busy=busy)
    params = generous(params, n_pending)
    d, _, routes, _ = cg_against_brute_force(params, req, vehicles, pending, t_epoch)

    # LP optimality at the end of column generation: no route of any vehicle has a
    # negative reduced cost with respect to the final duals
    assert_no_negative_reduced_cost(d, vehicles, routes)


def test_tight_capacity_and_ride_limits_against_brute_force():
    params, req, vehicles, pending, t_epoch = random_case(11, 5, busy=False, cap=2, slack=60.0)
    params = generous(params, 5)
    res = dispatch_once(
        ColumnGenerationDispatcher(exhaustive(params)),
        t_epoch=t_epoch, vehicles=vehicles, pending=pending, requests=req, times=T3)
    check_plans(res, vehicles, pending, req, params)
    assert res.stats.objective == pytest.approx(optimum(vehicles, pending, req, T3, params,
                                                        t_epoch))


def test_default_limits_give_feasible_plans_and_beat_insertion():
    for seed in range(3):
        params, req, vehicles, pending, t_epoch = random_case(seed, 5, busy=True, cap=3)
        res = dispatch_once(
            ColumnGenerationDispatcher(params),
            t_epoch=t_epoch, vehicles=vehicles, pending=pending, requests=req, times=T3)
        check_plans(res, vehicles, pending, req, params)
        ins = dispatch_once(
            InsertionDispatcher(params),
            t_epoch=t_epoch, vehicles=vehicles, pending=pending, requests=req, times=T3)
        check_plans(ins, vehicles, pending, req, params)
        # CG starts from the insertion solution, so it is never worse
        assert res.stats.objective <= ins.stats.objective + 1e-6
        assert res.stats.objective == pytest.approx(
            plan_objective(res, vehicles, pending, req, params, t_epoch))


def test_no_pending_solves_nothing():
    params, req, vehicles, _pending, t_epoch = random_case(0, 3, busy=True)

    def no_solver():
        raise AssertionError("no solver should be made")

    res = dispatch_once(
        ColumnGenerationDispatcher(params, solver_factory=no_solver),
        t_epoch=t_epoch, vehicles=vehicles, pending=[], requests=req, times=T3)
    assert res.stats.status == "empty"
    assert res.plans == {v.vid: v.plan for v in vehicles}
    assert res.assigned == {}


def test_deterministic_and_independent_of_pending_order():
    params, req, vehicles, pending, t_epoch = random_case(3, 5, busy=True)
    runs = []
    for order in (pending, pending[::-1], pending):
        res = dispatch_once(
            ColumnGenerationDispatcher(params),
            t_epoch=t_epoch, vehicles=vehicles, pending=order, requests=req, times=T3)
        runs.append((res.plans, res.assigned, res.stats.objective, res.stats.columns,
                     res.stats.cg_iterations, res.stats.lp_iterations))
    assert runs[0] == runs[1] == runs[2]


def test_penalty_formula():
    p = DispatchParams()
    assert penalty(1000.0, 1000.0, p) == (420.0, False)
    assert penalty(1300.0, 1000.0, p) == (840.0, False)  # doubles every 10 l = 300 s
    assert penalty(1000.0 + 3000.0, 1000.0, p) == (420.0 * 1024, False)
    g, capped = penalty(1000.0 + 7200.0, 1000.0, p)  # 420 * 2^24 > 1e6
    assert (g, capped) == (1e6, True)
    assert penalty(1e9, 0.0, p) == (1e6, True)  # no overflow
    assert penalty(0.0, 150.0, p)[0] == pytest.approx(420.0 / math.sqrt(2))


def test_capped_penalties_are_counted():
    params, req, vehicles, pending, _ = random_case(1, 3, busy=False)
    res = dispatch_once(
        ColumnGenerationDispatcher(params),
        t_epoch=20_000.0, vehicles=vehicles, pending=pending, requests=req, times=T3)
    assert res.stats.penalty_capped == 3
    assert res.stats.status == "optimal"


# ----- fallback -------------------------------------------------------------------------


class FailingLP(HighsSolver):
    def solve_lp(self, time_limit_s):
        raise SolverError("injected LP failure")


class FailingMIP(HighsSolver):
    def solve_mip(self, time_limit_s, start):
        return MIPOutcome("failed", math.nan, None, "injected MIP failure")


class NaNDuals(HighsSolver):
    def solve_lp(self, time_limit_s):
        out = super().solve_lp(time_limit_s)
        return dataclasses.replace(out, row_dual=[math.nan] * len(out.row_dual))


def broken_factory():
    raise RuntimeError("no solver today")


@pytest.mark.parametrize(("factory", "reason"), [
    (FailingLP, "injected LP failure"), (FailingMIP, "injected MIP failure"),
    (NaNDuals, "non-finite"), (broken_factory, "no solver today")])
def test_fallback_never_raises(factory, reason):
    params, req, vehicles, pending, t_epoch = random_case(2, 4, busy=True)
    res = dispatch_once(
        ColumnGenerationDispatcher(params, solver_factory=factory),
        t_epoch=t_epoch, vehicles=vehicles, pending=pending, requests=req, times=T3)
    assert res.stats.status == "fallback"
    assert reason in res.stats.fallback_reason
    check_plans(res, vehicles, pending, req, params)
    ins = dispatch_once(
        InsertionDispatcher(params),
        t_epoch=t_epoch, vehicles=vehicles, pending=pending, requests=req, times=T3)
    if factory is broken_factory:  # nothing was built: keep every plan
        assert res.plans == {v.vid: v.plan for v in vehicles}
        assert res.assigned == {}
    else:  # the best known integer solution: at least the greedy insertion's
        assert res.stats.objective <= ins.stats.objective + 1e-6
        assert res.stats.objective == pytest.approx(
            plan_objective(res, vehicles, pending, req, params, t_epoch))


def test_collector_paused_during_a_decision_and_restored_after():
    """The cyclic garbage collector is off while an epoch is decided, by column generation
    or by insertion (its passes over the memos cost a quarter to a third of the CPU), and
    back to its prior state after, also when the epoch falls back, when nothing is to be
    solved, and when it was off before."""
    from microtransit.dispatch._common import collector_paused

    seen: list[bool] = []

    class Watching(HighsSolver):
        def solve_lp(self, time_limit_s):
            seen.append(gc.isenabled())
            return super().solve_lp(time_limit_s)

    def failing():
        seen.append(gc.isenabled())
        raise RuntimeError("no solver today")

    assert gc.isenabled()
    params, req, vehicles, pending, t_epoch = random_case(2, 4, busy=True)
    for factory, status in ((Watching, "optimal"), (failing, "fallback")):
        res = dispatch_once(ColumnGenerationDispatcher(params, solver_factory=factory),
                            t_epoch=t_epoch, vehicles=vehicles, pending=pending,
                            requests=req, times=T3)
        assert res.stats.status == status
        assert seen
        assert not any(seen)
        assert gc.isenabled()
        seen.clear()
    res = dispatch_once(ColumnGenerationDispatcher(params), t_epoch=t_epoch,
                        vehicles=vehicles, pending=[], requests=req, times=T3)
    assert res.stats.status == "empty"
    assert gc.isenabled()

    class WatchingInsertion(InsertionDispatcher):
        def _insert(self, *args, **kwargs):
            seen.append(gc.isenabled())
            return super()._insert(*args, **kwargs)

    res = dispatch_once(WatchingInsertion(params), t_epoch=t_epoch, vehicles=vehicles,
                        pending=pending, requests=req, times=T3)
    assert res.stats.status != "fallback"
    assert seen == [False]  # the insertion dispatcher's decision too
    assert gc.isenabled()
    with pytest.raises(KeyError), collector_paused():
        raise KeyError("inside")
    assert gc.isenabled()
    gc.disable()
    try:
        with collector_paused():
            pass
        assert not gc.isenabled()  # it was off: it stays off
    finally:
        gc.enable()


@pytest.mark.parametrize("end_by", [math.inf, 5_000.0])
def test_vehicle_contexts_are_freed_without_the_collector(end_by):
    """An epoch's vehicle contexts (with all their memos) hold no reference cycle once
    their mandatory orderings are enumerated: reference counting frees them, with the
    collector off as during a decision (a cycle there kept every context alive until the
    collector's first pass after the decision, which then walked and freed them all)."""
    import weakref

    from microtransit.dispatch.routes import RouteContext

    params, req, vehicles, _pending, _t = random_case(2, 4, busy=True)
    vehicles = [dataclasses.replace(v, end_by=end_by, end_stop=0) for v in vehicles]
    assert any(v.plan for v in vehicles)
    ctx = RouteContext(req, T3, params, vehicles)
    gc.disable()
    try:
        refs = []
        for v in vehicles:
            vc = ctx.vehicle(v)
            vc.orderings(10_000, 2)
            refs.append(weakref.ref(vc))
            del vc
        assert [r() for r in refs] == [None] * len(refs)
    finally:
        gc.enable()


def test_bad_vehicle_state_falls_back_to_keeping_plans():
    params, req, vehicles, pending, t_epoch = random_case(2, 3, busy=False)
    broken = [VehicleState(0, -1, 360.0), vehicles[1]]  # mid-leg without origin_times
    res = dispatch_once(
        ColumnGenerationDispatcher(params),
        t_epoch=t_epoch, vehicles=broken, pending=pending, requests=req, times=T3)
    assert res.stats.status == "fallback"
    assert res.plans == {0: (), 1: ()}
    assert res.assigned == {}


def test_time_budget_exhausted_still_returns_a_valid_solution():
    params, req, vehicles, pending, t_epoch = random_case(2, 4, busy=True)
    ticks = iter(np.arange(0.0, 1e6, 100.0))  # every clock reading is 100 s later

    res = dispatch_once(
        ColumnGenerationDispatcher(params, clock=lambda: float(next(ticks))),
        t_epoch=t_epoch, vehicles=vehicles, pending=pending, requests=req, times=T3)
    assert res.stats.status == "time_limit"
    assert res.stats.cg_iterations == 0
    check_plans(res, vehicles, pending, req, params)


def test_assigned_request_stays_with_its_vehicle():
    # vehicle 1 sits right on request 2's pickup, but request 2 is vehicle 0's already
    params = DispatchParams()
    req = make_requests(T3, [(8, 0, 1, 0.0), (4, 5, 1, 0.0)])
    v0 = VehicleState(0, 0, 360.0, plan=(Visit(0, True), Visit(0, False)))
    v1 = VehicleState(1, 8, 360.0)
    res = dispatch_once(
        ColumnGenerationDispatcher(params),
        t_epoch=330.0, vehicles=[v0, v1], pending=[1], requests=req, times=T3)
    assert set(res.plans[0]) >= {Visit(0, True), Visit(0, False)}
    assert all(x.request != 0 for x in res.plans[1])
    assert res.assigned == {1: res.assigned[1]}
    check_plans(res, [v0, v1], [1], req, params)


def test_insertion_dispatcher_by_hand():
    params = DispatchParams()
    req = make_requests(T3, [(1, 2, 1, 10.0), (7, 8, 1, 0.0)])
    v0, v1 = VehicleState(0, 0, 360.0), VehicleState(1, 6, 360.0)
    res = dispatch_once(
        InsertionDispatcher(params),
        t_epoch=330.0, vehicles=[v0, v1], pending=[0, 1], requests=req, times=T3)
    # request 1 (earlier) first: vehicle 1 is one block away; request 0 then to vehicle 0
    assert res.assigned == {0: 0, 1: 1}
    assert res.plans == {0: (Visit(0, True), Visit(0, False)),
                         1: (Visit(1, True), Visit(1, False))}
    # waits: request 1 picked up at 400, request 0 at 400 - 10
    assert res.stats.objective == pytest.approx(400.0 + 390.0)
    assert decode_all((2, 3)) == (Visit(1, True), Visit(1, False))


@pytest.mark.parametrize(("seed", "n_pending", "cg", "insertion"),
                         [(5, 3, 1693.0, 1853.0), (8, 4, 1752.0, 1972.0)])
def test_cg_beats_insertion(seed, n_pending, cg, insertion):
    """Column generation finds strictly better plans than greedy insertion on these
    cases (default settings): a dispatcher that fell back to its insertion columns, or
    whose pricing found nothing, would fail here."""
    params, req, vehicles, pending, t_epoch = random_case(seed, n_pending, busy=True)
    kw = dict(t_epoch=t_epoch, vehicles=vehicles, pending=pending, requests=req, times=T3)
    got = dispatch_once(ColumnGenerationDispatcher(params), **kw)
    ins = dispatch_once(InsertionDispatcher(params), **kw)
    assert got.stats.status == "optimal"
    assert got.stats.fallback_reason == ""
    assert got.stats.objective == pytest.approx(cg, abs=0.5)
    assert ins.stats.objective == pytest.approx(insertion, abs=0.5)
