"""The weighted route cost, the service penalty rule and re-assignment in the dispatchers.

Hand cases on grid_zone(3, 3): stops 0 1 2 / 3 4 5 / 6 7 8 (row by row), 40 s per
block, dwell 30 s. Route cost c_r = wait_weight * sum(pickup - t_request) + ride_weight *
sum(drop-off - pickup) + drive_weight * sum(hop times); dwells are not driving.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from microtransit.config import DispatchParams
from microtransit.dispatch import ColumnGenerationDispatcher, InsertionDispatcher
from microtransit.dispatch.master import penalty
from microtransit.dispatch.routes import RouteContext, encode_all, evaluate_route
from microtransit.dispatch.types import VehicleState, Visit

from .bruteforce import all_routes, optimum
from .helpers import (
    assert_no_negative_reduced_cost,
    dispatch_once,
    grid_times,
    make_requests,
)
from .test_cg import (
    cg_against_brute_force,
    check_plans,
    exhaustive,
    generous,
    plan_objective,
    random_case,
)

T3 = grid_times(3, 3)
P0, D0, P1, D1 = Visit(0, True), Visit(0, False), Visit(1, True), Visit(1, False)


def weighted(wait: float, ride: float, drive: float, **kw) -> DispatchParams:
    return DispatchParams(wait_weight=wait, ride_weight=ride, drive_weight=drive, **kw)


def fast_cost(v: VehicleState, visits, req, params) -> float | None:
    """The fast evaluator's cost of the same route (must equal the reference's)."""
    return RouteContext(req, T3, params, [v]).vehicle(v).run(encode_all(visits))


# ----- evaluate_route by hand -----------------------------------------------------------

# Request 0 is on board (picked up at 50 at stop 0, to stop 2); request 1 asks at 80 to
# go 1 -> 5. The vehicle is at stop 0, ready at 100, and visits 1, 2, 5:
#   0 -> 1 (40 s): arrive 140, pick up 1 (wait 140 - 80 = 60); dwell to 170
#   1 -> 2 (40 s): arrive 210, drop 0 (ride 210 - 50 = 160, from its pickup time); to 240
#   2 -> 5 (40 s): arrive 280, drop 1 (ride 280 - 140 = 140)
# wait 60, ride 160 + 140 = 300, drive 40 + 40 + 40 = 120 (the dwells are not counted)
ONBOARD_CASE = dict(wait=60.0, ride=300.0, drive=120.0)


def onboard_case():
    req = make_requests(T3, [(0, 2, 1, 0.0), (1, 5, 1, 80.0)])
    v = VehicleState(0, 0, 100.0, onboard=((0, 50.0),), plan=(D0,))
    return v, [P1, D0, D1], req


@pytest.mark.parametrize(("w", "expected"), [
    ((1.0, 0.0, 0.0), 60.0),
    ((0.0, 1.0, 0.0), 300.0),
    ((0.0, 0.0, 1.0), 120.0),
    ((1.0, 1.0, 1.0), 60.0 + 300.0 + 120.0),
    ((2.0, 0.5, 3.0), 2 * 60.0 + 0.5 * 300.0 + 3 * 120.0),  # 630
])
def test_route_cost_terms_by_hand(w, expected):
    v, visits, req = onboard_case()
    params = weighted(*w)
    ev = evaluate_route(v, visits, req, T3, params)
    assert ev.feasible, ev.reason
    assert ev.times == (140.0, 210.0, 280.0)
    assert ev.end_s == 310.0
    assert ev.cost == pytest.approx(expected, abs=1e-9)
    assert fast_cost(v, visits, req, params) == pytest.approx(expected, abs=1e-9)


def test_onboard_ride_counts_from_its_pickup_time():
    # the same route with the rider picked up at 0 instead of 50 rides 50 s longer
    v, visits, req = onboard_case()
    params = weighted(0.0, 1.0, 0.0)
    earlier = dataclasses.replace(v, onboard=((0, 0.0),))
    assert evaluate_route(earlier, visits, req, T3, params).cost == pytest.approx(350.0)
    # a drop-off at the origin stop itself: no hop, ride = t_ready - pickup time
    req2 = make_requests(T3, [(1, 0, 1, 0.0)])
    v2 = VehicleState(0, 0, 100.0, onboard=((0, 20.0),), plan=(D0,))
    ev = evaluate_route(v2, [D0], req2, T3, weighted(1.0, 1.0, 1.0))
    assert ev.times == (100.0,)
    assert ev.cost == pytest.approx(80.0)  # no wait (picked up before), ride 80, no drive


def test_mid_leg_first_hop_is_driving():
    # mid-leg at 100 with 25 s to stop 1: pick up 1 -> 5 (asked at 80) at 125 (wait 45),
    # dwell to 155, two blocks: drop at 235 (ride 110); drive 25 + 80 = 105
    req = make_requests(T3, [(1, 5, 1, 80.0)])
    otimes = np.full(9, 500.0)
    otimes[1] = 25.0
    v = VehicleState(0, -1, 100.0, origin_times=otimes)
    for w, expected in (((1.0, 0.0, 0.0), 45.0), ((0.0, 1.0, 0.0), 110.0),
                        ((0.0, 0.0, 1.0), 105.0), ((1.0, 1.0, 1.0), 260.0)):
        params = weighted(*w)
        ev = evaluate_route(v, [P0, D0], req, T3, params)
        assert ev.times == (125.0, 235.0)
        assert ev.cost == pytest.approx(expected), w
        assert fast_cost(v, [P0, D0], req, params) == pytest.approx(expected), w


def test_waiting_for_the_request_is_not_driving_and_shared_stops_add_no_hop():
    # at stop 1 by 140 but request 0 asks at 200: picked up at 200 (wait 0); request 1
    # (1 -> 2, asked at 0) boards at the same time, same stop: no second hop, one dwell;
    # 1 -> 2 at 270 drops 1 (ride 70), 2 -> 5 at 340 drops 0 (ride 140)
    req = make_requests(T3, [(1, 5, 1, 200.0), (1, 2, 1, 0.0)])
    v = VehicleState(0, 0, 100.0)
    visits = [P0, P1, D1, D0]
    ev = evaluate_route(v, visits, req, T3, weighted(1.0, 1.0, 1.0))
    assert ev.times == (200.0, 200.0, 270.0, 340.0)
    # wait 0 + 200, ride 70 + 140, drive 40 + 40 + 40
    assert ev.cost == pytest.approx(200.0 + 210.0 + 120.0)
    assert evaluate_route(v, visits, req, T3, weighted(0.0, 0.0, 1.0)).cost == 120.0


def test_empty_route_costs_nothing():
    req = make_requests(T3, [(1, 5, 1, 0.0)])
    ev = evaluate_route(VehicleState(0, 4, 100.0), [], req, T3, weighted(1.0, 1.0, 1.0))
    assert ev.feasible
    assert ev.cost == 0.0
    assert ev.end_s == 100.0


# ----- column generation against brute force under every objective ------------------------

WEIGHTS = [(1.0, 0.0, 0.0), (1.0, 1.0, 1.0), (1.0, 1.0, 0.5), (0.5, 2.0, 0.3)]
RULES = [("paper", 3600.0), ("service", 3600.0), ("service", 120.0)]
SMALL_CASES = [(0, 4, False), (1, 4, False), (0, 3, True), (1, 3, True)]


def case_with(seed, n_pending, busy, w, rule, unserved_s):
    params, req, vehicles, pending, t_epoch = random_case(seed, n_pending, busy=busy)
    params = dataclasses.replace(params, wait_weight=w[0], ride_weight=w[1], drive_weight=w[2],
                                 penalty_rule=rule, unserved_s=unserved_s)
    return params, req, vehicles, pending, t_epoch


@pytest.mark.parametrize(("rule", "unserved_s"), RULES)
@pytest.mark.parametrize("w", WEIGHTS)
@pytest.mark.parametrize(("seed", "n_pending", "busy"), SMALL_CASES)
def test_cg_reaches_weighted_brute_force_optimum(seed, n_pending, busy, w, rule, unserved_s):
    params, req, vehicles, pending, t_epoch = case_with(seed, n_pending, busy, w, rule,
                                                        unserved_s)
    params = generous(params, n_pending)
    d, _, routes, best = cg_against_brute_force(params, req, vehicles, pending, t_epoch)

    # the final duals price every route of every vehicle non-negatively
    assert_no_negative_reduced_cost(d, vehicles, routes)

    # greedy insertion is a feasible solution: never below the optimum; CG with its
    # default pricing starts from it and is never worse
    ins = dispatch_once(
        InsertionDispatcher(params),
        t_epoch=t_epoch, vehicles=vehicles, pending=pending, requests=req, times=T3)
    check_plans(ins, vehicles, pending, req, params)
    assert ins.stats.objective == pytest.approx(
        plan_objective(ins, vehicles, pending, req, params, t_epoch))
    assert ins.stats.objective >= best - 1e-6
    default = dispatch_once(
        ColumnGenerationDispatcher(params),
        t_epoch=t_epoch, vehicles=vehicles, pending=pending, requests=req, times=T3)
    check_plans(default, vehicles, pending, req, params)
    assert default.stats.objective == pytest.approx(
        plan_objective(default, vehicles, pending, req, params, t_epoch))
    assert best - 1e-6 <= default.stats.objective <= ins.stats.objective + 1e-6


# ----- the service penalty rule ---------------------------------------------------------------


def metric_times(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random asymmetric travel times that obey the triangle inequality, as a road
    network's shortest paths do (Floyd-Warshall over random direct times)."""
    t = rng.uniform(20.0, 400.0, size=(n, n))
    np.fill_diagonal(t, 0.0)
    for k in range(n):
        t = np.minimum(t, t[:, [k]] + t[[k], :])
    return t


