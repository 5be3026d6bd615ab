"""``microtransit serve`` as a process: ready on 127.0.0.1, the store in its directory,
stopped at the end of the test whatever happens."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextmanager
def serving(args: list[str], *, timeout_s: float = 120.0) -> Iterator[str]:
    """Run ``microtransit serve ARGS --port P``; yields its URL once /v1/health answers."""
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "microtransit.cli", "serve", *args,
                             "--port", str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            if proc.poll() is not None:
                raise AssertionError(f"serve exited {proc.returncode}: {proc.stdout.read()}")  # type: ignore[union-attr]
            try:
                if httpx.get(f"{url}/v1/health", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                raise AssertionError("serve did not become ready")
            time.sleep(0.2)
        yield url
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        if proc.stdout is not None:
            proc.stdout.close()


def test_serve_belvedere_books_and_restarts(tmp_path: Path) -> None:
    args = ["--zone", "belvedere", "--fleet", "2", "--sfl", "II", "--dir", str(tmp_path)]
    with serving(args) as url:
        health = httpx.get(f"{url}/v1/health").json()
        assert health["zone"] == "belvedere"
        assert health["fleet"] == 2
        stops = [v["stop"] for v in httpx.get(f"{url}/v1/state").json()["vehicles"]]
        r = httpx.post(f"{url}/v1/requests", json={"pickup": {"stop": stops[0]},
                                                   "dropoff": {"stop": stops[1]}})
        assert r.status_code == 201, r.text
        httpx.post(f"{url}/v1/clock/advance", json={"to": 6 * 3600 + 600})
        before = httpx.get(f"{url}/v1/state").json()
    assert (tmp_path / "service.sqlite").exists()
    with serving(args) as url:  # killed above: the state comes back from the store
        assert httpx.get(f"{url}/v1/state").json() == before
        assert httpx.get(f"{url}/v1/requests/0").json()["status"] in ("assigned", "onboard",
                                                                      "completed")
