"""``[dispatch.pricing] processes``: column generation's per-vehicle work shared out between
this process and worker processes decides exactly what one process decides, also when a
worker cannot start or dies half-way (docs/dispatch.md "Pricing in several processes")."""

from __future__ import annotations

import dataclasses

import pandas as pd
import pytest

from microtransit.config import DispatchParams, EngineParams, PricingParams, Scenario
from microtransit.dispatch import shares
from microtransit.dispatch.cg import ColumnGenerationDispatcher
from microtransit.dispatch.shares import PRICED_HERE, split
from microtransit.dispatch.types import DayContext, VehicleState
from microtransit.schema import SettingError
from microtransit.sim import run_scenario

from .helpers import grid_times, make_requests


def with_processes(params: DispatchParams, n: int) -> DispatchParams:
    return dataclasses.replace(params, pricing=dataclasses.replace(params.pricing, processes=n))


def day_tables(res) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:  # type: ignore[no-untyped-def]
    """The day's trips, legs and epochs, without the epochs' wall-clock seconds."""
    return res.trips, res.legs, res.epochs.drop(columns=["solve_s"])


@pytest.mark.parametrize(("sfl", "preset"), [("II", "paper"), ("III", "service")])
def test_a_day_priced_in_two_processes_is_the_day_priced_in_one(sfl: str, preset: str) -> None:
    base = Scenario(zone="belvedere", fleet=3, sfl=sfl, dispatcher="cg", seed=1,  # type: ignore[arg-type]
                    dispatch=DispatchParams.from_preset(preset),
                    engine=EngineParams.from_preset(preset))
    one = run_scenario(base)
    two = run_scenario(dataclasses.replace(base, dispatch=with_processes(base.dispatch, 2)))
    assert len(one.epochs) > 50
    assert (one.epochs["columns"] > 0).any()
    for a, b in zip(day_tables(one), day_tables(two), strict=True):
        pd.testing.assert_frame_equal(a, b)
    assert not two.epochs["fallback_reason"].str.startswith(PRICED_HERE).any()


def _epochs(seed: int, n_epochs: int, n_vehicles: int):  # type: ignore[no-untyped-def]
    """A day on a 5 x 5 grid and the dispatcher's inputs for ``n_epochs`` epochs: every
    vehicle idle at a stop, a batch of new requests each epoch."""
    import random

    rng = random.Random(seed)
    times = grid_times(5, 5)
    rows = []
    for e in range(n_epochs):
        for _ in range(rng.randint(2, 6)):
            p, d = rng.sample(range(25), 2)
            rows.append((p, d, 1, 30.0 * e + rng.uniform(0, 29)))
    requests = make_requests(times, rows)
    epochs = []
    first = 0
    for e in range(n_epochs):
        last = first
        while last < len(rows) and rows[last][3] < 30.0 * (e + 1):
            last += 1
        vehicles = [VehicleState(vid=v, origin_stop=rng.randrange(25), t_ready=30.0 * (e + 1))
                    for v in range(n_vehicles)]
        epochs.append((30.0 * (e + 1), vehicles, list(range(first, last))))
        first = last
    return requests, times, epochs


def _decide(params: DispatchParams, requests, times, epochs, meddle=None):  # type: ignore[no-untyped-def]
    d = ColumnGenerationDispatcher(params)
    d.prepare(DayContext(requests, times, params))
    out = []
    for k, (t, vehicles, pending) in enumerate(epochs):
        if meddle is not None:
            meddle(k, d)
        res = d.dispatch(t_epoch=t, vehicles=vehicles, pending=pending)
        out.append((res.plans, res.assigned, res.stats.objective, res.stats.columns,
                    res.stats.cg_iterations, res.stats.status, res.stats.fallback_reason))
    d.close()
    return out


def _alone_and_shared(seed: int, n_epochs: int, n_vehicles: int, meddle=None,  # type: ignore[no-untyped-def]
                      processes: int = 2):
    """The epochs of :func:`_epochs` decided by one process, then by ``processes``
    (``meddle(k, dispatcher)`` before each epoch ``k`` of the second)."""
    params = DispatchParams(pricing=PricingParams(vehicles_per_request=3))
    requests, times, epochs = _epochs(seed=seed, n_epochs=n_epochs, n_vehicles=n_vehicles)
    one = _decide(params, requests, times, epochs)
    return one, _decide(with_processes(params, processes), requests, times, epochs, meddle)


@pytest.mark.parametrize("n", [2, 3])
def test_epochs_decided_by_n_processes_are_those_of_one(n: int) -> None:
    one, shared = _alone_and_shared(seed=7, n_epochs=6, n_vehicles=5, processes=n)
    assert sum(len(a[1]) for a in one) > 10  # requests were assigned
    assert one == shared


def _kill_worker(d: ColumnGenerationDispatcher) -> None:
    workers = d._workers
    assert workers is not None
    assert workers.alive
    for proc in workers.procs:
        proc.kill()
        proc.join()


