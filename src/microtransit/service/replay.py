"""``microtransit replay``: drive a service through a day under its virtual clock, the
digital twin's proof that it decides as the simulator does (docs/service.md "Replay").

The replay submits each request of a request file when the clock reaches its time, moves
the clock epoch by epoch, plays every vehicle through the API (it reads the plans and
reports each arrival, boarding, alighting and departure as they fall due) and, when the
day is over, writes a run directory like ``microtransit run`` does from what the service
did. Every call is safe to repeat (idempotency keys; the clock advances to absolute
times), so the replay rides out a service restart by retrying.
"""

from __future__ import annotations

import logging
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from microtransit.config import Scenario
from microtransit.errors import InputError, MicrotransitError
from microtransit.zone.model import Zone

logger = logging.getLogger("microtransit")

#: How long a call is retried while the service does not answer (a restart), seconds.
RETRY_S = 180.0
#: How long the first call waits for a service to answer at all, seconds.
CONNECT_S = 60.0


@dataclass
class Latencies:
    """Wall seconds of each API call the replay made, by kind."""

    calls: dict[str, list[float]] = field(default_factory=dict)

    def add(self, kind: str, seconds: float) -> None:
        """Record one call."""
        self.calls.setdefault(kind, []).append(seconds)

    def summary(self) -> dict[str, dict[str, float]]:
        """Count, p50 and p99 (milliseconds) per kind."""
        out = {}
        for kind, xs in sorted(self.calls.items()):
            a = np.asarray(xs) * 1000.0
            out[kind] = {"count": len(xs), "p50_ms": float(np.percentile(a, 50)),
                         "p99_ms": float(np.percentile(a, 99))}
        return out


class Client:
    """Calls to the service, retried while it is down; latencies recorded."""

    def __init__(self, http: Any, *, retry_s: float = RETRY_S,
                 on_retry: Callable[[str], None] | None = None) -> None:
        self.http = http
        self.retry_s = retry_s
        self.latency = Latencies()
        self.retries = 0
        self.on_retry = on_retry

    def call(self, kind: str, method: str, path: str, *, retry_s: float | None = None,
             **kw: Any) -> Any:
        """One API call: its JSON reply; a 4xx raises MicrotransitError with the reply."""
        deadline = time.monotonic() + (self.retry_s if retry_s is None else retry_s)
        while True:
            t0 = time.perf_counter()
            try:
                r = self.http.request(method, path, **kw)
            except Exception as exc:  # the service is down or restarting: try again
                if not _transport_error(exc):
                    raise
                if time.monotonic() > deadline:
                    raise MicrotransitError(f"{method} {path}: no service answers at "
                                            f"{getattr(self.http, 'base_url', '')} ({exc})"
                                            ) from None
                self._wait(f"{method} {path}: {type(exc).__name__}")
                continue
            if r.status_code >= 500:
                if time.monotonic() > deadline:
                    raise MicrotransitError(f"{method} {path}: {r.status_code} {r.text}")
                self._wait(f"{method} {path}: {r.status_code}")
                continue
            self.latency.add(kind, time.perf_counter() - t0)
            if r.status_code >= 400:
                raise MicrotransitError(f"{method} {path}: {r.status_code} {r.text}")
            return r.json()

    def _wait(self, why: str) -> None:
        self.retries += 1
        if self.on_retry is not None:
            self.on_retry(why)
        time.sleep(0.2)


def _transport_error(exc: Exception) -> bool:
    # httpx and httpx2 (the test client) both name their connection failures so
    names = {c.__name__ for c in type(exc).__mro__}
    return bool(names & {"TransportError", "ConnectError", "ReadError", "RemoteProtocolError",
                         "WriteError", "ConnectTimeout", "ReadTimeout", "PoolTimeout",
                         "ConnectionError", "OSError"})


def frame(data: dict[str, Any]) -> pd.DataFrame:
    """A table from ``GET /v1/log`` back as a DataFrame, with its dtypes."""
    df = pd.DataFrame(data["data"], columns=data["columns"])
    return df.astype({c: t for c, t in data["dtypes"].items()})


