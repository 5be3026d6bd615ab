"""Load on ``microtransit serve`` (issue 22): vehicles posting positions and riders booking,
while the epoch loop dispatches a large fleet; SQLite and PostgreSQL stores.

Usage::

    python benchmarks/bench_serve.py                      # 1,000 vehicles, 20 bookings/s, 10 min
    python benchmarks/bench_serve.py --minutes 2 --db sqlite --out bench-serve
    python benchmarks/bench_serve.py --vehicles 200 --bookings 5 --minutes 1   # a quick look

It starts ``microtransit serve`` on 127.0.0.1 (nyc-midtown, ``--fleet VEHICLES``, the
service preset, SFL III, virtual clock, tokens on), issues one vehicle token per vehicle,
some rider tokens and an operator token, then for ``--minutes`` of wall clock, open loop
(each call at its planned time, whatever the replies before it):

- every vehicle posts a ``position`` event every ``--period`` seconds (1,000 vehicles every
  5 s: 200 a second), spread evenly;
- riders book ``--bookings`` rides a second (random stops of the zone, an idempotency key
  each; one in fifty is sent twice, as a client retrying would);
- the operator advances the clock one epoch for every epoch of wall clock (the epoch loop
  of a service on the wall clock, measured from outside: the advance's reply comes once
  the epoch is decided and journalled).

Every call is bounded (``--timeout``) and counted. At the end the store is read directly:
the bookings and events it holds against those acknowledged (201), so a lost or
duplicated one shows. ``--record-epochs PKL`` then records what each epoch gave the
dispatcher (:func:`replay_epochs.from_store`), for ``replay_epochs.py replay``. Writes
``OUT.json`` and ``OUT.md``: per endpoint the count,
throughput, p50 / p99 / max latency and refusals; the epoch decisions (count, mean, p95,
max, and how many took longer than the epoch); losses; the server's and this client's CPU
seconds; the load average (2 cores: above 2 means other jobs competed).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing
import os
import random
import resource
import signal
import socket
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import sqlalchemy as sa

from raw_http import HTTPError, RawClient, Response

START_S = 6 * 3600.0
EPOCH_S = 30.0
RETRY_EVERY = 50
#: calls slower than this (seconds) are listed by when they were sent, against the advances
SLOW_S = 0.1


def stop_server(server: subprocess.Popen[Any]) -> None:
    """Stop the server's process group: SIGTERM, then SIGKILL after 30 s."""
    os.killpg(server.pid, signal.SIGTERM)
    try:
        server.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(server.pid, signal.SIGKILL)
        server.wait()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def proc_cpu_s(pid: int) -> float:
    """User + system CPU seconds of a running process and its running children (the
    decision process of ``serve --decisions process``), from Linux's /proc."""
    total, parents = 0.0, {pid}
    stats = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stats[int(entry.name)] = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:  # gone meanwhile
                continue
    grew = True
    while grew:  # every descendant of ``pid``
        grew = False
        for p, fields in stats.items():
            if p not in parents and int(fields[1]) in parents:
                parents.add(p)
                grew = True
    for p in parents:
        if p in stats:
            total += (int(stats[p][11]) + int(stats[p][12])) / os.sysconf("SC_CLK_TCK")
    return total


def start_postgres(where: Path) -> tuple[Any, str]:
    import pgserver

    server = pgserver.get_server(where, cleanup_mode="delete")
    server.psql("CREATE DATABASE bench;")
    return server, str(server.get_uri("bench"))


def issue_tokens(db: str, vehicles: int, riders: int) -> tuple[str, list[str], list[str]]:
    """Operator, vehicle and rider tokens, issued in this process (one store session:
    ``serve token add`` once per token would take a process start each)."""
    from microtransit.service.auth import Tokens
    from microtransit.service.store import Store

    store = Store(db)
    try:
        t = Tokens(store)
        op = t.add("operator", label="bench")[1]
        cars = [t.add("vehicle", vehicle=v, label="bench")[1] for v in range(vehicles)]
        people = [t.add("rider", label="bench")[1] for _ in range(riders)]
    finally:
        store.close()
    return op, cars, people