def next_epoch_case(rng: np.random.Generator, params: DispatchParams):
    """A request ``n`` seen at ``t_epoch`` and one vehicle as it will be at the next epoch
    start: anywhere, ready then or later, with up to one rider on board and one assigned
    request (its plan feasible). Returns None when the drawn plan is not."""
    times = metric_times(rng, 6)
    t_epoch = float(rng.uniform(20_000.0, 40_000.0))
    t_next = t_epoch + params.epoch_s
    trips, plan, onboard = [], [], []
    if rng.random() < 0.5:  # a rider on board, picked up at most 10 min ago
        a, b = rng.choice(6, size=2, replace=False)
        t_pick = t_epoch - float(rng.uniform(0.0, 600.0))
        trips.append((int(a), int(b), int(rng.integers(1, 3)), t_pick - 60.0))
        onboard.append((len(trips) - 1, t_pick))
        plan.append(Visit(len(trips) - 1, False))
    if rng.random() < 0.5:  # an assigned request not yet picked up
        a, b = rng.choice(6, size=2, replace=False)
        trips.append((int(a), int(b), int(rng.integers(1, 3)),
                      t_epoch - float(rng.uniform(0.0, 900.0))))
        k = len(trips) - 1
        plan = [Visit(k, True), *plan, Visit(k, False)] if rng.random() < 0.5 else \
            [*plan, Visit(k, True), Visit(k, False)]
    a, b = rng.choice(6, size=2, replace=False)
    trips.append((int(a), int(b), int(rng.integers(1, 3)),
                  t_epoch - float(rng.exponential(600.0))))
    n = len(trips) - 1
    req = make_requests(times, trips, params)
    v = VehicleState(0, int(rng.integers(6)), t_next + float(rng.choice([0.0, 45.0, 200.0])),
                     onboard=tuple(onboard), plan=tuple(plan))
    if not evaluate_route(v, list(v.plan), req, times, params).feasible:
        return None
    return times, req, v, n, t_epoch