class VehiclePlayer:
    """Plays every vehicle: reads the plans, and reports each visit once it is due; a
    rider of ``no_shows`` (the service's request ids) is reported not there instead of
    picked up, and work waiting for an acknowledgement is acknowledged when the engine's
    driver model would respond (:meth:`acknowledge`)."""

    def __init__(self, client: Client, fleet: int, dwell_s: float,
                 no_shows: set[int] | None = None) -> None:
        self.client = client
        self.dwell_s = dwell_s
        self.no_shows = no_shows if no_shows is not None else set()
        self.views: list[dict[str, Any]] = [{} for _ in range(fleet)]
        self.plans: list[list[dict[str, Any]]] = [[] for _ in range(fleet)]
        self.done: set[tuple[int, str, int]] = set()  # (vehicle, type, request)
        self.at: list[str | None] = [None] * fleet  # the stop last reported arrived at
        self.last_t = [float("-inf")] * fleet  # the vehicle's last reported time
        self.events = 0

    def play(self, t_now: float, *, behind: bool, acks: bool) -> None:
        """Play the vehicles up to ``t_now``, the clock just moved there. A vehicle model
        ahead of the clock (lookahead ``epoch``) has carried out the plans last read:
        report those visits, then read the plans. One behind it (``behind``) carries out
        next what the plans say now: read them, acknowledge (``acks``), and report each
        visit due by the clock before it does (a no-show, an acknowledgement in time)."""
        if behind:
            self.read()
            if acks:
                self.acknowledge(t_now)
            self.report(t_now)
        else:
            self.report(t_now)
            self.read()

    def idle(self) -> bool:
        """No vehicle has a visit ahead in the plans last read."""
        return not any(self.plans)

    def read(self) -> None:
        """Take every vehicle's plan (``GET /v1/vehicles``)."""
        for p in self.client.call("plans", "GET", "/v1/vehicles"):
            self.plans[int(p["vehicle"])] = p["stops"]
            self.views[int(p["vehicle"])] = p

    def acknowledge(self, t_now: float) -> None:
        """Acknowledge every plan whose work waits for it, by ``t_now``, at the time the
        engine's driver model responds: when the work was given plus the model's delay
        (``awaiting_ack`` of the plan); then read that vehicle's plan again."""
        for vid, view in enumerate(self.views):
            wait = view.get("awaiting_ack")
            if not wait:
                continue
            t = float(wait["since_s"]) + float(wait["model_delay_s"])
            if t > t_now:
                continue
            self._post(vid, {"type": "acknowledged", "version": int(view["version"]), "t": t})
            p = self.client.call("plans", "GET", f"/v1/vehicles/{vid}/plan")
            self.plans[vid] = p["stops"]
            self.views[vid] = p

    def report(self, t_now: float) -> None:
        """Report, vehicle by vehicle in time order, every visit due by ``t_now``."""
        for vid, stops in enumerate(self.plans):
            for stop in stops:
                if stop["eta_s"] > t_now:
                    break
                self._visit(vid, stop)

    def _visit(self, vid: int, stop: dict[str, Any]) -> None:
        t = float(stop["eta_s"])
        todo = [("dropped_off", n) for n in stop["alight"]
                if (vid, "dropped_off", n) not in self.done and n not in self.no_shows]
        todo += [("no_show" if n in self.no_shows else "picked_up", n) for n in stop["board"]
                 if (vid, "picked_up", n) not in self.done
                 and (vid, "no_show", n) not in self.done]
        if not todo:
            return
        here = self.at[vid]
        if here != stop["stop"]:
            if here is not None:  # it left after its last boarding or alighting's dwell
                self._post(vid, {"type": "departed", "stop": here,
                                 "t": min(t, self.last_t[vid] + self.dwell_s)})
            self._post(vid, {"type": "arrived", "stop": stop["stop"], "t": t})
            self.at[vid] = stop["stop"]
        for kind, n in todo:
            self._post(vid, {"type": kind, "request": n, "t": t})
            self.done.add((vid, kind, n))

    def _post(self, vid: int, body: dict[str, Any]) -> None:
        what = body.get("request", body.get("stop", body.get("version")))
        key = f"{body['type']}-{what}-{body['t']!r}"
        self.client.call("events", "POST", f"/v1/vehicles/{vid}/events", json=body,
                         headers={"Idempotency-Key": key})
        self.last_t[vid] = body["t"]
        self.events += 1


