"""Stopping the service (docs/service.md "Stopping"): ``Service.close`` and ``serve`` on
SIGTERM refuse new inputs, end an epoch's decision under way (its advance is stored: a
restart completes it), commit what is queued, end the decision process and close the
store; the state after a restart is that of a service never stopped."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from microtransit.service import Service, Store, sqlite_url
from microtransit.service.core import ServiceError
from microtransit.sim.run import make_dispatcher
from microtransit.zone.model import Zone

from .conftest import T0, grid_scenario
from .test_decide_unlocked import Gate
from .test_serve_cli import free_port

ROWS = [(1, 14, T0 + 10.0), (5, 10, T0 + 20.0), (6, 9, T0 + 50.0), (2, 13, T0 + 55.0)]
TO = T0 + 600.0


def booking(p: int, d: int, t: float) -> dict[str, Any]:
    return {"pickup": {"stop": f"s{p}"}, "dropoff": {"stop": f"s{d}"}, "t_request": t}


def fed(svc: Service) -> None:
    """The day's bookings, each when the clock reaches it."""
    for p, d, t in ROWS:
        svc.advance(t)
        assert svc.submit(booking(p, d, t))[0] == 201


def reference(grid: Zone, tmp_path: Path) -> dict[str, Any]:
    """The state of a service fed the same day and advanced to ``TO``, never stopped."""
    store = Store(sqlite_url(tmp_path / "reference"))
    try:
        svc = Service(grid, grid_scenario(), store)
        fed(svc)
        svc.advance(TO)
        return svc.state()
    finally:
        store.close()


def restarted(grid: Zone, db: str) -> dict[str, Any]:
    store = Store(db)
    try:
        return Service(grid, grid_scenario(), store).state()
    finally:
        store.close()


def advance_in_thread(svc: Service) -> tuple[threading.Thread, dict[str, Any]]:
    """An advance to ``TO`` started in a thread; its reply or ServiceError lands in the dict."""
    outcome: dict[str, Any] = {}

    def advance() -> None:
        try:
            outcome["reply"] = svc.advance(TO)
        except ServiceError as exc:
            outcome["error"] = exc

    advancing = threading.Thread(target=advance)
    advancing.start()
    return advancing, outcome


def test_close_during_a_decision_in_this_process_waits_then_refuses(
        grid: Zone, tmp_path: Path) -> None:
    db = sqlite_url(tmp_path / "svc")
    store = Store(db)
    gate = Gate(make_dispatcher(grid_scenario()), t_hold=T0 + 60.0)
    svc = Service(grid, grid_scenario(), store, dispatcher=gate)
    fed(svc)
    advancing, outcome = advance_in_thread(svc)
    assert gate.entered.wait(30)
    t0 = time.monotonic()
    svc.close(wait_s=0.3)  # the decision in this process cannot be ended: waited for
    assert 0.3 <= time.monotonic() - t0 < 10
    with pytest.raises(ServiceError) as refused:
        svc.submit(booking(3, 12, TO))
    assert refused.value.status == 503
    assert "stopping" in str(refused.value)
    assert svc.state()["t"] == TO  # reads go on
    gate.release.set()
    advancing.join(30)
    assert outcome["error"].status == 503  # stopped after the part under way
    assert "a restart completes" in str(outcome["error"])
    store.close()
    assert restarted(grid, db) == reference(grid, tmp_path)


def test_close_ends_a_decision_under_way_in_the_decision_process(
        grid: Zone, tmp_path: Path) -> None:
    db = sqlite_url(tmp_path / "svc")
    store = Store(db)
    svc = Service(grid, grid_scenario(), store, decisions="process")
    fed(svc)
    child = svc.decider._proc  # type: ignore[union-attr]
    assert child.pid is not None
    os.kill(child.pid, signal.SIGSTOP)  # the next decision never comes back by itself
    advancing, outcome = advance_in_thread(svc)
    deadline = time.monotonic() + 30
    while not svc.decider._lock.locked():  # type: ignore[union-attr]
        assert time.monotonic() < deadline, "the advance never called the decision process"
        time.sleep(0.01)
    t0 = time.monotonic()
    svc.close()
    assert time.monotonic() - t0 < 10  # ended, not waited for
    advancing.join(30)
    assert not advancing.is_alive()
    assert outcome["error"].status == 503, outcome
    assert not child.is_alive()
    store.close()
    assert restarted(grid, db) == reference(grid, tmp_path)