class Recorder:
    """Latencies and statuses per endpoint."""

    def __init__(self) -> None:
        self.lat: dict[str, list[float]] = {}
        self.status: dict[str, dict[str, int]] = {}

    def add(self, name: str, seconds: float, status: int | str) -> None:
        self.lat.setdefault(name, []).append(seconds)
        bucket = self.status.setdefault(name, {})
        bucket[str(status)] = bucket.get(str(status), 0) + 1

    def table(self, wall_s: float) -> dict[str, dict[str, Any]]:
        out = {}
        for name, xs in sorted(self.lat.items()):
            a = np.asarray(xs) * 1000.0
            out[name] = {"count": len(xs), "per_s": len(xs) / wall_s,
                         "p50_ms": float(np.percentile(a, 50)),
                         "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max()),
                         "status": self.status[name]}
        return out


def build_plan(n_cars: int, args: argparse.Namespace, share: int = 0, shares: int = 1,
               ) -> list[tuple[float, int, int]]:
    """Every call of the run, ``(seconds from the start, kind, index)`` in time order:
    kind 0 a vehicle's position, 1 a booking, 2 a clock advance; of ``shares`` client
    processes, the calls of ``share``: its vehicles and bookings (index modulo
    ``shares``), and the clock for share 0."""
    end = args.minutes * 60.0
    plan: list[tuple[float, int, int]] = []
    for cycle in range(int(end / args.period) + 1):
        for v in range(n_cars):
            t = cycle * args.period + v * args.period / n_cars
            if t < end:
                plan.append((t, 0, v))
    plan += [(k / args.bookings, 1, k) for k in range(int(end * args.bookings))]
    plan += [((e + 1) * EPOCH_S, 2, e) for e in range(int(end / EPOCH_S))]
    plan = [c for c in plan if (c[2] % shares == share if c[1] != 2 else share == 0)]
    plan.sort()
    return plan


class Load:
    """One open-loop run against a served day: the calls of :func:`build_plan`, each at
    its time, their latencies and statuses, and what the server acknowledged."""

    def __init__(self, http: RawClient, clock_http: RawClient, op: str,
                 cars: list[str], riders: list[str], stops: list[str], seed: int) -> None:
        self.http, self.op, self.cars, self.riders, self.stops = http, op, cars, riders, stops
        self.clock_http = clock_http
        self.rec = Recorder()
        self.t = START_S  # the service's clock, as last advanced
        self.acked: dict[str, int] = {}  # idempotency key -> request id
        self.events_acked = [0] * len(cars)
        self.epochs: list[float] = []
        self.rng = random.Random(seed)
        self.queued = Recorder()  # from the planned time to the reply (client queue too)
        self.t0 = time.perf_counter()  # the plan's start (set by run_load)
        self.slow: list[tuple[float, float]] = []  # (sent, seconds) of calls over SLOW_S
        # (sent, seconds, endpoint) of every call but the clock's, to split by advances
        self.sent: list[tuple[float, float, str]] = []
        self.advances: list[tuple[float, float]] = []  # (sent, answered) of each advance

    async def call(self, name: str, path: str, tok: str, body: dict[str, Any],
                   key: str | None = None, *, http: RawClient | None = None,
                   ) -> Response | None:
        headers = {"Authorization": f"Bearer {tok}"}
        if key is not None:
            headers["Idempotency-Key"] = key
        client = http or self.http
        planned = time.perf_counter()
        async with client.slot():  # waiting for a free connection is the client's queue
            t0 = time.perf_counter()
            try:
                r: Response | None = await client.send("POST", path, json.dumps(body).encode(),
                                                       headers)
                status: int | str = r.status_code  # type: ignore[union-attr]
            except HTTPError as exc:
                r, status = None, type(exc.__cause__ or exc).__name__
            t1 = time.perf_counter()
        self.rec.add(name, t1 - t0, status)
        self.queued.add(name, t1 - planned, status)
        if name != "POST /v1/clock/advance":
            self.sent.append((t0 - self.t0, t1 - t0, name))
            if t1 - t0 > SLOW_S:
                self.slow.append((t0 - self.t0, t1 - t0))
        return r

    async def position(self, v: int) -> None:
        r = await self.call("POST /v1/vehicles/{id}/events", f"/v1/vehicles/{v}/events",
                            self.cars[v], {"type": "position", "t": self.t,
                                           "lat": 40.75 + self.rng.random() * 0.01,
                                           "lon": -73.99 + self.rng.random() * 0.01})
        if r is not None and r.status_code == 201:
            if r.json()["vehicle"] != v:
                raise AssertionError(f"vehicle {v}'s event answered as {r.body!r}")
            self.events_acked[v] += 1

    async def book(self, k: int) -> None:
        p, d = self.rng.sample(self.stops, 2)
        key = f"bench-{k}"
        body = {"pickup": {"stop": p}, "dropoff": {"stop": d}, "passengers": 1}
        for _ in range(2 if k % RETRY_EVERY == 0 else 1):  # a client retrying, now and then
            r = await self.call("POST /v1/requests", "/v1/requests",
                                self.riders[k % len(self.riders)], body, key)
            if r is not None and r.status_code == 201:
                rid = int(r.json()["id"])
                if self.acked.setdefault(key, rid) != rid:
                    raise AssertionError(f"{key}: two ids {self.acked[key]} and {rid}")

    async def advance(self) -> None:
        t = self.t + EPOCH_S
        t0 = time.perf_counter()
        # the epoch loop has a connection of its own: it never waits behind the load
        r = await self.call("POST /v1/clock/advance", "/v1/clock/advance", self.op, {"to": t},
                            http=self.clock_http)
        if r is not None and r.status_code == 200:
            self.t = t
            self.epochs.append(time.perf_counter() - t0)
            self.advances.append((t0 - self.t0, time.perf_counter() - self.t0))