@dataclass
class ReplayOutcome:
    """What a replay did: the run, the calls and their latencies."""

    result: Any  # microtransit.sim.RunResult
    latencies: dict[str, dict[str, float]]
    retries: int
    events: int
    wall_s: float


def _check_day(demand: Any, now: float, behind: bool) -> None:
    """What a service must allow for the day: its no-shows reported in time (the vehicle
    model behind the clock), each request known no earlier than the service's clock."""
    no_show = np.asarray(demand.no_show, dtype=bool)
    if no_show.any() and not behind:
        raise InputError(f"the day has {int(no_show.sum())} no-show(s), which the vehicles "
                         "report: the service must run with --lookahead none", field="--url")
    t_known = np.asarray(demand.t_known, dtype=np.float64)
    early = np.flatnonzero(t_known < now)
    if len(early):
        raise InputError(f"request {demand.request_id[int(early[0])]} is known at "
                         f"{t_known[early[0]]:g} s, before the service's clock ({now:g} s)",
                         field="t_booked")


def _booking(demand: Any, zone: Zone, k: int) -> dict[str, Any]:
    """The booking of the day's request ``k``: at its request time, or, booked ahead, now
    (its ``t_booked``) for a pickup at its request time (``pickup_at``)."""
    body: dict[str, Any] = {
        "pickup": {"stop": zone.stop_id[int(demand.pickup[k])]},
        "dropoff": {"stop": zone.stop_id[int(demand.dropoff[k])]},
        "passengers": int(demand.passengers[k]),
        "request_id": demand.request_id[k], "user_id": demand.user_id[k]}
    t_req = float(demand.t_request[k])
    body["pickup_at" if np.isfinite(demand.t_booked[k]) else "t_request"] = t_req
    return body


