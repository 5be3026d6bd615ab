"""Benchmark the service: ``microtransit replay`` through ``microtransit serve`` against
``microtransit run`` on the same day, with SQLite and PostgreSQL stores.

For each case it writes the day's request file, simulates it in process (``run``), starts
``microtransit serve`` on 127.0.0.1 (``--clock virtual``), replays the file through it,
and compares the two: trips and legs with ``pandas.testing.assert_frame_equal`` (every
column, every row, exact floats), the epochs without ``solve_s``. It prints wall and CPU
times, the replay's call counts and API latency p50/p99 per kind, and the load average.

Usage::

    python benchmarks/bench_service.py                       # belvedere base day, SQLite
    python benchmarks/bench_service.py --case nyc --db both  # nyc-midtown morning, 100 shuttles
    python benchmarks/bench_service.py --json out.json
    python benchmarks/bench_service.py --acknowledge required  # drivers acknowledge (SFL I)
    python benchmarks/bench_service.py --rules --lookahead none  # prebooked rides, no-shows
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import signal
import socket
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pandas as pd

from microtransit.commands.serve import build_service_scenario
from microtransit.demand import load_demand, read_requests, write_requests
from microtransit.service.replay import replay
from microtransit.sim import simulate
from microtransit.zone import load_zone

#: name -> (zone, fleet, sfl, preset, day)
CASES: dict[str, tuple[str, int, str, str, str | None]] = {
    "belvedere": ("belvedere", 4, "I", "paper", None),
    "nyc": ("nyc-midtown", 100, "II", "service", "2013-01-03"),
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def start_postgres(where: Path) -> tuple[Any, str]:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="XDG_RUNTIME_DIR")
        import pgserver

        server = pgserver.get_server(where, cleanup_mode="delete")
    server.psql("CREATE DATABASE bench;")
    return server, str(server.get_uri("bench"))


def serve(args: list[str]) -> tuple[subprocess.Popen[bytes], str]:
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "microtransit.cli", "serve", *args,
                             "--clock", "virtual", "--port", str(port)])
    url = f"http://127.0.0.1:{port}"
    for _ in range(1200):
        try:
            if httpx.get(f"{url}/v1/health", timeout=5).status_code == 200:
                return proc, url
        except httpx.TransportError:
            time.sleep(0.25)
    proc.kill()
    raise RuntimeError("serve did not become ready")


#: epoch columns that follow the service's numbering of requests (by booking) rather than
#: the decisions, when rides are booked ahead (docs/service.md "Replay")
BY_NUMBERING = ["columns", "lp_iterations", "cg_iterations", "objective", "reassigned"]


def compare(run: Any, got: Any, *, prebooked: bool = False) -> str:
    pd.testing.assert_frame_equal(run.trips, got.trips)
    pd.testing.assert_frame_equal(run.legs, got.legs)
    drop = ["solve_s", *(BY_NUMBERING if prebooked else [])]
    pd.testing.assert_frame_equal(run.epochs.drop(columns=drop), got.epochs.drop(columns=drop))
    pd.testing.assert_frame_equal(run.responses, got.responses)
    but = f" (epochs without {', '.join(BY_NUMBERING)})" if prebooked else ""
    return (f"identical: {len(run.trips)} trips, {len(run.legs)} legs, {len(run.epochs)} "
            f"epochs{but}")


def with_rules(day_file: Path, start_s: float) -> None:
    """A third of the rides booked 20 to 40 min ahead, a quarter of the riders not there."""
    df = pd.read_csv(day_file)
    rng = np.random.default_rng(11)
    k = np.arange(len(df))
    ahead = np.maximum(start_s, df["t_request"] - rng.uniform(1200, 2400, len(df))).round(1)
    df["t_booked"] = np.where(k % 3 == 1, ahead, np.nan)
    df["no_show"] = k % 4 == 2
    df.to_csv(day_file, index=False)


def measure(case: str, dbs: list[str], work: Path, options: list[str] | None = None,
            rules: bool = False) -> list[dict[str, Any]]:
    zone_name, fleet, sfl, preset, day = CASES[case]
    scenario = build_service_scenario(zone_name, fleet, sfl, preset, None, None)
    if day is not None:
        scenario = scenario.replace(day=day)
    zone = load_zone(zone_name)
    day_file = work / f"{case}.csv"
    # the day `run` would simulate for this scenario, as a request file both sides read
    write_requests(load_demand(zone, ridership=1, day=day, seed=scenario.demand_seed_used),
                   zone, day_file)
    if rules:
        with_rules(day_file, scenario.service_window[0])
    demand = read_requests(day_file, zone, capacity=scenario.dispatch.capacity,
                           service=scenario.service_window)
    run_scenario = scenario.replace(day=None, requests_file=str(day_file))
    cpu0, t0 = time.process_time(), time.perf_counter()
    run = simulate(zone, demand, run_scenario)
    rows = [{"case": case, "what": "run", "requests": len(demand),
             "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - cpu0,
             "load": os.getloadavg()}]
    print(rows[-1], flush=True)
    serve_args = ["--zone", zone_name, "--fleet", str(fleet), "--sfl", sfl, "--preset", preset,
                  *(options or [])]
    for db in dbs:
        pg = None
        if db == "postgresql":
            pg, url_db = start_postgres(work / "pg")
            args = [*serve_args, "--db", url_db]
        else:
            args = [*serve_args, "--dir", str(work / f"svc-{case}")]
        proc, url = serve(args)
        try:
            ccpu0, cpu0, t0 = children_cpu_s(), time.process_time(), time.perf_counter()
            with httpx.Client(base_url=url, timeout=600) as http:
                out = replay(day_file, http, zone=zone)
            wall = time.perf_counter() - t0
            replay_cpu = time.process_time() - cpu0
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=60)
            if pg is not None:
                pg.cleanup()
        what = " ".join([db, *(options or [])])
        rows.append({"case": case, "what": f"replay ({what})", "requests": len(demand),
                     "wall_s": wall, "replay_cpu_s": replay_cpu,
                     "server_cpu_s": children_cpu_s() - ccpu0, "events": out.events,
                     "latency": out.latencies, "load": os.getloadavg(),
                     "same_as_run": compare(run, out.result, prebooked=rules)})
        print(json.dumps(rows[-1]), flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--case", choices=sorted(CASES), default="belvedere")
    ap.add_argument("--db", choices=("sqlite", "postgresql", "both"), default="sqlite")
    ap.add_argument("--json", help="write the rows as JSON here")
    ap.add_argument("--lookahead", choices=("epoch", "none"), help="serve's --lookahead")
    ap.add_argument("--acknowledge", choices=("off", "required"), help="serve's --acknowledge")
    ap.add_argument("--rules", action="store_true",
                    help="a third of the rides prebooked, a quarter no-shows (--lookahead none)")
    args = ap.parse_args()
    dbs = ["sqlite", "postgresql"] if args.db == "both" else [args.db]
    options = [x for name in ("lookahead", "acknowledge") if getattr(args, name)
               for x in (f"--{name}", getattr(args, name))]
    with tempfile.TemporaryDirectory(prefix="bench-service-") as tmp:
        rows = measure(args.case, dbs, Path(tmp), options, rules=args.rules)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