@pytest.mark.parametrize("params", [
    DispatchParams(penalty_rule="service"),
    DispatchParams.from_preset("service"),
    weighted(0.5, 2.0, 0.3, penalty_rule="service", unserved_s=0.0, epoch_s=20.0, dwell_s=10.0),
    weighted(0.0, 0.0, 1.0, penalty_rule="service", unserved_s=60.0),
])
def test_deferring_is_never_cheaper_than_serving_next_epoch(params):
    # The service rule's g_n (less its fixed unserved_s) claims to be a lower bound on what
    # serving n at the next epoch costs. By brute force over every route of a vehicle as
    # it will be then: the cheapest route serving n costs at least that much more than the
    # cheapest route without it (whatever else the vehicle carries or must do), so
    # leaving n this epoch never looks cheaper than serving it next epoch can be.
    rng = np.random.default_rng(7)
    checked = served = 0
    while checked < 150:
        case = next_epoch_case(rng, params)
        if case is None:
            continue
        times, req, v, n, t_epoch = case
        checked += 1
        best: dict[tuple[int, ...], float] = {}
        for cost, sub, _ in all_routes(v, [n], req, times, params):
            best[sub] = min(best.get(sub, np.inf), cost)
        assert () in best  # the current plan is always a route
        if (n,) not in best:
            continue  # n does not fit this vehicle next epoch
        served += 1
        g, capped = penalty(t_epoch, float(req.t_request[n]), params,
                            direct_s=float(req.direct_s[n]))
        assert not capped
        assert best[(n,)] - best[()] >= g - params.unserved_s - 1e-6
    assert served >= 100