def replay(requests_file: str | Path, http: Any, *, out_dir: str | Path | None = None,
           force: bool = False, zone: Zone | None = None, data_dir: str | Path | None = None,
           progress: Callable[[float], None] | None = None, retry_s: float = RETRY_S,
           on_retry: Callable[[str], None] | None = None) -> ReplayOutcome:
    """Replay ``requests_file`` through the service behind ``http`` (an httpx client with
    its ``base_url``, or FastAPI's TestClient); write the run directory ``out_dir``.

    The service must run a virtual clock, at or before the start of service, with no
    other client. ``zone``: the service's zone, when it is not loadable by name.
    """
    from microtransit.base.outputs import check_output_dir
    from microtransit.demand import read_requests
    from microtransit.demand.response import scenario_response_times
    from microtransit.sim.run import finish_run, write_run
    from microtransit.zone import load_zone

    wall0 = time.perf_counter()
    if out_dir is not None:
        check_output_dir(out_dir, "run", force=force, flag="--out")
    client = Client(http, retry_s=retry_s, on_retry=on_retry)
    # a service just started may take a while to answer (it rebuilds its state first)
    health = client.call("health", "GET", "/v1/health", retry_s=min(retry_s, CONNECT_S))
    if health.get("clock") != "virtual":
        raise InputError("the service runs on the wall clock: a replay needs "
                         "--clock virtual", field="--url")
    scenario = Scenario.from_dict(tomllib.loads(health["scenario"]))
    scenario = scenario.replace(requests_file=str(Path(requests_file).resolve()))
    zone = zone or load_zone(scenario.zone, data_dir=data_dir)
    demand = read_requests(requests_file, zone, capacity=scenario.dispatch.capacity,
                           service=scenario.service_window)
    start = scenario.service_window[0]
    epoch_s = scenario.dispatch.epoch_s
    now = float(health["t"])
    # a vehicle report the vehicle model acts on must reach it before it carries that
    # moment out: with lookahead "none" it runs behind the clock (docs/service.md)
    behind = health.get("lookahead", "epoch") == "none"
    acks = health.get("acknowledge", "off") == "required"
    no_show = np.asarray(demand.no_show, dtype=bool)
    t_known = np.asarray(demand.t_known, dtype=np.float64)
    _check_day(demand, now, behind)
    # each request is submitted when it becomes known (its booking time, for a ride booked
    # ahead), in the engine's arrival order; the service numbers them in that order
    order = [int(k) for k in np.lexsort((np.arange(len(demand)), t_known))]
    service_id = {k: i for i, k in enumerate(order)}
    player = VehiclePlayer(client, scenario.fleet, scenario.dispatch.dwell_s,
                           no_shows={service_id[int(k)] for k in np.flatnonzero(no_show)})

    open_requests = 1  # not known before the first advance

    def advance(to: float) -> bool:
        nonlocal now, open_requests
        reply = client.call("advance", "POST", "/v1/clock/advance", json={"to": to})
        now = max(now, to)
        open_requests = int(reply["open"])
        player.play(now, behind=behind, acks=acks)
        if progress is not None:
            progress(now)
        return bool(reply["finished"])

    def next_boundary(t: float) -> float:
        return start + (np.floor((t - start) / epoch_s) + 1) * epoch_s

    for i, k in enumerate(order):
        t_at = float(t_known[k])
        while next_boundary(now) <= t_at:
            if open_requests == 0 and player.idle() and not acks:
                # nothing to report until this request: the service runs those epochs
                # (the same ones) in one call (not with acknowledgements: a relocation
                # needs one too)
                advance(t_at)
                break
            advance(next_boundary(now))
        if t_at > now:
            advance(t_at)
        reply = client.call("bookings", "POST", "/v1/requests", json=_booking(demand, zone, k),
                            headers={"Idempotency-Key": f"replay-{demand.request_id[k]}"})
        open_requests += 1  # open until the service says otherwise
        if int(reply["id"]) != i:
            raise MicrotransitError(f"the service gave request {demand.request_id[k]} id "
                                    f"{reply['id']}, not {i}: it had other requests (a "
                                    "replay needs a new service)")
        t_cancel = float(demand.t_cancel[k])
        if np.isfinite(t_cancel):
            # the rider's cancellation, told as it books: the service acts on it when its
            # time comes, as the simulator does (a rider picked up before it rides on)
            client.call("cancels", "DELETE", f"/v1/requests/{i}", params={"at": t_cancel})
    while not advance(next_boundary(now)):
        pass
    log = client.call("log", "GET", "/v1/log")
    # the trips in the request file's order; its no_show column is the file's (what the
    # vehicles reported came out as the rows' status)
    trips = frame(log["trips"]).iloc[[service_id[k] for k in range(len(demand))]]
    trips = trips.reset_index(drop=True)
    trips["no_show"] = no_show
    legs, epochs = frame(log["legs"]), frame(log["epochs"])
    responses = frame(log["responses"])
    idle = [(float(t), tuple(int(s) for s in stops)) for t, stops in log["idle_schedule"]]
    wall = time.perf_counter() - wall0
    result = finish_run(zone, demand, scenario, trips, legs, epochs, responses, idle,
                        wall_s=wall, response_times=scenario_response_times(scenario))
    result.summary["replay"] = {"url": str(getattr(http, "base_url", "")),
                                "latency": client.latency.summary(),
                                "retries": client.retries, "events": player.events}
    if out_dir is not None:
        write_run(result, out_dir, force=force, flag="--out")
    return ReplayOutcome(result, client.latency.summary(), client.retries, player.events, wall)