async def run_load(url: str, op: str, cars: list[str], riders: list[str], stops: list[str],
                   args: argparse.Namespace, share: int = 0, shares: int = 1,
                   t_start_wall: float | None = None) -> dict[str, Any]:
    """Play the plan (``share`` of ``shares``) against ``url``, starting at
    ``t_start_wall`` (``time.time()``; default now); what it measured."""
    tasks: set[asyncio.Future[None]] = set()
    host, port = url.removeprefix("http://").rsplit(":", 1)
    http = RawClient(host, int(port), connections=args.connections, timeout=args.timeout)
    clock_http = RawClient(host, int(port), connections=1, timeout=args.timeout)
    try:
        load = Load(http, clock_http, op, cars, riders, stops, args.seed + share)
        plan = build_plan(len(cars), args, share, shares)
        loop = asyncio.get_running_loop()
        t_start = loop.time() + (0.0 if t_start_wall is None
                                 else max(0.0, t_start_wall - time.time()))
        load.t0 = time.perf_counter() + (t_start - loop.time())
        late = 0
        for t, kind, idx in plan:
            delay = t_start + t - loop.time()
            if delay > 0:
                await asyncio.sleep(delay)
            elif delay < -0.05:
                late += 1
            coro = (load.position(idx) if kind == 0 else load.book(idx) if kind == 1
                    else load.advance())
            task = asyncio.ensure_future(coro)
            tasks.add(task)
            task.add_done_callback(tasks.discard)
        if tasks:
            await asyncio.wait(tasks, timeout=args.timeout * 2)
        wall = loop.time() - t_start
        for waiting in list(tasks):  # still waiting after that: counted as not answered
            waiting.cancel()
        unanswered = len(tasks)
    finally:
        await http.aclose()
        await clock_http.aclose()
    return {"rec": load.rec, "queued": load.queued, "wall_s": wall, "acked": load.acked,
            "events_acked": load.events_acked, "epochs_s": load.epochs,
            "late_launches": late, "planned": len(plan), "unanswered": unanswered,
            "slow": load.slow, "sent": load.sent, "advances": load.advances}


def load_share(url: str, op: str, cars: list[str], riders: list[str], stops: list[str],
               args: argparse.Namespace, share: int, shares: int,
               t_start_wall: float) -> dict[str, Any]:
    """One client process's part of the load, with its own CPU seconds."""
    me0 = resource.getrusage(resource.RUSAGE_SELF)
    got = asyncio.run(run_load(url, op, cars, riders, stops, args, share, shares,
                               t_start_wall))
    me1 = resource.getrusage(resource.RUSAGE_SELF)
    got["cpu_s"] = (me1.ru_utime - me0.ru_utime) + (me1.ru_stime - me0.ru_stime)
    return got


