"""``kill -9`` of the service at many moments of a replayed day, some inside a decision:
the replay completes through the restarts, nothing acknowledged is lost or applied twice,
and the trips equal those of the uninterrupted run (docs/service.md "Reliability")."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pandas as pd
import pytest

from microtransit.commands.serve import build_service_scenario
from microtransit.demand import read_requests
from microtransit.service.core import KILL_ENV
from microtransit.service.replay import replay
from microtransit.service.store import Store, sqlite_url
from microtransit.sim import simulate
from microtransit.zone import load_zone

from .test_serve_cli import free_port

ZONE = Path(__file__).resolve().parents[2] / "examples" / "my-zone" / "my-zone.toml"


def kill_plan(rng: random.Random) -> list[str | None]:
    """Where each server life dies: inside a decision (solved, not committed; committed,
    not applied), after an input is journalled but before its reply, after an advance is
    journalled but before its epochs ran, or (None) at a random moment from outside."""
    plan: list[str | None] = []
    for k in range(6):
        plan += [f"solved:{1 + k % 2}", f"recorded:{1 + k % 2}",
                 f"committed:{rng.randint(1, 25)}", None]
    plan[8:8] = [f"advance:{rng.randint(1, 15)}", f"advance:{rng.randint(1, 15)}"]
    return plan


@pytest.mark.slow
def test_kill_9_during_a_replayed_day(tmp_path: Path) -> None:
    zone = load_zone(str(ZONE))
    rng = np.random.default_rng(4)
    # a day long enough that every planned kill point is reached before it ends, however
    # fast the machine replays it (30 and 80 requests over 1-2 h were not, on a quiet one)
    n = 160
    pairs = [rng.choice(zone.n_stops, size=2, replace=False) for _ in range(n)]
    day = tmp_path / "day.csv"
    pd.DataFrame({"request_id": [f"k{k:02d}" for k in range(n)],
                  "user_id": [f"u{k}" for k in range(n)], "passengers": 1,
                  "pickup_stop": [zone.stop_id[p] for p, _ in pairs],
                  "dropoff_stop": [zone.stop_id[d] for _, d in pairs],
                  "t_request": np.sort(np.round(rng.uniform(21600, 36000, n), 1))},
                 ).to_csv(day, index=False)
    port = free_port()
    args = [sys.executable, "-m", "microtransit.cli", "serve", "--zone", str(ZONE),
            "--fleet", "3", "--sfl", "II", "--dir", str(tmp_path / "svc"), "--port", str(port)]
    plan = kill_plan(random.Random(7))
    outcome: dict[str, Any] = {}

    def drive() -> None:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=120) as http:
            try:
                outcome["replay"] = replay(day, http, out_dir=tmp_path / "run", zone=zone,
                                           retry_s=600)
            except BaseException as exc:  # reported below
                outcome["error"] = exc

    lives: list[tuple[str | None, int | None]] = []
    proc: subprocess.Popen[bytes] | None = None
    driver = threading.Thread(target=drive, daemon=True)
    try:
        deadline = time.monotonic() + 1800
        while True:
            point = plan[len(lives)] if len(lives) < len(plan) else None
            env = dict(os.environ)
            env.pop(KILL_ENV, None)
            if point is not None:
                env[KILL_ENV] = point
            proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)
            if not driver.is_alive() and "replay" not in outcome:
                driver.start()
            started = time.monotonic()
            kill_after = random.Random(len(lives)).uniform(1.0, 3.0)
            while proc.poll() is None and driver.is_alive():
                if (point is None and len(lives) < len(plan)
                        and time.monotonic() - started > kill_after):
                    proc.send_signal(signal.SIGKILL)
                time.sleep(0.05)
                assert time.monotonic() < deadline, "the replay did not finish"
            if not driver.is_alive():
                break
            proc.wait()
            lives.append((point, proc.returncode))
    finally:
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
    driver.join(timeout=5)
    if "error" in outcome:  # what the journal holds, for the failure's message
        store = Store(sqlite_url(tmp_path / "svc"))
        kinds = [(i.seq, i.kind, i.body) for i in store.inputs() if i.kind != "advance"]
        store.close()
        raise AssertionError(f"{outcome['error']}; lives {lives}; journal {kinds}")
    kills = [life for life in lives if life[1] == -signal.SIGKILL]
    inside = [p for p, _ in kills if p is not None and p.split(":")[0] in ("solved", "recorded")]
    assert len(kills) >= 20, lives
    assert len(inside) >= 6, lives
    print(f"kill -9: {len(kills)} kills ({len(inside)} inside a decision): {lives}")

    scenario = build_service_scenario(str(ZONE), 3, "II", None, None, None)
    demand = read_requests(day, zone, capacity=scenario.dispatch.capacity,
                           service=scenario.service_window)
    run = simulate(zone, demand, scenario)
    got = outcome["replay"].result
    pd.testing.assert_frame_equal(run.trips, got.trips)
    pd.testing.assert_frame_equal(run.legs, got.legs)
    # the journal: each booking once, each reported boarding and alighting once
    store = Store(sqlite_url(tmp_path / "svc"))
    inputs = store.inputs()
    store.close()
    booked = [i.body["request_id"] for i in inputs if i.kind == "request"]
    assert booked == list(demand.request_id)
    events = [(i.body["vehicle"], i.body["type"], i.body.get("request"))
              for i in inputs if i.kind == "event" and "request" in i.body]
    assert len(events) == len(set(events)) == 2 * n