def test_a_worker_gone_between_epochs_leaves_its_share_here() -> None:
    def meddle(k: int, d: ColumnGenerationDispatcher) -> None:
        if k == 2:
            _kill_worker(d)

    one, two = _alone_and_shared(seed=3, n_epochs=5, n_vehicles=4, meddle=meddle)
    reasons = [e[-1] for e in two]
    assert reasons[2].startswith(PRICED_HERE)  # recorded on the epoch it happened, once
    assert [r for k, r in enumerate(reasons) if k != 2] == ["", "", "", ""]
    # the same decisions, the record aside
    assert [e[:-1] for e in one] == [e[:-1] for e in two]


def test_a_worker_dying_during_a_pricing_round_leaves_its_share_here(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    calls = {"n": 0}
    send_price = shares.RemoteShare.send_price

    def dying(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        out = send_price(self, *args, **kwargs)
        if calls["n"] == 3:  # the worker has the round, and dies before it answers
            for proc in self.processes.procs:
                proc.kill()
                proc.join()
        return out

    monkeypatch.setattr(shares.RemoteShare, "send_price", dying)  # one process sends none
    one, two = _alone_and_shared(seed=5, n_epochs=4, n_vehicles=4)
    assert calls["n"] >= 3
    assert sum(e[-1].startswith(PRICED_HERE) for e in two) == 1
    assert [e[:-1] for e in one] == [e[:-1] for e in two]


def test_in_the_services_decision_process_the_share_is_priced_there_and_recorded() -> None:
    # the service's decision process is daemonic, and a daemonic process may not have
    # children: its dispatcher prices alone, decides the same, and says so
    from microtransit.service.decider import DecisionProcess

    params = DispatchParams(pricing=PricingParams(vehicles_per_request=3))
    requests, times, epochs = _epochs(seed=7, n_epochs=3, n_vehicles=3)
    one = _decide(params, requests, times, epochs)
    scenario = Scenario(dispatcher="cg", dispatch=with_processes(params, 2))
    proc = DecisionProcess(scenario, nice=0)
    try:
        assert proc.wait_ready(120)
        proc.call("prepare", day=DayContext(requests, times, scenario.dispatch))
        got = []
        for t, vehicles, pending in epochs:
            res = proc.call("dispatch", t_epoch=t, vehicles=vehicles, pending=pending)
            got.append((res.plans, res.assigned, res.stats.objective, res.stats.columns,
                        res.stats.cg_iterations, res.stats.status, res.stats.fallback_reason))
    finally:
        proc.close()
    first = next(k for k, e in enumerate(got) if e[5] != "empty")
    assert got[first][-1].startswith(PRICED_HERE)
    assert "daemonic" in got[first][-1]
    assert [e[:-1] for e in one] == [e[:-1] for e in got]


def test_close_stops_the_workers() -> None:
    params = with_processes(DispatchParams(), 2)
    requests, times, _ = _epochs(seed=1, n_epochs=1, n_vehicles=2)
    d = ColumnGenerationDispatcher(params)
    d.prepare(DayContext(requests, times, params))
    assert d._workers is not None
    procs = list(d._workers.procs)
    assert all(p.is_alive() for p in procs)
    d.close()
    assert d._workers is None
    assert not any(p.is_alive() for p in procs)


def test_a_copy_prices_alone_and_leaves_the_workers_their_day() -> None:
    # the service's quotes decide on a shallow copy of its dispatcher, prepared with a day
    # of their own (gofs/wait_time.py): the workers must keep the original's
    import copy
    import pickle

    requests, times, epochs = _epochs(seed=11, n_epochs=4, n_vehicles=4)  # as decided below

    def meddle(k: int, d: ColumnGenerationDispatcher) -> None:
        if k == 1:
            dry = copy.copy(d)
            assert dry._workers is None
            fewer = dataclasses.replace(requests, t_request=requests.t_request + 5.0)
            dry.prepare(DayContext(fewer, times, d.params))
            assert dry._workers is None
            t, vehicles, pending = epochs[k]
            dry.dispatch(t_epoch=t, vehicles=vehicles, pending=pending)
            assert d._workers is not None
            assert d._workers.alive
            restored = pickle.loads(pickle.dumps(d))
            assert restored._workers is None

    one, two = _alone_and_shared(seed=11, n_epochs=4, n_vehicles=4, meddle=meddle)
    assert one == two


def test_split_balances_by_weight() -> None:
    # by hand, the heaviest first: 9 -> share 0; 7 -> 1; 5 -> 1 (7 < 9); 4 -> 0 (9 < 12);
    # 1 -> 1 (12 < 13): 13 against 13
    assert split([5.0, 9.0, 1.0, 7.0, 4.0], 2) == [[1, 4], [0, 2, 3]]
    # equal totals: to the share with fewer vehicles, then the first (a first epoch, when
    # no vehicle has taken any time yet, is shared out evenly)
    assert split([0.0, 0.0, 0.0], 2) == [[0, 2], [1]]
    assert split([1.0, 2.0], 1) == [[0, 1]]
    assert split([3.0], 3) == [[0], [], []]


def test_processes_must_be_at_least_one() -> None:
    with pytest.raises(SettingError, match=r"dispatch\.pricing\.processes"):
        PricingParams(processes=0)