def merge_shares(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """The client processes' measurements as one."""
    rec, queued = Recorder(), Recorder()
    for part in parts:
        for mine, theirs in ((rec, part["rec"]), (queued, part["queued"])):
            for name, xs in theirs.lat.items():
                mine.lat.setdefault(name, []).extend(xs)
                bucket = mine.status.setdefault(name, {})
                for k, v in theirs.status[name].items():
                    bucket[k] = bucket.get(k, 0) + v
    acked: dict[str, int] = {}
    for part in parts:
        acked.update(part["acked"])
    events = [sum(col) for col in zip(*(p["events_acked"] for p in parts), strict=True)]
    return {"rec": rec, "queued": queued, "wall_s": max(p["wall_s"] for p in parts),
            "acked": acked, "events_acked": events,
            "epochs_s": [x for p in parts for x in p["epochs_s"]],
            "late_launches": sum(p["late_launches"] for p in parts),
            "planned": sum(p["planned"] for p in parts),
            "unanswered": sum(p["unanswered"] for p in parts),
            "slow": [x for p in parts for x in p["slow"]],
            "sent": [x for p in parts for x in p["sent"]],
            "advances": [x for p in parts for x in p["advances"]],
            "cpu_s": sum(p["cpu_s"] for p in parts)}


def count_store(db: str) -> dict[str, Any]:
    """Bookings and events as the store holds them (read directly)."""
    engine = sa.create_engine(db.replace("postgresql://", "postgresql+psycopg://", 1)
                              if db.startswith("postgresql://") else db)
    with engine.connect() as conn:
        rows = conn.execute(sa.text("select kind, idem_key, body from inputs")).all()
        decided = conn.execute(sa.text("select t_epoch, payload from decisions "
                                       "where kind = 'dispatch' order by t_epoch")).all()
    engine.dispose()
    # each dispatch decision's own time (the engine's solve_s), as the store recorded it
    solve = [float(json.loads(p)["stats"]["solve_s"]) for _t, p in decided]
    keys = [r[1] for r in rows if r[0] == "request" and r[1] is not None]
    per_vehicle: dict[int, int] = {}
    for kind, _key, body in rows:
        if kind == "event":
            v = int(json.loads(body)["vehicle"])
            per_vehicle[v] = per_vehicle.get(v, 0) + 1
    return {"requests": sum(r[0] == "request" for r in rows), "request_keys": keys,
            "events": per_vehicle, "dispatch_solve_s": solve}


def measure(db_kind: str, args: argparse.Namespace, work: Path) -> dict[str, Any]:
    pg = None
    if db_kind == "postgresql":
        pg, db = start_postgres(work / "pg")
    else:
        db = f"sqlite:///{work / 'svc' / 'service.sqlite'}"
    config = work / "scenario.toml"
    config.write_text(f'zone = "nyc-midtown"\nfleet = {args.vehicles}\nsfl = "III"\n'
                      f'dispatcher = "{args.dispatcher}"\n[dispatch]\npreset = "service"\n')
    port = free_port()
    # tokens first: the store is created (and its schema migrated) by the first open
    from microtransit.service.store import Store

    Store(db).close()
    op, cars, riders = issue_tokens(db, args.vehicles, args.riders)
    cmd = [sys.executable, "-m", "microtransit.cli", "serve", "--config", str(config),
           "--clock", "virtual", "--db", db, "--port", str(port), "--rate", "1000",
           "--burst", "2000", "--decisions", args.decisions, "--commit", args.commit]
    if args.decisions_nice is not None:
        cmd += ["--decisions-nice", str(args.decisions_nice)]
    if args.switch_interval_ms is not None:
        cmd += ["--switch-interval-ms", str(args.switch_interval_ms)]
    if db_kind == "sqlite":
        cmd += ["--sqlite-synchronous", args.sqlite_synchronous]
    log_path = work / "serve.log"  # a file: a pipe nobody reads would stall the server
    server = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=log_path.open("wb"),
                              start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 300
        while True:
            if server.poll() is not None:
                raise RuntimeError(f"serve exited: {log_path.read_text()[-2000:]}")
            try:
                if httpx.get(url + "/v1/health", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("serve did not answer /v1/health in 300 s")
            time.sleep(0.5)
        from microtransit.zone import load_zone

        stops = list(load_zone("nyc-midtown").stop_id)
        cpu0 = proc_cpu_s(server.pid)
        shares = args.processes
        t_start = time.time() + 3.0  # every client process begins its plan then
        if shares == 1:
            got = load_share(url, op, cars, riders, stops, args, 0, 1, t_start)
        else:
            ctx = multiprocessing.get_context("fork")  # no threads or loop here yet
            with ProcessPoolExecutor(shares, mp_context=ctx) as pool:
                futures = [pool.submit(load_share, url, op, cars, riders, stops, args, k,
                                       shares, t_start) for k in range(shares)]
                got = merge_shares([f.result() for f in futures])
        server_cpu = proc_cpu_s(server.pid) - cpu0
        load = os.getloadavg()[0]
        # how many commits the inputs took (fewer with --commit group)
        commits = httpx.get(url + "/v1/health", timeout=args.timeout).json().get("commit")
    finally:
        stop_server(server)
    stored = count_store(db)
    if args.record_epochs is not None:
        from replay_epochs import from_store

        out = args.record_epochs
        if args.db == "both":  # one recording per store
            out = out.with_name(f"{out.stem}-{db_kind}{out.suffix}")
        from_store(db, out)
    if pg is not None:
        pg.cleanup()
    acked = got["acked"]
    keys = stored["request_keys"]
    lost_bookings = sorted(set(acked) - {k.removeprefix("request:") for k in keys})
    dup_keys = len(keys) - len(set(keys))
    ev = got["events_acked"]
    lost_events = sum(max(0, a - stored["events"].get(v, 0)) for v, a in enumerate(ev))
    extra_events = sum(max(0, stored["events"].get(v, 0) - a) for v, a in enumerate(ev))
    ep = np.asarray(got["epochs_s"]) if got["epochs_s"] else np.zeros(1)
    return {
        "db": db_kind, "vehicles": args.vehicles, "bookings_per_s": args.bookings,
        "period_s": args.period, "minutes": args.minutes, "dispatcher": args.dispatcher,
        "decisions": args.decisions, "decisions_nice": args.decisions_nice,
        "switch_interval_ms": args.switch_interval_ms,
        "commit": args.commit,
        "sqlite_synchronous": args.sqlite_synchronous if db_kind == "sqlite" else None,
        "wall_s": got["wall_s"], "endpoints": got["rec"].table(got["wall_s"]),
        "endpoints_from_planned": got["queued"].table(got["wall_s"]),
        "calls_planned": got["planned"], "launched_late": got["late_launches"],
        "calls_unanswered": got["unanswered"],
        "epochs": {"count": len(got["epochs_s"]), "mean_s": float(ep.mean()),
                   "p95_s": float(np.percentile(ep, 95)), "max_s": float(ep.max()),
                   "over_epoch": int(np.sum(ep > EPOCH_S))},
        "dispatch_solve_s": {"count": len(stored["dispatch_solve_s"]),
                             "mean_s": float(np.mean(stored["dispatch_solve_s"] or [0.0])),
                             "max_s": float(np.max(stored["dispatch_solve_s"] or [0.0]))},
        "bookings_acked": len(acked), "bookings_stored": stored["requests"],
        "bookings_lost": len(lost_bookings), "booking_keys_duplicated": dup_keys,
        "events_acked": int(sum(ev)), "events_stored": int(sum(stored["events"].values())),
        "events_lost": lost_events, "events_extra": extra_events,
        "server_cpu_s": server_cpu, "journal_commits": commits,
        "slow_calls": slow_calls(got["slow"], got["advances"], got["wall_s"]),
        "by_advance": by_advance(got["sent"], got["advances"]),
        "client_cpu_s": got["cpu_s"], "client_processes": args.processes,
        "load_avg_1min": load,
    }


def slow_calls(slow: list[tuple[float, float]], advances: list[tuple[float, float]],
               wall_s: float) -> dict[str, Any]:
    """When the calls slower than :data:`SLOW_S` were sent: how many while an advance
    (its epoch's decisions) was under way, and per 10 s of the run."""
    during = sum(any(a <= t < b for a, b in advances) for t, _ in slow)
    per_10s = [0] * (int(wall_s // 10) + 1)
    for t, _ in slow:
        per_10s[min(len(per_10s) - 1, max(0, int(t // 10)))] += 1
    return {"over_ms": SLOW_S * 1000, "count": len(slow), "during_advance": during,
            "advance_s": sum(b - a for a, b in advances), "per_10s": per_10s,
            "advances": [[round(a, 1), round(b, 1)] for a, b in advances]}


def by_advance(sent: list[tuple[float, float, str]], advances: list[tuple[float, float]],
               ) -> dict[str, dict[str, dict[str, float]]]:
    """Per endpoint, the latency of the calls sent while an advance (its epoch's
    decisions and the engine's work between them) was under way, and of the others:
    count, p50, p99 and max in ms."""
    spans = sorted(advances)
    starts = np.asarray([a for a, _ in spans])
    ends = np.asarray([b for _, b in spans])
    out: dict[str, dict[str, dict[str, float]]] = {}
    for name in sorted({n for _, _, n in sent}):
        t = np.asarray([x[0] for x in sent if x[2] == name])
        ms = np.asarray([x[1] for x in sent if x[2] == name]) * 1000.0
        k = np.searchsorted(starts, t, side="right") - 1  # the last advance sent before
        during = (k >= 0) & (t < ends[np.maximum(k, 0)]) if len(spans) else np.zeros(
            len(t), dtype=bool)
        out[name] = {}
        for part, mask in (("during", during), ("outside", ~during)):
            xs = ms[mask]
            out[name][part] = ({"count": len(xs), "p50_ms": float(np.percentile(xs, 50)),
                                "p99_ms": float(np.percentile(xs, 99)),
                                "max_ms": float(xs.max())} if len(xs) else {"count": 0})
    return out


def markdown(results: list[dict[str, Any]]) -> str:
    lines = []
    for r in results:
        lines += [f"### {r['db']}: {r['vehicles']} vehicles every {r['period_s']:g} s, "
                  f"{r['bookings_per_s']:g} bookings/s, {r['minutes']:g} min "
                  f"({r['dispatcher']} dispatcher, decisions in a "
                  f"{r.get('decisions', 'thread')}"
                  + (f" at nice {r['decisions_nice']}"
                     if r.get("decisions") == "process" and r.get("decisions_nice") is not None
                     else "")
                  + f", commit {r.get('commit', 'each')}"
                  + (f", SQLite synchronous {r['sqlite_synchronous']}"
                     if r.get("sqlite_synchronous") else "") + ")", "",
                  "| endpoint | calls | per s | p50 ms | p99 ms | max ms | p99 ms from planned "
                  "| statuses |", "|---|---|---|---|---|---|---|---|"]
        for name, e in r["endpoints"].items():
            st = ", ".join(f"{k}: {v}" for k, v in sorted(e["status"].items()))
            q = r["endpoints_from_planned"][name]
            lines.append(f"| {name} | {e['count']} | {e['per_s']:.1f} | {e['p50_ms']:.1f} | "
                         f"{e['p99_ms']:.1f} | {e['max_ms']:.1f} | {q['p99_ms']:.1f} | {st} |")
        ep = r["epochs"]
        lines += ["", f"Epochs decided: {ep['count']}, mean {ep['mean_s']:.2f} s, p95 "
                  f"{ep['p95_s']:.2f} s, max {ep['max_s']:.2f} s; longer than the epoch: "
                  f"{ep['over_epoch']}. Dispatch decisions in the store: "
                  f"{r['dispatch_solve_s']['count']}, solve mean "
                  f"{r['dispatch_solve_s']['mean_s']:.2f} s, max "
                  f"{r['dispatch_solve_s']['max_s']:.2f} s. Bookings acknowledged "
                  f"{r['bookings_acked']}, in the "
                  f"store {r['bookings_stored']} (lost {r['bookings_lost']}, keys twice "
                  f"{r['booking_keys_duplicated']}); events acknowledged "
                  f"{r['events_acked']}, stored {r['events_stored']} (lost {r['events_lost']}"
                  f", stored without an acknowledgement {r['events_extra']}: replies lost to "
                  f"client errors). "
                  + (f"Journal: {r['journal_commits']['inputs']} inputs in "
                     f"{r['journal_commits']['commits']} commits. "
                     if r.get("journal_commits") else "")
                  + f"Server CPU {r['server_cpu_s']:.0f} s, "
                  f"client CPU {r['client_cpu_s']:.0f} s ({r['client_processes']} "
                  f"processes) over {r['wall_s']:.0f} s of wall; "
                  f"calls launched late (> 50 ms): {r['launched_late']} of "
                  f"{r['calls_planned']}, never answered {r['calls_unanswered']}; "
                  + (f"calls over {r['slow_calls']['over_ms']:.0f} ms: "
                     f"{r['slow_calls']['count']}, {r['slow_calls']['during_advance']} of "
                     f"them sent while an advance was deciding (advances under way "
                     f"{r['slow_calls']['advance_s']:.0f} s of the run); "
                     if r.get("slow_calls") else "")
                  + "load "
                  f"average {r['load_avg_1min']:.1f}.", ""]
        if r.get("by_advance"):
            lines += ["| endpoint | sent during an advance: calls, p50 / p99 / max ms "
                      "| sent outside: calls, p50 / p99 / max ms |", "|---|---|---|"]
            for name, parts in r["by_advance"].items():
                cells = [f"{x['count']}, {x['p50_ms']:.1f} / {x['p99_ms']:.1f} / "
                         f"{x['max_ms']:.1f}" if x["count"] else "0"
                         for x in (parts["during"], parts["outside"])]
                lines.append(f"| {name} | {cells[0]} | {cells[1]} |")
            lines.append("")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--vehicles", type=int, default=1000)
    ap.add_argument("--period", type=float, default=5.0, help="seconds between positions")
    ap.add_argument("--bookings", type=float, default=20.0, help="bookings a second")
    ap.add_argument("--riders", type=int, default=100)
    ap.add_argument("--dispatcher", default="insertion", choices=("insertion", "cg"))
    ap.add_argument("--decisions", default="process", choices=("thread", "process"),
                    help="serve --decisions: where the epochs are decided")
    ap.add_argument("--decisions-nice", type=int, default=None,
                    help="serve --decisions-nice (default: serve's own)")
    ap.add_argument("--switch-interval-ms", type=float, default=None,
                    help="serve --switch-interval-ms (default: serve's own)")
    ap.add_argument("--commit", default="each", choices=("each", "group"),
                    help="serve --commit: each input committed alone, or in groups")
    ap.add_argument("--sqlite-synchronous", default="full", choices=("full", "normal"))
    ap.add_argument("--db", default="both", choices=("sqlite", "postgresql", "both"))
    ap.add_argument("--connections", type=int, default=64, help="per client process")
    ap.add_argument("--processes", type=int, default=1,
                    help="client processes sharing the load (raw_http.RawClient costs "
                         "about 0.2 ms of CPU a call)")
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("bench-serve"))
    ap.add_argument("--record-epochs", type=Path, default=None, metavar="PKL",
                    help="after the run, record every epoch's dispatch inputs from the "
                         "store into PKL (replay_epochs.py from-store; with --db both, "
                         "PKL-sqlite and PKL-postgresql)")
    args = ap.parse_args()
    if not 0 < args.minutes <= 60:
        ap.error("--minutes must be in (0, 60]")
    dbs = ["sqlite", "postgresql"] if args.db == "both" else [args.db]
    results = []
    with tempfile.TemporaryDirectory(prefix="bench-serve-") as tmp:
        for kind in dbs:
            work = Path(tmp) / kind
            work.mkdir()
            results.append(measure(kind, args, work))
            print(markdown(results[-1:]), flush=True)
    args.out.with_suffix(".json").write_text(json.dumps(results, indent=1) + "\n")
    args.out.with_suffix(".md").write_text(markdown(results) + "\n")


if __name__ == "__main__":
    main()
