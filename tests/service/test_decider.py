"""The decision process's pipe (``serve --decisions process``): a call sent without
waiting for its answer (the day's ``prepare``) is answered before the next call, and a
failure of it fails that next call, leaving no answer behind for the calls after it."""

from __future__ import annotations

import pytest

from microtransit.dispatch.types import DayContext
from microtransit.errors import MicrotransitError
from microtransit.service import Service, Store, sqlite_url
from microtransit.service.decider import DecisionProcess
from microtransit.zone.model import Zone

from .conftest import T0, grid_scenario


def test_a_failed_call_sent_ahead_fails_the_next_and_no_answer_is_left(
        grid: Zone, tmp_path) -> None:  # type: ignore[no-untyped-def]
    store = Store(sqlite_url(tmp_path / "svc"))
    svc = Service(grid, grid_scenario(), store)
    svc.submit({"pickup": {"stop": "s1"}, "dropoff": {"stop": "s14"}, "t_request": T0})
    svc.advance(T0 + 60.0)
    eng = svc.engine
    day = DayContext(eng.requests, eng.times, eng.params)
    worker = DecisionProcess(grid_scenario())
    try:
        assert worker.wait_ready()
        worker.send("prepare", day=day)  # fine: not waited for
        assert worker.call("prepare", day=day) is None  # reads both answers
        worker.send("prepare", day=None)  # fails in the child
        with pytest.raises(MicrotransitError, match="failed: AttributeError"):
            worker.call("prepare", day=day)
        assert worker._owed == 0
        assert worker.call("prepare", day=day) is None  # nothing stale in the pipe
        with pytest.raises(MicrotransitError, match="unknown decision call"):
            worker.call("decide")
        assert worker.call("prepare", day=day) is None
    finally:
        worker.close()
        store.close()
    assert not worker._proc.is_alive()
    with pytest.raises(MicrotransitError, match="ended"):
        worker.send("prepare", day=day)