def children(pid: int) -> list[int]:
    """The process ids whose parent is ``pid``."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


def test_serve_stops_cleanly_on_sigterm(tmp_path: Path) -> None:
    # a real `serve` on 127.0.0.1, its decisions in a process: SIGTERM while an advance's
    # decision is under way answers that advance 503, ends the decision process, closes
    # the store (SQLite's write-ahead log checkpointed and removed) and exits 0
    args = ["--zone", "belvedere", "--fleet", "3", "--sfl", "II", "--dir", str(tmp_path),
            "--decisions", "process"]
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "microtransit.cli", "serve", *args,
                             "--port", str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            assert proc.poll() is None, proc.stdout.read()  # type: ignore[union-attr]
            try:
                if httpx.get(f"{url}/v1/health", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            assert time.monotonic() < deadline, "serve did not become ready"
            time.sleep(0.2)
        stops = [v["stop"] for v in httpx.get(f"{url}/v1/state").json()["vehicles"]]
        for k in range(3):
            r = httpx.post(f"{url}/v1/requests", json={
                "pickup": {"stop": stops[k % 3]}, "dropoff": {"stop": stops[(k + 1) % 3]}})
            assert r.status_code == 201, r.text
        assert httpx.post(f"{url}/v1/clock/advance", json={"to": T0 + 300}).status_code == 200
        r = httpx.post(f"{url}/v1/requests", json={"pickup": {"stop": stops[0]},
                                                   "dropoff": {"stop": stops[2]}})
        assert r.status_code == 201
        kids = children(proc.pid)
        decider = [k for k in kids if "spawn_main" in Path(f"/proc/{k}/cmdline").read_text()]
        assert len(decider) == 1, kids
        os.kill(decider[0], signal.SIGSTOP)  # holds the next decision
        reply: dict[str, Any] = {}
        advancing = threading.Thread(target=lambda: reply.update(r=httpx.post(
            f"{url}/v1/clock/advance", json={"to": T0 + 3600}, timeout=60)))
        advancing.start()
        time.sleep(1.0)
        assert advancing.is_alive()  # waiting for the held decision
        os.kill(proc.pid, signal.SIGTERM)
        t0 = time.monotonic()
        out, _ = proc.communicate(timeout=30)
        assert time.monotonic() - t0 < 15
        advancing.join(30)
        assert proc.returncode == 0, out
        assert "stopped (SIGTERM)" in out, out
        assert "Traceback" not in out, out
        assert reply["r"].status_code == 503, reply["r"].text
        assert "a restart completes" in reply["r"].json()["error"]["message"]
        assert not Path(f"/proc/{decider[0]}").exists()
        assert (tmp_path / "service.sqlite").exists()
        assert not (tmp_path / "service.sqlite-wal").exists()  # closed: checkpointed
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
        if proc.stdout is not None:
            proc.stdout.close()
    # the restart completes the advance: as a service never stopped
    from microtransit.commands.serve import build_service_scenario
    from microtransit.zone import load_zone

    scenario = build_service_scenario("belvedere", 3, "II", None, None, None)
    zone = load_zone("belvedere")
    db = sqlite_url(tmp_path)
    store = Store(db)
    try:
        again = Service(zone, scenario, store)
        assert again.now == T0 + 3600
        got = again.state()
    finally:
        store.close()
    import sqlalchemy as sa

    engine = sa.create_engine(db)
    with engine.connect() as conn:
        inputs = conn.execute(sa.text("select kind, body from inputs order by seq")).all()
    engine.dispose()
    ref_store = Store(sqlite_url(tmp_path / "reference"))
    try:
        ref = Service(zone, scenario, ref_store)
        import json

        for kind, body in inputs:
            data = json.loads(body)
            if kind == "advance":
                ref.advance(data["to"])
            else:
                assert ref.submit({"pickup": {"stop": zone.stop_id[data["pickup"]]},
                                   "dropoff": {"stop": zone.stop_id[data["dropoff"]]},
                                   "t_request": data["t_request"]})[0] == 201
        assert ref.state() == got
    finally:
        ref_store.close()
