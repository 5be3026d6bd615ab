"""The epoch loop decides outside the service's lock (docs/service.md "How it decides"):
bookings, events and reads are answered while a decision is being made, and what
arrives meanwhile is handled as a simulated day handles requests arriving during an
epoch."""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import pandas as pd

from microtransit.service.core import PlanEnds
from microtransit.sim.run import make_dispatcher

from .conftest import T0, grid_scenario
from .test_api import assert_the_simulators_day, book, frames, service_of


class Gate:
    """The scenario's dispatcher, held at one epoch's decision until ``release`` is set."""

    def __init__(self, inner: Any, t_hold: float) -> None:
        self.inner = inner
        self.t_hold = t_hold
        self.entered = threading.Event()
        self.release = threading.Event()

    def prepare(self, day: Any) -> None:
        self.inner.prepare(day)

    def dispatch(self, *, t_epoch: float, vehicles: Any, pending: Any) -> Any:
        if t_epoch == self.t_hold:
            self.entered.set()
            assert self.release.wait(30), "the test never released the decision"
        return self.inner.dispatch(t_epoch=t_epoch, vehicles=vehicles, pending=pending)


def _held_day(tmp_path):  # type: ignore[no-untyped-def]
    """The held-decision days' scenario, first three requests, gate (holding the decision
    at T0 + 60) and store."""
    scenario = grid_scenario()
    rows = [(1, 14, T0 + 10.0), (5, 10, T0 + 20.0), (6, 9, T0 + 50.0)]
    return (scenario, rows, Gate(make_dispatcher(scenario), t_hold=T0 + 60),
            f"sqlite:///{tmp_path / 'held.sqlite'}")


def _booked(client, rows):  # type: ignore[no-untyped-def]
    """``client`` once each of ``rows`` is booked at its time."""
    for p, d, t in rows:
        client.post("/v1/clock/advance", json={"to": t})
        assert book(client, p, d, t).status_code == 201
    return client


def _restart_keeps(open_service, scenario, db, served) -> None:  # type: ignore[no-untyped-def]
    """A service restarted on the store ``db`` has the ``served`` day's frames."""
    again = open_service(scenario, db=db)
    for a, b in zip(served, frames(service_of(again).day_log()), strict=True):
        pd.testing.assert_frame_equal(a, b)


def test_calls_are_answered_during_a_decision_and_the_day_is_the_simulators(
        open_service, grid, tmp_path) -> None:  # type: ignore[no-untyped-def]
    scenario, rows, gate, db = _held_day(tmp_path)
    client = _booked(open_service(scenario, db=db, dispatcher=gate), rows)
    to = T0 + 75.0
    reply: dict[str, Any] = {}
    advancing = threading.Thread(target=lambda: reply.update(
        client.post("/v1/clock/advance", json={"to": to}).json()))
    advancing.start()
    assert gate.entered.wait(30)
    svc = service_of(client)
    # the decision of the epoch at T0 + 60 is under way: the API answers meanwhile
    t0 = time.perf_counter()
    late = book(client, 2, 13, T0 + 70)  # before the clock (it reads `to` already)
    assert late.status_code == 422
    assert late.json()["error"]["field"] == "t_request"
    r = client.post("/v1/requests", json={"pickup": {"stop": "s3"},
                                          "dropoff": {"stop": "s12"}})
    assert r.status_code == 201
    assert r.json()["id"] == 3
    assert client.get("/v1/requests/3").json()["status"] == "pending"
    assert client.post("/v1/vehicles/0/events", json={
        "type": "position", "t": T0 + 74, "lat": 33.7, "lon": -84.3}).status_code == 201
    assert client.get("/v1/state").status_code == 200
    answered_s = time.perf_counter() - t0
    assert advancing.is_alive()  # none of that waited for the decision
    assert svc.engine.n == 3  # the booking waits for the advance to be over
    gate.release.set()
    advancing.join(30)
    assert reply["t"] == to
    assert reply["open"] == 4
    assert svc.engine.n + len(svc.engine._added) == 4
    client.post("/v1/clock/advance", json={"to": T0 + 4 * 3600})
    assert svc.engine.finished
    # the simulator's day: the request booked during the decision arrives at `to`; and
    # a restart rebuilds that state from the journal
    _restart_keeps(open_service, scenario, db,
                   assert_the_simulators_day(svc, grid, scenario, [*rows, (3, 12, to)])[0])
    print(f"answered during the decision in {answered_s * 1000:.0f} ms")


def _plan_ends_settled() -> None:
    """Wait until the advance's plan ends of this part are brought up to date (its
    thread ``plan-ends`` runs while the decision is made)."""
    deadline = time.monotonic() + 30
    while any(t.name == "plan-ends" for t in threading.enumerate()):
        assert time.monotonic() < deadline, "the plan ends were never brought up to date"
        time.sleep(0.01)


def test_a_booking_during_an_epoch_part_is_taken_without_the_lock_as_if_after_it(
        open_service, grid, tmp_path) -> None:  # type: ignore[no-untyped-def]
    # while an epoch's part holds the service's lock (here the test holds it), a booking
    # for the clock's next decision is answered, quoted from the plans as they were
    # between the epoch's parts, and the engine takes it after the advance: the day is
    # the simulator's with the request arriving at the clock, and a restart gives it
    # back. A booking for a later decision time waits for the lock.
    scenario, rows, gate, db = _held_day(tmp_path)
    client = _booked(open_service(scenario, db=db, dispatcher=gate, commit="group"), rows)
    to = T0 + 75.0
    later = to + 2 * scenario.dispatch.epoch_s
    advancing = threading.Thread(target=lambda: client.post("/v1/clock/advance",
                                                            json={"to": to}))
    advancing.start()
    assert gate.entered.wait(30)
    _plan_ends_settled()
    svc = service_of(client)
    replies: list[Any] = []
    waited: list[Any] = []
    with svc.lock:  # an epoch's part under way
        ends = PlanEnds.of(svc.engine, svc._decision_time(to))
        expected = float(np.min(np.maximum(ends.end_t, ends.t_dec) + ends.rows[:, 3]))
        booking = threading.Thread(target=lambda: replies.extend(
            book(client, 3, 12, to, key="during") for _ in range(2)))
        booking.start()
        booking.join(30)
        assert not booking.is_alive(), "the booking waited for the service's lock"
        held = threading.Thread(target=lambda: waited.append(book(client, 2, 13, later)))
        held.start()
        held.join(0.5)
        assert held.is_alive()  # another decision time: it waits for the lock
        assert svc.engine.n == 3
    held.join(30)
    first, again = replies
    assert first.status_code == again.status_code == 201
    assert first.json() == again.json()  # the same booking, stored once
    assert first.json()["id"] == 3
    assert first.json()["quoted_pickup_s"] == max(expected, to)
    assert waited[0].status_code == 201
    assert waited[0].json()["id"] == 4
    gate.release.set()
    advancing.join(30)
    assert [i.body["request_id"] for i in svc.store.inputs() if i.kind == "request"] == [
        f"r{k}" for k in range(5)]
    client.post("/v1/clock/advance", json={"to": T0 + 4 * 3600})
    assert svc.engine.finished
    _restart_keeps(open_service, scenario, db, assert_the_simulators_day(
        svc, grid, scenario, [*rows, (3, 12, to), (2, 13, later)])[0])
