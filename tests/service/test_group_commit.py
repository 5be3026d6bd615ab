"""Group commit (``serve --commit group``, docs/service.md "Store"): concurrent calls'
inputs committed together, each answered once stored, in the journal in the order the
service applied them (a restart rebuilds the same state), idempotency keys once; a
failed commit fails its group and what came after, and the state is rebuilt."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient

from microtransit.service import Service, Store, create_app, sqlite_url
from microtransit.service.journal import CommitError
from microtransit.zone.model import Zone

from .conftest import T0, grid_scenario
from .test_api import frames

BOOKINGS_PER_THREAD = 8
THREADS = 6


def booking(k: int) -> dict[str, Any]:
    return {"pickup": {"stop": f"s{k % 16}"}, "dropoff": {"stop": f"s{(k * 7 + 3) % 16}"},
            "passengers": 1}


def slow_commits(store: Store, seconds: float) -> None:
    """Make each commit take ``seconds`` longer, so calls queue behind it."""
    inner = store.append_many

    def slow(rows: list[dict[str, Any]]) -> None:
        time.sleep(seconds)
        inner(rows)

    store.append_many = slow  # type: ignore[method-assign]


def journal(db: str) -> list[tuple[str, str | None, dict[str, Any], dict[str, Any]]]:
    """``(kind, idem_key, body, response)`` of every stored input, in sequence order."""
    engine = sa.create_engine(db.replace("postgresql://", "postgresql+psycopg://", 1))
    with engine.connect() as conn:
        rows = conn.execute(sa.text("select kind, idem_key, body, response from inputs "
                                    "order by seq")).all()
    engine.dispose()
    return [(k, i, json.loads(b), json.loads(r)) for k, i, b, r in rows]


def restarted_state(grid: Zone, db: str) -> tuple[dict[str, Any], Any]:
    """The state and day a fresh service rebuilds from the store."""
    store = Store(db)
    try:
        svc = Service(grid, grid_scenario(), store)
        return svc.state(), frames(svc.day_log())
    finally:
        store.close()


def test_concurrent_inputs_are_committed_together_in_the_order_applied(
        grid: Zone, store_url: str) -> None:
    store = Store(store_url)
    svc = Service(grid, grid_scenario(), store, commit="group")
    slow_commits(store, 0.02)
    replies: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    errors: list[BaseException] = []
    start = threading.Barrier(THREADS + 1)

    def rider(w: int) -> None:
        start.wait()
        try:
            for j in range(BOOKINGS_PER_THREAD):
                k = w * BOOKINGS_PER_THREAD + j
                # every fourth booking of an even thread is sent by the next thread too,
                # at about the same time, with the same key: one booking
                src = k - BOOKINGS_PER_THREAD if w % 2 and j % 4 == 0 else k
                got = svc.submit(booking(src), f"b{src}")
                replies.setdefault(f"b{src}", []).append(got)
                svc.event(w % 3, {"type": "position", "t": T0, "lat": 0.0, "lon": float(k)})
        except BaseException as exc:  # reported below
            errors.append(exc)

    def clock() -> None:
        start.wait()
        try:
            for e in range(1, 4):
                time.sleep(0.05)
                svc.advance(T0 + 30.0 * e)
        except BaseException as exc:
            errors.append(exc)

    workers = [threading.Thread(target=rider, args=(w,)) for w in range(THREADS)]
    workers.append(threading.Thread(target=clock))
    for t in workers:
        t.start()
    for t in workers:
        t.join(60)
    assert not errors, errors
    # commits held several inputs each
    assert svc.journal.committed == len(journal(store_url))
    assert svc.health()["commit"] == {"mode": "group", "inputs": svc.journal.committed,
                                      "commits": svc.journal.commits}
    assert svc.journal.commits < svc.journal.committed / 2, (svc.journal.commits,
                                                             svc.journal.committed)
    # a key sent twice at once is one booking with one reply
    for key, got in replies.items():
        assert all(g == got[0] for g in got), key
    ids = sorted(got[0][1]["id"] for got in replies.values())
    assert ids == list(range(len(replies)))
    rows = journal(store_url)
    keys = [k for kind, k, _b, _r in rows if kind == "request"]
    assert len(keys) == len(set(keys)) == len(replies)
    # the journal's order is the order of application: booking ids and each vehicle's
    # accepted count rise with the sequence number
    assert [r["id"] for kind, _k, _b, r in rows if kind == "request"] == ids
    for v in range(3):
        accepted = [r["accepted"] for kind, _k, b, r in rows
                    if kind == "event" and b["vehicle"] == v]
        assert accepted == list(range(1, len(accepted) + 1))
    assert [b["to"] for kind, _k, b, _r in rows if kind == "advance"] == [
        T0 + 30.0, T0 + 60.0, T0 + 90.0]
    # a restart rebuilds the same state and day
    state, day = svc.state(), frames(svc.day_log())
    store.close()
    again, day_again = restarted_state(grid, store_url)
    assert again == state
    for a, b in zip(day, day_again, strict=True):
        pd.testing.assert_frame_equal(a, b)


def test_a_failed_commit_fails_its_group_and_what_came_after(grid: Zone,
                                                              tmp_path: Path) -> None:
    db = sqlite_url(tmp_path / "svc")
    store = Store(db)
    svc = Service(grid, grid_scenario(), store, commit="group")
    assert svc.submit(booking(0), "first")[1]["id"] == 0  # committed alone
    inner = store.append_many
    calls = 0
    held = threading.Event()

    def flaky(rows: list[dict[str, Any]]) -> None:
        # the second commit waits until four more inputs queue behind it, commits; the
        # third (those four together) fails
        nonlocal calls
        calls += 1
        if calls == 1:
            held.set()
            deadline = time.monotonic() + 30
            while len(svc.journal._queue) < 4 and time.monotonic() < deadline:
                time.sleep(0.005)
            inner(rows)
        elif calls == 2:
            assert len(rows) == 4
            raise sa.exc.OperationalError("insert", {}, Exception("disk I/O error"))
        else:
            inner(rows)

    store.append_many = flaky  # type: ignore[method-assign]
    outcomes: dict[int, Any] = {}

    def book(k: int) -> None:
        try:
            outcomes[k] = svc.submit(booking(k), f"k{k}")
        except CommitError as exc:
            outcomes[k] = exc

    first = threading.Thread(target=book, args=(1,))
    first.start()
    assert held.wait(30)
    rest = [threading.Thread(target=book, args=(k,)) for k in range(2, 6)]
    for t in rest:
        t.start()
        time.sleep(0.02)  # applied in this order
    for t in [first, *rest]:
        t.join(60)
    assert outcomes[1] == (201, outcomes[1][1])
    assert outcomes[1][1]["id"] == 1
    assert all(isinstance(outcomes[k], CommitError) for k in range(2, 6)), outcomes
    # nothing of the failed group is kept: neither in the store nor in the state
    assert [b["request_id"] for kind, _k, b, _r in journal(db) if kind == "request"] == [
        "r0", "r1"]
    assert len(svc.riders) == 2
    assert store.by_key("request:k3") is None
    # the service goes on: a retry of a failed booking is a new booking, id 2
    status, reply = svc.submit(booking(3), "k3")
    assert (status, reply["id"]) == (201, 2)
    assert svc.submit(booking(3), "k3") == (status, reply)  # and once only
    state = svc.state()
    store.close()
    assert restarted_state(grid, db)[0] == state


def test_a_failed_commit_answers_503_and_keeps_nothing(grid: Zone, tmp_path: Path) -> None:
    # commit each (the default): the one call fails, the state is rebuilt
    store = Store(sqlite_url(tmp_path / "svc"))
    svc = Service(grid, grid_scenario(), store)
    inner = store.append_many
    calls = 0

    def once(rows: list[dict[str, Any]]) -> None:
        nonlocal calls
        calls += 1
        if calls == 1:
            raise sa.exc.OperationalError("insert", {}, Exception("database is locked"))
        inner(rows)

    store.append_many = once  # type: ignore[method-assign]
    with TestClient(create_app(svc)) as client:
        r = client.post("/v1/requests", json=booking(0), headers={"Idempotency-Key": "a"})
        assert r.status_code == 503, r.text
        assert r.headers["Retry-After"] == "1"
        assert "did not take" in r.json()["error"]["message"]
        assert client.get("/v1/requests/0").status_code == 404
        r = client.post("/v1/requests", json=booking(0), headers={"Idempotency-Key": "a"})
        assert r.status_code == 201
        assert r.json()["id"] == 0
    store.close()


def test_commit_is_checked(grid: Zone, tmp_path: Path) -> None:
    from microtransit.errors import InputError

    store = Store(sqlite_url(tmp_path / "svc"))
    with pytest.raises(InputError) as exc:
        Service(grid, grid_scenario(), store, commit="later")
    assert exc.value.field == "--commit"
    store.close()


def test_a_failed_rebuild_keeps_the_state_whole_and_refuses_calls_until_rebuilt(
        grid: Zone, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the store fails a commit, then cannot be read for the rebuild either: the state is
    # the one before (not half rebuilt), and every call is 503 until a rebuild succeeds
    from microtransit.service import core

    db = sqlite_url(tmp_path / "svc")
    store = Store(db)
    svc = Service(grid, grid_scenario(), store, commit="group")
    assert svc.submit(booking(0), "a")[0] == 201
    svc.advance(T0 + 60.0)
    before_engine, before_riders = svc.engine, svc.riders
    inner_append, inner_inputs = store.append_many, store.inputs
    down = {"append": 1, "inputs": 2}

    def append(rows: list[dict[str, Any]]) -> None:
        if down["append"]:
            down["append"] -= 1
            raise sa.exc.OperationalError("insert", {}, Exception("disk I/O error"))
        inner_append(rows)

    def inputs() -> Any:
        if down["inputs"]:
            down["inputs"] -= 1
            raise sa.exc.OperationalError("select", {}, Exception("unable to open file"))
        return inner_inputs()

    store.append_many = append  # type: ignore[method-assign]
    store.inputs = inputs  # type: ignore[method-assign]
    monkeypatch.setattr(core, "REBUILD_RETRY_S", 3600.0)
    with TestClient(create_app(svc)) as client:
        r = client.post("/v1/requests", json=booking(1), headers={"Idempotency-Key": "b"})
        assert r.status_code == 503, r.text
        assert "did not take" in r.json()["error"]["message"]
        assert down == {"append": 0, "inputs": 1}  # the rebuild was tried, and failed
        # all or nothing: the state before the failed rebuild, not an empty day
        assert svc.engine is before_engine
        assert svc.riders is before_riders
        # refused, reads included, until rebuilt: the state holds what the store does not
        for method, path, body in [("POST", "/v1/requests", booking(2)),
                                   ("GET", "/v1/requests/0", None),
                                   ("GET", "/v1/state", None), ("GET", "/v1/health", None),
                                   ("POST", "/v1/clock/advance", {"to": T0 + 90.0}),
                                   ("POST", "/v1/vehicles/0/events",
                                    {"type": "position", "t": T0, "lat": 0.0, "lon": 0.0})]:
            r = client.request(method, path, json=body)
            assert r.status_code == 503, (path, r.text)
            assert r.headers["Retry-After"] == "1"
            assert "rebuilding its state" in r.json()["error"]["message"]
        assert down["inputs"] == 1  # not retried before REBUILD_RETRY_S
        monkeypatch.setattr(core, "REBUILD_RETRY_S", 0.0)
        svc._retry_at = 0.0
        r = client.get("/v1/health")  # retried: fails once more, still refused
        assert r.status_code == 503
        assert down["inputs"] == 0
        r = client.post("/v1/requests", json=booking(1), headers={"Idempotency-Key": "b"})
        assert r.status_code == 201, r.text  # rebuilt: the failed booking never was
        assert r.json()["id"] == 1
        assert svc.engine is not before_engine
        assert client.get("/v1/health").status_code == 200
    state = svc.state()
    store.close()
    assert restarted_state(grid, db)[0] == state


def test_position_events_do_not_wait_for_the_services_lock(grid: Zone,
                                                           tmp_path: Path) -> None:
    # with group commit a position event takes the events' lock only: it is answered
    # while an epoch part (here: a thread holding the service's lock) runs; a booking waits
    db = sqlite_url(tmp_path / "svc")
    store = Store(db)
    svc = Service(grid, grid_scenario(), store, commit="group")
    svc.advance(T0 + 30.0)
    held, release = threading.Event(), threading.Event()

    def hold() -> None:
        with svc.lock:
            held.set()
            release.wait(30)

    holder = threading.Thread(target=hold)
    holder.start()
    assert held.wait(30)
    booked: dict[str, Any] = {}
    booker = threading.Thread(target=lambda: booked.update(r=svc.submit(booking(0))))
    try:
        for k in range(3):
            got = svc.event(1, {"type": "position", "t": T0 + k, "lat": 0.0, "lon": 0.5})
            assert got == (201, {"vehicle": 1, "accepted": k + 1})
        booker.start()
        time.sleep(0.2)
        assert booker.is_alive()  # the booking waits for the service's lock
        assert not booked
    finally:
        release.set()
        holder.join(30)
        booker.join(30)
    assert booked["r"][0] == 201
    assert [kind for kind, *_ in journal(db)] == ["advance", "event", "event", "event",
                                                  "request"]
    state = svc.state()
    store.close()
    assert restarted_state(grid, db)[0] == state