@pytest.mark.parametrize("params", [
    DispatchParams(penalty_rule="service"),
    DispatchParams.from_preset("service"),
    weighted(0.0, 0.0, 1.0, penalty_rule="service", unserved_s=60.0),
])
def test_the_bound_is_met_by_an_empty_vehicle_at_the_pickup(params):
    # the bound cannot be raised: an empty vehicle standing at n's pickup, ready at the
    # next epoch start, serves n for exactly the bound plus the driving it must do
    rng = np.random.default_rng(3)
    for _ in range(20):
        times = metric_times(rng, 6)
        a, b = (int(x) for x in rng.choice(6, size=2, replace=False))
        t_epoch = float(rng.uniform(20_000.0, 40_000.0))
        req = make_requests(times, [(a, b, 1, t_epoch - float(rng.exponential(600.0)))],
                            params)
        v = VehicleState(0, a, t_epoch + params.epoch_s)
        costs = {sub: cost for cost, sub, _ in all_routes(v, [0], req, times, params)}
        g, _ = penalty(t_epoch, float(req.t_request[0]), params,
                       direct_s=float(req.direct_s[0]))
        bound = g - params.unserved_s
        assert costs[(0,)] - costs[()] == pytest.approx(
            bound + params.drive_weight * times[a, b], abs=1e-6)


def test_service_penalty_is_the_cheapest_route_next_epoch_plus_unserved():
    # request 0 (stop 1 -> 5, asked at 300) seen at epoch 330: served next epoch, at best
    # by a vehicle standing at stop 1 at 330 + l = 360 and driving straight to stop 5:
    # wait 60, ride 30 + 80. That route's cost is the penalty's bound, exactly
    params = weighted(1.0, 1.0, 0.0, penalty_rule="service", unserved_s=500.0)
    req = make_requests(T3, [(1, 5, 1, 300.0)])
    v = VehicleState(0, 1, 330.0 + params.epoch_s)
    ev = evaluate_route(v, [P0, D0], req, T3, params)
    assert ev.cost == pytest.approx(60.0 + 110.0)
    g, _ = penalty(330.0, 300.0, params, direct_s=float(req.direct_s[0]))
    assert g == pytest.approx(ev.cost + 500.0)
    # a request not yet asked for at the next epoch start costs no negative wait
    g_future, _ = penalty(330.0, 400.0, params, direct_s=80.0)
    assert g_future == pytest.approx(0.0 + 110.0 + 500.0)
    with pytest.raises(ValueError, match="direct"):
        penalty(330.0, 300.0, params)


def far_case():
    """One vehicle at stop 0 ready at 360; request 0 (stop 1 -> 2) asked just now (330);
    the only way to its pickup is 900 s long."""
    times = np.array([[0.0, 900.0, 1000.0],
                      [900.0, 0.0, 100.0],
                      [1000.0, 100.0, 0.0]])
    req = make_requests(times, [(1, 2, 1, 330.0)])
    return times, req, [VehicleState(0, 0, 360.0)]


