"""The server's CPU per call of ``microtransit serve``, by kind of call (issue 22's load
budget): a vehicle's position, a booking, a health check, each measured alone.

Usage::

    python benchmarks/bench_serve_calls.py                  # nyc-midtown, 1,000 shuttles, SQLite
    python benchmarks/bench_serve_calls.py --db postgresql --calls 2000
    python benchmarks/bench_serve_calls.py --profile DIR    # py-spy flame data per phase

It starts ``microtransit serve`` on 127.0.0.1 as ``bench_serve.py`` does (nyc-midtown,
``--fleet VEHICLES``, the service preset, SFL III, the insertion dispatcher, virtual clock,
tokens on), books ``--warm`` rides and advances the clock ``--warm-epochs`` epochs so the
plans are busy, then, with the clock still, makes ``--calls`` calls of each kind, closed
loop on ``--connections`` connections (the lean client of ``raw_http.py``), and reads the
server's CPU seconds (``/proc``) before and after each phase. Every answer is checked
(status and body). Writes ``OUT.json`` and ``OUT.md``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_serve import free_port, issue_tokens, proc_cpu_s, start_postgres, stop_server
from raw_http import RawClient


def _cpu_self() -> float:
    me = resource.getrusage(resource.RUSAGE_SELF)
    return me.ru_utime + me.ru_stime


async def phase(client: RawClient, calls: list[tuple[str, str, Any, dict[str, str], int]],
                concurrency: int) -> tuple[float, list[float]]:
    """Make ``calls`` (method, path, body, headers, expected status), ``concurrency`` at
    a time; returns the wall seconds and each call's latency. Any other answer raises."""
    queue = list(reversed(calls))
    lat: list[float] = []

    async def worker() -> None:
        while queue:
            method, path, body, headers, want = queue.pop()
            t0 = time.perf_counter()
            r = await client.request(method, path, None if body is None
                                     else json.dumps(body).encode(), headers)
            lat.append(time.perf_counter() - t0)
            if r.status_code != want:
                raise AssertionError(f"{method} {path}: {r.status_code} {r.body[:300]!r}")
            r.json()

    t0 = time.perf_counter()
    await asyncio.gather(*(worker() for _ in range(concurrency)))
    return time.perf_counter() - t0, lat


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vehicles", type=int, default=1000)
    ap.add_argument("--calls", type=int, default=3000)
    ap.add_argument("--bookings", type=int, default=600)
    ap.add_argument("--warm", type=int, default=600, help="rides booked before measuring")
    ap.add_argument("--warm-epochs", type=int, default=4)
    ap.add_argument("--connections", type=int, default=16)
    ap.add_argument("--db", default="sqlite", choices=("sqlite", "postgresql"))
    ap.add_argument("--sqlite-synchronous", default="full", choices=("full", "normal"))
    ap.add_argument("--profile", type=Path, default=None,
                    help="write py-spy samples of each phase here")
    ap.add_argument("--server-env", action="append", default=[],
                    help="NAME=VALUE for the server process")
    ap.add_argument("--out", type=Path, default=Path("bench-serve-calls"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-serve-calls-") as tmp:
        result = measure(args, Path(tmp))
    print(markdown(result))
    args.out.with_suffix(".json").write_text(json.dumps(result, indent=1) + "\n")
    args.out.with_suffix(".md").write_text(markdown(result) + "\n")


def measure(args: argparse.Namespace, work: Path) -> dict[str, Any]:
    pg = None
    if args.db == "postgresql":
        pg, db = start_postgres(work / "pg")
    else:
        db = f"sqlite:///{work / 'svc' / 'service.sqlite'}"
    config = work / "scenario.toml"
    config.write_text(f'zone = "nyc-midtown"\nfleet = {args.vehicles}\nsfl = "III"\n'
                      'dispatcher = "insertion"\n[dispatch]\npreset = "service"\n')
    from microtransit.service.store import Store
    from microtransit.zone import load_zone

    Store(db).close()
    op, cars, riders = issue_tokens(db, args.vehicles, 100)
    port = free_port()
    log = (work / "serve.log").open("wb")
    env = dict(os.environ)
    env.update(kv.split("=", 1) for kv in args.server_env)
    server = subprocess.Popen(
        [sys.executable, "-m", "microtransit.cli", "serve", "--config", str(config),
         "--clock", "virtual", "--db", db, "--port", str(port), "--rate", "100000",
         "--burst", "100000",
         *(["--sqlite-synchronous", args.sqlite_synchronous] if args.db == "sqlite" else [])],
        stdout=subprocess.DEVNULL, stderr=log,
        start_new_session=True, env=env)
    stops = list(load_zone("nyc-midtown").stop_id)
    rng = random.Random(0)
    out: dict[str, Any] = {"db": args.db, "vehicles": args.vehicles, "phases": {},
                           "sqlite_synchronous": args.sqlite_synchronous}
    try:
        out["phases"] = asyncio.run(_run(args, port, server, op, cars, riders, stops, rng))
        out["load_avg_1min"] = os.getloadavg()[0]
    except Exception:
        print((work / "serve.log").read_text()[-3000:], file=sys.stderr)
        raise
    finally:
        stop_server(server)
        if pg is not None:
            pg.cleanup()
    return out


async def _run(args: argparse.Namespace, port: int, server: subprocess.Popen[bytes], op: str,
               cars: list[str], riders: list[str], stops: list[str], rng: random.Random,
               ) -> dict[str, Any]:
    client = RawClient("127.0.0.1", port, connections=args.connections, timeout=120.0)
    deadline = time.monotonic() + 300
    while True:
        if server.poll() is not None:
            raise RuntimeError("serve exited (its log follows)")
        try:
            if (await client.get("/v1/health")).status_code == 200:
                break
        except Exception:
            pass
        if time.monotonic() > deadline:
            raise RuntimeError("serve did not answer /v1/health in 300 s")
        await asyncio.sleep(0.5)
    oph = {"Authorization": f"Bearer {op}"}
    t = 6 * 3600.0

    def booking(k: int) -> tuple[str, str, Any, dict[str, str], int]:
        p, d = rng.sample(stops, 2)
        return ("POST", "/v1/requests", {"pickup": {"stop": p}, "dropoff": {"stop": d}},
                {"Authorization": f"Bearer {riders[k % len(riders)]}",
                 "Idempotency-Key": f"calls-{k}"}, 201)

    per_epoch = max(1, args.warm // max(1, args.warm_epochs))
    booked = 0
    for _ in range(args.warm_epochs):
        await phase(client, [booking(booked + k) for k in range(per_epoch)], args.connections)
        booked += per_epoch
        t += 30.0
        r = await client.post("/v1/clock/advance", json_body={"to": t}, headers=oph)
        assert r.status_code == 200, r.body
    kinds: dict[str, list[tuple[str, str, Any, dict[str, str], int]]] = {
        "POST /v1/vehicles/{id}/events (position)": [
            ("POST", f"/v1/vehicles/{k % len(cars)}/events",
             {"type": "position", "t": t, "lat": 40.75 + rng.random() * 0.01,
              "lon": -73.99 + rng.random() * 0.01},
             {"Authorization": f"Bearer {cars[k % len(cars)]}"}, 201)
            for k in range(args.calls)],
        "POST /v1/requests": [booking(booked + k) for k in range(args.bookings)],
        "GET /v1/health": [("GET", "/v1/health", None, {}, 200)
                           for _ in range(args.calls)],
    }
    phases: dict[str, dict[str, Any]] = {}
    for name, calls in kinds.items():
        spy = None
        if args.profile is not None:
            args.profile.mkdir(parents=True, exist_ok=True)
            slug = name.split()[1].strip("/").replace("/", "_").replace("{id}", "id")
            spy = subprocess.Popen(["py-spy", "record", "--pid", str(server.pid), "--format",
                                    "raw", "--rate", "250", "--nonblocking", "--output",
                                    str(args.profile / f"{slug}.txt")],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            await asyncio.sleep(1.0)
        cpu0, me0 = proc_cpu_s(server.pid), _cpu_self()
        wall, lat = await phase(client, calls, args.connections)
        cpu1, me1 = proc_cpu_s(server.pid), _cpu_self()
        if spy is not None:
            spy.send_signal(signal.SIGINT)
            spy.wait(timeout=60)
        lat.sort()
        phases[name] = {"calls": len(calls), "wall_s": wall,
                        "server_cpu_ms_per_call": 1000 * (cpu1 - cpu0) / len(calls),
                        "client_cpu_ms_per_call": 1000 * (me1 - me0) / len(calls),
                        "per_s": len(calls) / wall,
                        "p50_ms": 1000 * lat[len(lat) // 2],
                        "p99_ms": 1000 * lat[int(len(lat) * 0.99)]}
    await client.aclose()
    return phases


def markdown(r: dict[str, Any]) -> str:
    sync = f" synchronous {r['sqlite_synchronous']}" if r["db"] == "sqlite" else ""
    lines = [f"### {r['db']}{sync}, {r['vehicles']} vehicles, clock still (load average "
             f"{r.get('load_avg_1min', float('nan')):.1f})", "",
             "| call | calls | server CPU ms/call | client CPU ms/call | calls/s | p50 ms "
             "| p99 ms |", "|---|---|---|---|---|---|---|"]
    for name, p in r["phases"].items():
        lines.append(f"| {name} | {p['calls']} | {p['server_cpu_ms_per_call']:.2f} | "
                     f"{p['client_cpu_ms_per_call']:.2f} | {p['per_s']:.0f} | "
                     f"{p['p50_ms']:.1f} | {p['p99_ms']:.1f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
