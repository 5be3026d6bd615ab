"""Small builders for dispatch tests and benchmarks."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from microtransit.config import DispatchParams
from microtransit.dispatch.types import FloatArray, RequestTable
from microtransit.zone.assemble import grid_zone


def grid_times(rows: int = 3, cols: int = 3) -> FloatArray:
    """Manhattan times, 40 s per block (grid_zone's 400 m at 10 m/s)."""
    return np.asarray(grid_zone(rows, cols).time_s, dtype=np.float64)


def make_requests(
    times: FloatArray,
    trips: Sequence[tuple[int, int, int, float]],
    params: DispatchParams | None = None,
) -> RequestTable:
    """``trips``: (pickup, dropoff, passengers, t_request) per request."""
    p = params or DispatchParams()
    pu = np.array([t[0] for t in trips], dtype=np.int64)
    do = np.array([t[1] for t in trips], dtype=np.int64)
    direct = times[pu, do].astype(np.float64)
    return RequestTable(
        pickup=pu,
        dropoff=do,
        passengers=np.array([t[2] for t in trips], dtype=np.int64),
        t_request=np.array([t[3] for t in trips], dtype=np.float64),
        direct_s=direct,
        max_ride_s=np.maximum(p.ride_factor * direct, direct + p.ride_slack_s),
    )


def check_insertions_against_reference(v, visits, new, req, times, params) -> None:
    """The fast evaluator's insertions of request ``new`` into ``visits`` are exactly the
    feasible position pairs of the reference evaluator, each with its exact cost."""
    import pytest

    from microtransit.dispatch.routes import RouteContext, encode_all, evaluate_route
    from microtransit.dispatch.types import Visit

    vc = RouteContext(req, times, params, [v]).vehicle(v)
    codes = encode_all(visits)
    if vc.run(codes) is None:
        assert vc.insertions(codes, new) == []
        return
    got = {(i, j): c for c, i, j in vc.insertions(codes, new)}
    n_visits = len(visits)
    for i in range(n_visits + 1):
        for j in range(i, n_visits + 1):
            seq = [*visits[:i], Visit(new, True), *visits[i:j], Visit(new, False), *visits[j:]]
            ev = evaluate_route(v, seq, req, times, params)
            assert ((i, j) in got) == ev.feasible, (i, j, ev.reason)
            if ev.feasible:
                assert got[(i, j)] == pytest.approx(ev.cost)


def assert_no_negative_reduced_cost(dispatcher, vehicles, routes) -> None:
    """The final duals of column generation price every route of every vehicle (``routes``
    from :func:`bruteforce.all_routes`) non-negatively: LP optimality."""
    assert dispatcher.last_duals is not None
    pi, mu = dispatcher.last_duals
    for v, vroutes in zip(vehicles, routes, strict=True):
        for cost, sub, _seq in vroutes:
            rc = cost - sum(pi[n] for n in sub) - mu[v.vid]
            assert rc >= -1e-6 * max(1.0, abs(cost))


def dispatch_once(d, *, requests: RequestTable, times: FloatArray, **epoch):  # type: ignore[no-untyped-def]
    """Prepare dispatcher ``d`` for a day of ``requests`` and ``times`` (with its own
    params), then ask it for one epoch (``t_epoch``, ``vehicles``, ``pending``)."""
    from microtransit.dispatch.types import DayContext

    d.prepare(DayContext(requests, times, d.params))
    return d.dispatch(**epoch)