def test_far_request_paper_penalty_leaves_it_service_rule_serves_it():
    times, req, vehicles = far_case()
    kw = dict(t_epoch=330.0, vehicles=vehicles, pending=[0], requests=req, times=times)
    # paper: g = delta * 2^0 = 420 < the wait of 360 + 900 - 330 = 930: left unserved
    paper = dispatch_once(ColumnGenerationDispatcher(DispatchParams()), **kw)
    assert paper.assigned == {}
    assert paper.plans == {0: ()}
    assert paper.stats.objective == pytest.approx(420.0)
    # service rule, paper weights: g = 30 + 3600 = 3630 > 930: served
    service = dispatch_once(
        ColumnGenerationDispatcher(DispatchParams(penalty_rule="service")), **kw)
    assert service.assigned == {0: 0}
    assert service.plans == {0: (P0, D0)}
    assert service.stats.objective == pytest.approx(930.0)
    # the service preset with weights 1, 1, 1: serving costs wait 930 + ride 30 + 100 +
    # drive 900 + 100 = 2060, deferring 30 + 130 + 3600 = 3760
    unit = dict(wait_weight=1.0, ride_weight=1.0, drive_weight=1.0)
    svc = DispatchParams.from_preset("service", **unit)
    preset = dispatch_once(ColumnGenerationDispatcher(svc), **kw)
    assert preset.assigned == {0: 0}
    assert preset.stats.objective == pytest.approx(2060.0)
    # the insertion dispatcher follows the same rule
    ins = dispatch_once(InsertionDispatcher(svc), **kw)
    assert ins.assigned == {0: 0}
    assert ins.stats.objective == pytest.approx(2060.0)
    # with unserved_s small, serving it is dearer than deferring: 2060 > 160 + 1000
    cheap = DispatchParams.from_preset("service", unserved_s=1000.0, **unit)
    for d in (ColumnGenerationDispatcher(cheap), InsertionDispatcher(cheap)):
        res = dispatch_once(d, **kw)
        assert res.assigned == {}
        assert res.stats.objective == pytest.approx(1160.0)


# ----- re-assignment --------------------------------------------------------------------------

# Request 0 (stop 8 -> 5, asked at 0) is vehicle A's (at stop 0, two corners away: 160 s);
# vehicle B stands idle at stop 8. Request 1 (stop 0 -> 1, asked at 300) is pending.
# Both vehicles are ready at 360 (epoch 330). Best: B picks up 0 at once (wait 360), A
# picks up 1 at once (wait 60): 420, the least possible for the two waits.


def reassign_case(movable: bool):
    req = make_requests(T3, [(8, 5, 1, 0.0), (0, 1, 1, 300.0)])
    a = VehicleState(0, 0, 360.0, plan=(P0, D0), movable=(0,) if movable else ())
    b = VehicleState(1, 8, 360.0)
    return req, [a, b]


def assert_each_request_in_one_plan(res, requests):
    for n in requests:
        holders = [vid for vid, plan in res.plans.items() if any(x.request == n for x in plan)]
        assert len(holders) == 1, (n, holders)
        plan = res.plans[holders[0]]
        assert plan.count(Visit(n, True)) == 1
        assert plan.count(Visit(n, False)) == 1
        assert plan.index(Visit(n, True)) < plan.index(Visit(n, False))


@pytest.mark.parametrize("kind", ["cg", "cg-exhaustive", "insertion"])
@pytest.mark.parametrize("pending", [[], [1]])
def test_movable_request_moves_to_the_nearer_vehicle(kind, pending):
    params = DispatchParams()
    req, vehicles = reassign_case(movable=True)
    d = {"cg": ColumnGenerationDispatcher(params),
         "cg-exhaustive": ColumnGenerationDispatcher(exhaustive(generous(params, 2))),
         "insertion": InsertionDispatcher(params)}[kind]
    res = dispatch_once(
        d, t_epoch=330.0, vehicles=vehicles, pending=pending, requests=req, times=T3)
    assert res.stats.status == "optimal"
    assert res.assigned[0] == 1
    assert res.plans[1] == (P0, D0)
    assert all(x.request != 0 for x in res.plans[0])
    assert_each_request_in_one_plan(res, [0, *pending])
    if pending:
        assert res.assigned == {0: 1, 1: 0}
        assert res.plans[0] == (P1, D1)
        assert res.stats.objective == pytest.approx(360.0 + 60.0)
    else:
        assert res.assigned == {0: 1}
        assert res.plans[0] == ()
        assert res.stats.objective == pytest.approx(360.0)
    for v in vehicles:
        assert evaluate_route(dataclasses.replace(v, plan=()), res.plans[v.vid], req, T3,
                              params).feasible


@pytest.mark.parametrize("kind", ["cg", "insertion"])
@pytest.mark.parametrize("pending", [[], [1]])
def test_without_movable_the_request_stays(kind, pending):
    params = DispatchParams()
    req, vehicles = reassign_case(movable=False)
    d = ColumnGenerationDispatcher(params) if kind == "cg" else InsertionDispatcher(params)
    res = dispatch_once(
        d, t_epoch=330.0, vehicles=vehicles, pending=pending, requests=req, times=T3)
    assert 0 not in res.assigned
    assert {P0, D0} <= set(res.plans[0])
    assert all(x.request != 0 for x in res.plans[1])
    assert_each_request_in_one_plan(res, [0, *pending])
    assert set(res.assigned) == set(pending)
    if not pending:
        assert res.plans == {0: (P0, D0), 1: ()}
    else:
        # A keeps 0 (picked up at 550 at best) and takes 1 on the way (wait 60): 610; the
        # brute force over both vehicles' routes agrees
        best = optimum(vehicles, pending, req, T3, params, 330.0)
        assert best == pytest.approx(610.0)
        assert res.stats.objective == pytest.approx(best)


def test_movable_request_with_on_board_rider_keeps_the_rider():
    # A also carries request 2 (picked up at 300, to stop 1): its drop-off stays with A
    # while request 0 moves to B
    params = DispatchParams()
    req = make_requests(T3, [(8, 5, 1, 0.0), (0, 1, 1, 300.0), (0, 1, 1, 250.0)])
    a = VehicleState(0, 0, 360.0, onboard=((2, 300.0),),
                     plan=(Visit(2, False), P0, D0), movable=(0,))
    b = VehicleState(1, 8, 360.0)
    for d in (ColumnGenerationDispatcher(params), InsertionDispatcher(params)):
        res = dispatch_once(d, t_epoch=330.0, vehicles=[a, b], pending=[], requests=req, times=T3)
        assert res.assigned == {0: 1}
        assert Visit(2, False) in res.plans[0]
        assert res.plans[1] == (P0, D0)
        assert res.plans[0] == (Visit(2, False),)
        assert res.stats.objective == pytest.approx(360.0)  # B picks up 0 at once


# ----- re-assignment against brute force ---------------------------------------------------


def movable_optimum(vehicles, pending, req, params, t_epoch):
    """Model 1 with re-assignment by brute force (two vehicles): every movable request is
    served by exactly one vehicle (any of them), pending ones by at most one; each route
    keeps its vehicle's other mandatory visits. Returns (objective, routes per vehicle)."""
    from itertools import combinations

    from .bruteforce import orders

    movable = sorted({n for v in vehicles for n in v.movable})
    rows = sorted({*pending, *movable})
    pax = [int(p) for p in req.passengers]
    routes = []
    for v in vehicles:
        keep = tuple(x for x in v.plan if x.request not in movable)
        base = dataclasses.replace(v, plan=keep, movable=())
        onboard = frozenset(n for n, _ in v.onboard)
        load0 = sum(pax[n] for n in onboard)
        vroutes = []
        for k in range(len(rows) + 1):
            for sub in combinations(rows, k):
                visits = [*keep, *(Visit(n, True) for n in sub), *(Visit(n, False) for n in sub)]
                for seq in orders(visits, onboard, load0, pax, params.capacity):
                    ev = evaluate_route(base, seq, req, T3, params)
                    if ev.feasible:
                        vroutes.append((ev.cost, sub, tuple(seq)))
        routes.append(vroutes)
    g = {n: penalty(t_epoch, float(req.t_request[n]), params,
                    direct_s=float(req.direct_s[n]))[0] for n in pending}
    best = []
    for vroutes in routes:
        by_sub: dict[tuple[int, ...], float] = {}
        for cost, sub, _ in vroutes:
            by_sub[sub] = min(by_sub.get(sub, float("inf")), cost)
        best.append(by_sub)
    out = float("inf")
    for s0, c0 in best[0].items():
        for s1, c1 in best[1].items():
            both = set(s0) | set(s1)
            if set(s0) & set(s1) or not set(movable) <= both:
                continue
            out = min(out, c0 + c1 + sum(g[n] for n in pending if n not in both))
    return out, routes


@pytest.mark.parametrize(("w", "rule"), [((1.0, 0.0, 0.0), "paper"), ((1.0, 1.0, 1.0), "service")])
@pytest.mark.parametrize("seed", [0, 5, 6, 7])  # the optimum moves a request in 6 of 8
def test_cg_with_movable_requests_reaches_brute_force_optimum(seed, w, rule):
    # random_case's busy vehicles: vehicle 0 carries request 0 and has request 1 assigned,
    # vehicle 1 has request 2; requests 1 and 2 may move, 3 and 4 are pending
    params, req, vehicles, pending, t_epoch = case_with(seed, 2, True, w, rule, 3600.0)
    vehicles = [dataclasses.replace(vehicles[0], movable=(1,)),
                dataclasses.replace(vehicles[1], movable=(2,))]
    best, routes = movable_optimum(vehicles, pending, req, params, t_epoch)
    d = ColumnGenerationDispatcher(exhaustive(generous(params, len(pending) + 2)))
    res = dispatch_once(
        d, t_epoch=t_epoch, vehicles=vehicles, pending=pending, requests=req, times=T3)
    assert res.stats.status == "optimal"
    assert res.stats.objective == pytest.approx(best, abs=1e-6)
    assert_each_request_in_one_plan(res, [1, 2, *res.assigned])
    total = 0.0
    for v in vehicles:
        plan = res.plans[v.vid]
        base = dataclasses.replace(v, plan=tuple(x for x in v.plan if x.request not in (1, 2)))
        ev = evaluate_route(base, plan, req, T3, params)
        assert ev.feasible, ev.reason
        total += ev.cost
        # a movable request named in assigned is the vehicle's that now holds it
        for n in (1, 2):
            holds = Visit(n, True) in plan
            owned = n in v.movable
            if holds and not owned:
                assert res.assigned[n] == v.vid
            if holds and owned:
                assert res.assigned.get(n, v.vid) == v.vid
    total += sum(penalty(t_epoch, float(req.t_request[n]), params,
                         direct_s=float(req.direct_s[n]))[0]
                 for n in pending if n not in res.assigned)
    assert total == pytest.approx(best)
    assert_no_negative_reduced_cost(d, vehicles, routes)
    # insertion with its relocate pass: feasible, never below the optimum
    ins = dispatch_once(
        InsertionDispatcher(params),
        t_epoch=t_epoch, vehicles=vehicles, pending=pending, requests=req, times=T3)
    assert_each_request_in_one_plan(ins, [1, 2, *ins.assigned])
    ins_total = 0.0
    for v in vehicles:
        base = dataclasses.replace(v, plan=tuple(x for x in v.plan if x.request not in (1, 2)))
        ev = evaluate_route(base, ins.plans[v.vid], req, T3, params)
        assert ev.feasible, ev.reason
        ins_total += ev.cost
    ins_total += sum(penalty(t_epoch, float(req.t_request[n]), params,
                             direct_s=float(req.direct_s[n]))[0]
                     for n in pending if n not in ins.assigned)
    assert ins.stats.objective == pytest.approx(ins_total)
    assert ins.stats.objective >= best - 1e-6
    cg = dispatch_once(
        ColumnGenerationDispatcher(params),
        t_epoch=t_epoch, vehicles=vehicles, pending=pending, requests=req, times=T3)
    assert best - 1e-6 <= cg.stats.objective <= ins.stats.objective + 1e-6
