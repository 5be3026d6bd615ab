"""The running service: the engine behind the API, its journal and its clock
(docs/service.md).

:class:`Service` owns one :class:`~microtransit.sim.engine.Engine`, fed request by request
(:meth:`Engine.add_request`) and stepped epoch by epoch as the clock moves
(:meth:`Engine.advance_to`), with the scenario's own dispatcher and rebalancer. Every input
is checked, applied, journalled in the :class:`~microtransit.service.store.Store` and only
then answered; every decision is committed before the engine applies it. A new
:class:`Service` on an existing store replays its journal through a fresh engine, taking
the recorded decisions instead of solving again, so a restart gives back the same state.
One lock serializes everything: the engine is a single sequential day.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import os
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from microtransit._types import FloatArray, IntArray
from microtransit.config import Scenario
from microtransit.control import IdleVehicle, Rebalancer
from microtransit.control.registry import make_rebalancer
from microtransit.demand.model import Demand
from microtransit.dispatch.routes import evaluate_route
from microtransit.dispatch.types import (
    DayContext,
    Dispatcher,
    DispatchResult,
    DispatchStats,
    VehicleState,
    Visit,
)
from microtransit.errors import InputError, MicrotransitError
from microtransit.gofs.wait_time import QUOTE_BY, QuoteBy, promised_quote
from microtransit.service.decider import DECISIONS, DECISIONS_NICE, DecisionProcess
from microtransit.service.journal import COMMITS, Journal, Pending
from microtransit.service.store import Store, body_hash, input_row
from microtransit.sim.engine import Engine, quoting
from microtransit.zone.area import contains, service_area
from microtransit.zone.model import Zone

logger = logging.getLogger("microtransit")

#: How far ahead of the clock a ride may be booked, seconds.
BOOKING_HORIZON_S = 24 * 3600.0
STATUSES = ("pending", "assigned", "onboard", "completed", "cancelled", "rejected", "no_show")
#: ``lookahead``: how far ahead of the clock the vehicle model runs (docs/service.md
#: "Lookahead"): ``epoch`` (each epoch simulated as soon as it starts, plans carried out
#: to its end, the paper's plan latency) or ``none`` (simulated once the clock has passed
#: its end, after every vehicle report up to then).
LOOKAHEADS = ("epoch", "none")
#: ``acknowledge``: ``off`` (a human driver responds after the engine's sampled delay) or
#: ``required`` (after its ``acknowledged`` event, docs/service.md "Acknowledgements").
ACKNOWLEDGE = ("off", "required")
#: Vehicle events that change what the vehicle model does (the others are only checked
#: and stored): they wait for a clock advance under way, as a cancellation does.
TWIN_EVENTS = ("no_show", "acknowledged")
#: Fault injection for the kill test (tests/service/test_kill.py): ``POINT:N`` in this
#: environment variable makes the process kill itself (SIGKILL, as ``kill -9``) the N-th
#: time it reaches ``POINT``: ``solved`` (a decision made, not yet committed),
#: ``recorded`` (committed, not yet applied), ``committed`` (an input journalled, its reply
#: not yet sent), ``advance`` (a clock advance journalled, its epochs not yet run).
KILL_ENV = "MICROTRANSIT_SERVICE_KILL_AT"
_kill_counts: dict[str, int] = {}
#: After a failed write whose state rebuild from the store failed too, how long the
#: service waits before it tries the rebuild again (on the next call), seconds.
REBUILD_RETRY_S = 1.0
#: :meth:`Service.close`: how long it waits for an epoch's decision under way in the
#: server's process (one in a decision process is ended at once), seconds.
STOP_WAIT_S = 60.0
#: What a rebuild from the store replaces, all or nothing (:meth:`Service._rebuild`).
_STATE = ("engine", "now", "_plan_ends", "_advancing", "_advance_ends", "_held", "riders",
          "by_request_id", "vehicle_events", "_reports", "_at_stop", "restored")


def kill_point(point: str) -> None:
    """Die here if :data:`KILL_ENV` says so (a no-op unless it is set)."""
    spec = os.environ.get(KILL_ENV)
    if not spec:
        return
    name, _, count = spec.partition(":")
    if name != point:
        return
    _kill_counts[point] = _kill_counts.get(point, 0) + 1
    if _kill_counts[point] >= int(count or 1):
        os.kill(os.getpid(), signal.SIGKILL)


class _NeedsLockError(Exception):
    """A booking during an advance that needs the service's lock after all
    (:meth:`Service._book_during_advance`)."""


class ServiceError(MicrotransitError):
    """A request the service refuses for its state, not its form: HTTP ``status``, and the
    field it concerns (409 conflicts, 404 unknown ids)."""

    def __init__(self, status: int, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.field = field


# ----- decisions: recorded before they are applied, replayed on restart --------------------
def encode_dispatch(result: DispatchResult) -> dict[str, Any]:
    """A dispatch decision as JSON-ready data (plans, assignments, statistics)."""
    return {"plans": {str(v): [[x.request, int(x.pickup)] for x in plan]
                      for v, plan in result.plans.items()},
            "assigned": {str(n): int(v) for n, v in result.assigned.items()},
            "stats": dataclasses.asdict(result.stats)}


def decode_dispatch(data: dict[str, Any]) -> DispatchResult:
    """The inverse of :func:`encode_dispatch`."""
    plans = {int(v): tuple(Visit(int(n), bool(p)) for n, p in plan)
             for v, plan in data["plans"].items()}
    assigned = {int(n): int(v) for n, v in data["assigned"].items()}
    values: dict[str, Any] = dict(data["stats"])
    if values.get("objective") is None:  # NaN is stored as null
        values["objective"] = float("nan")
    stats = DispatchStats(**values)
    return DispatchResult(plans, assigned, stats)


class RecordingDispatcher:
    """The scenario's dispatcher, each decision committed to the store before the engine
    applies it; an epoch already decided (before a restart) gets its recorded decision."""

    def __init__(self, inner: Dispatcher, store: Store,
                 recorded: dict[float, dict[str, Any]]) -> None:
        self.inner = inner
        self.store = store
        self.recorded = recorded

    def prepare(self, day: DayContext) -> None:
        """Prepare the scenario's dispatcher."""
        self.inner.prepare(day)

    def dispatch(self, *, t_epoch: float, vehicles: Sequence[VehicleState],
                 pending: Sequence[int]) -> DispatchResult:
        """The recorded decision of this epoch, else the dispatcher's, committed first."""
        done = self.recorded.pop(t_epoch, None)
        if done is not None:
            return decode_dispatch(done)
        result = self.inner.dispatch(t_epoch=t_epoch, vehicles=vehicles, pending=pending)
        kill_point("solved")
        self.store.record_decision("dispatch", t_epoch, encode_dispatch(result))
        kill_point("recorded")
        return result


class RecordingRebalancer:
    """The scenario's rebalancer, recorded and replayed like :class:`RecordingDispatcher`."""

    def __init__(self, inner: Rebalancer, store: Store,
                 recorded: dict[float, dict[str, Any]]) -> None:
        self.inner = inner
        self.store = store
        self.recorded = recorded

    def rebalance(self, *, t_now: float, idle_stops: IntArray, moving: Sequence[IdleVehicle],
                  parked: IntArray, t_request: FloatArray, pickup_idle: IntArray,
                  ) -> dict[int, int]:
        """The recorded targets of this epoch, else the rebalancer's, committed first."""
        done = self.recorded.pop(t_now, None)
        if done is not None:
            return {int(v): int(s) for v, s in done["targets"].items()}
        targets = self.inner.rebalance(t_now=t_now, idle_stops=idle_stops, moving=moving,
                                       parked=parked, t_request=t_request,
                                       pickup_idle=pickup_idle)
        self.store.record_decision("rebalance", t_now, {
            "targets": {str(v): int(s) for v, s in targets.items()}})
        return targets


def empty_demand(zone: Zone) -> Demand:
    """A day with no requests yet: they come through the API."""
    none = np.zeros(0, dtype=np.int64)
    return Demand(zone=zone.name, request_id=(), user_id=(), passengers=none, pickup=none,
                  dropoff=none, t_request=np.zeros(0), kind=())


@dataclass
class Rider:
    """What the service knows of a request beside the engine's arrays."""

    request_id: str
    user_id: str
    pickup: int
    dropoff: int
    #: when the rider cancels (``DELETE /v1/requests/{id}``), or None
    t_cancel: float | None = None


def frame_json(df: Any) -> dict[str, Any]:
    """A DataFrame as JSON-ready ``{"columns", "data", "dtypes"}`` (NaN as null)."""
    data = [[None if isinstance(x, float) and math.isnan(x) else
             (x.item() if isinstance(x, np.generic) else x) for x in row]
            for row in df.itertuples(index=False, name=None)]
    return {"columns": list(df.columns), "data": data,
            "dtypes": {c: str(t) for c, t in df.dtypes.items()}}


def haversine_m(lat1: float, lon1: float, lat2: FloatArray, lon2: FloatArray) -> FloatArray:
    """Great-circle metres from one point to many."""
    r = 6_371_000.0
    p1, p2 = math.radians(lat1), np.radians(lat2)
    dphi, dlmb = p2 - p1, np.radians(lon2) - math.radians(lon1)
    a = np.sin(dphi / 2) ** 2 + math.cos(p1) * np.cos(p2) * np.sin(dlmb / 2) ** 2
    return np.asarray(2 * r * np.arcsin(np.sqrt(a)), dtype=np.float64)


def twin_options(scenario: Scenario, lookahead: str | None, acknowledge: str) -> str:
    """The service's ``lookahead`` (its default: ``none`` with acknowledgements, else
    ``epoch``), once it and ``acknowledge`` are checked against each other and the SFL."""
    if acknowledge not in ACKNOWLEDGE:
        raise InputError(f"unknown {acknowledge!r}: off or required", field="--acknowledge")
    if acknowledge == "required" and scenario.sfl not in ("I", "II"):
        raise InputError(f"SFL {scenario.sfl} has no drivers to acknowledge plans (SFL I "
                         "and II have)", field="--acknowledge")
    if lookahead is None:
        lookahead = "none" if acknowledge == "required" else "epoch"
    if lookahead not in LOOKAHEADS:
        raise InputError(f"unknown {lookahead!r}: epoch or none", field="--lookahead")
    if acknowledge == "required" and lookahead != "none":
        raise InputError("--acknowledge required needs --lookahead none: an "
                         "acknowledgement must reach the vehicle model before it carries "
                         "that moment out", field="--lookahead")
    return lookahead


#: How many decision times' plan ends a service keeps (:class:`PlanEnds`): the clock's
#: next decision, and a few for rides booked ahead.
PLAN_ENDS_KEPT = 4


def _plan_inputs(v: Any, t_dec: float, reroute: bool) -> tuple[Any, ...]:
    """What a vehicle's plan end at decision time ``t_dec`` is computed from
    (:meth:`Engine._planning_state`, then its plan timed): equal inputs, the same end.
    A vehicle on a leg: the leg (the object: a new leg is a new one, and kept here it is
    not collected), and ``t_dec`` if it is re-routed from where it is then; one at a
    stop: the stop and when it can leave; and the plan."""
    if v.drive is not None:
        return (v.drive, t_dec if reroute else None, tuple(v.plan))
    return (None, v.stop, max(v.free_at, t_dec), tuple(v.plan))


def _same_inputs(a: tuple[Any, ...], b: tuple[Any, ...]) -> bool:
    return a[0] is b[0] and a[1:] == b[1:]


@dataclass
class PlanEnds:
    """Each vehicle's plan end as planned at decision time ``t_dec``, for the bookings'
    quotes (:meth:`Service._quote`): when it ends (``end_t``), the travel times from
    where it ends (``rows``), and what each was computed from (``inputs``, of
    :func:`_plan_inputs`), so that after a change, or for another decision time, only
    the vehicles whose inputs differ are timed again; ``times`` is the engine's
    travel-time table they used."""

    t_dec: float
    end_t: FloatArray
    rows: FloatArray
    inputs: list[tuple[Any, ...]]
    times: FloatArray

    @classmethod
    def of(cls, eng: Engine, t_dec: float) -> PlanEnds:
        """Every vehicle timed."""
        n = len(eng.vehicles)
        ends = cls(t_dec, np.empty(n), np.empty((n, eng.times.shape[1])),
                   [_plan_inputs(v, t_dec, eng.reroute) for v in eng.vehicles], eng.times)
        for k, v in enumerate(eng.vehicles):
            ends._time(eng, k, v)
        return ends

    def copy(self, t_dec: float) -> PlanEnds:
        """A copy, to be brought to ``t_dec`` by :meth:`refresh`."""
        return PlanEnds(t_dec, self.end_t.copy(), self.rows.copy(), list(self.inputs),
                        self.times)

    def refresh(self, eng: Engine) -> int:
        """Bring these ends to the engine's vehicles now (in place): only the vehicles
        whose inputs differ are timed again; returns how many were."""
        if len(self.inputs) != len(eng.vehicles) or self.times is not eng.times:
            fresh = PlanEnds.of(eng, self.t_dec)
            self.end_t, self.rows, self.inputs, self.times = (
                fresh.end_t, fresh.rows, fresh.inputs, fresh.times)
            return len(eng.vehicles)
        changed = 0
        for k, v in enumerate(eng.vehicles):
            now = _plan_inputs(v, self.t_dec, eng.reroute)
            if not _same_inputs(now, self.inputs[k]):
                self.inputs[k] = now
                self._time(eng, k, v)
                changed += 1
        return changed

    def _time(self, eng: Engine, k: int, v: Any) -> None:
        st, _ = eng._planning_state(v, self.t_dec)
        end_stop, self.end_t[k] = st.origin_stop, st.t_ready
        if st.plan:
            ev = evaluate_route(st, st.plan, eng.requests, eng.times, eng.params)
            end_stop, self.end_t[k] = eng.requests.stop_of(st.plan[-1]), ev.end_s
        self.rows[k] = (st.origin_times if end_stop < 0 and st.origin_times is not None
                        else eng.times[end_stop])


class Service:
    """The dispatcher of one zone and fleet behind the API, durable in ``store``.

    Parameters
    ----------
    zone, scenario
        Where and how the fleet works (the scenario's requests, if any, are not used:
        requests come through :meth:`submit`).
    store
        The journal; an existing one is replayed (its scenario must be this one).
    dispatcher, rebalancer, response_times
        As for :func:`microtransit.sim.simulate` (the scenario's own by default).
    clock
        ``"virtual"``: time moves only by :meth:`advance` (``POST /v1/clock/advance``);
        ``"wall"``: :meth:`run_wall_clock` moves it with the time of day.
    wait_time_by
        Who decides the GOFS ``wait_time`` quote (:func:`microtransit.gofs.wait_time.
        quote_pickup`): ``"insertion"`` (cheapest insertion) or ``"dispatcher"`` (the
        service's own dispatcher, on a copy of the day).
    decisions
        Where the epochs' decisions are made: ``"thread"`` (a thread of this process) or
        ``"process"`` (the scenario's dispatcher and rebalancer in a child process,
        :mod:`microtransit.service.decider`; not with ``dispatcher`` or ``rebalancer``
        given). The same decisions either way; call :meth:`close` at the end.
    commit
        :data:`~microtransit.service.journal.COMMITS`: ``"each"`` (every input committed
        alone, under the service's lock) or ``"group"`` (the inputs of concurrent calls
        committed together, :mod:`microtransit.service.journal`).
    decisions_nice
        With ``decisions = "process"``, how much lower the child's scheduling priority is
        (:data:`~microtransit.service.decider.DECISIONS_NICE`: the API's calls get the
        CPU first).
    lookahead, acknowledge
        :data:`LOOKAHEADS`, :data:`ACKNOWLEDGE` (``acknowledge = "required"`` needs
        ``lookahead = "none"``, its default then). Both are kept in the store: a
        restart must give the same.
    """

    def __init__(self, zone: Zone, scenario: Scenario, store: Store, *,
                 dispatcher: Dispatcher | None = None, rebalancer: Rebalancer | None = None,
                 response_times: FloatArray | None = None, clock: str = "virtual",
                 wait_time_by: QuoteBy = "insertion", decisions: str = "thread",
                 lookahead: str | None = None, acknowledge: str = "off",
                 decisions_nice: int = DECISIONS_NICE, commit: str = "each") -> None:
        from microtransit.demand.response import scenario_response_times
        from microtransit.sim.run import make_dispatcher

        if clock not in ("virtual", "wall"):
            raise InputError(f"unknown clock {clock!r}: virtual or wall", field="--clock")
        lookahead = twin_options(scenario, lookahead, acknowledge)
        self.clock = clock
        if wait_time_by not in QUOTE_BY:
            raise InputError(f"unknown wait-time rule {wait_time_by!r}: "
                             f"{' or '.join(QUOTE_BY)}", field="--wait-time-by")
        self.wait_time_by: QuoteBy = wait_time_by
        if decisions not in DECISIONS:
            raise InputError(f"unknown place for decisions {decisions!r}: "
                             f"{' or '.join(DECISIONS)}", field="--decisions")
        if decisions == "process" and (dispatcher is not None or rebalancer is not None):
            raise InputError("decisions in a process are the scenario's own dispatcher "
                             "and rebalancer's", field="--decisions")
        if commit not in COMMITS:
            raise InputError(f"unknown commit {commit!r}: {' or '.join(COMMITS)}",
                             field="--commit")
        self.commit = commit
        self.lookahead = lookahead
        self.acknowledge = acknowledge
        self.zone = zone
        self.area = service_area(zone)  # the one the GOFS feed publishes
        self.scenario = scenario
        self.store = store
        # ``lock`` guards the state and is held briefly; ``epoch_lock`` is held through a
        # whole clock advance, whose decisions are made outside ``lock``
        self.lock = threading.RLock()
        self.epoch_lock = threading.Lock()
        # ``events_lock`` guards the vehicles' events: taken inside ``lock`` by every
        # input and rebuild, and alone by a position event (with group commit)
        self.events_lock = threading.RLock()
        # ``bookings_lock`` guards the riders and the bookings held during an advance:
        # taken inside ``lock`` by every call that changes them or reads them twice, and
        # alone by a booking while an advance runs (:meth:`_book_during_advance`)
        self.bookings_lock = threading.RLock()
        self.journal = Journal(store, self._exclusive, self._rebuild_or_refuse)
        # why every call is refused (503) until a rebuild from the store succeeds, and
        # when to try it again; and whether the service is stopping (:meth:`close`)
        self._refusal: str | None = None
        self._retry_at = 0.0
        self.stopping = False
        self._advancing = False
        self._held: list[dict[str, Any]] = []  # bookings taken while an advance runs
        # while an advance runs, the plan ends of the clock's next decision as they were
        # between two of its epochs' parts: what bookings are quoted from meanwhile
        self._advance_ends: PlanEnds | None = None
        self._times_cache: dict[int, list[tuple[Visit, float]]] | None = None
        # where each vehicle's plan ends, per decision time, for the bookings' quotes:
        # valid until the engine's vehicles change (an epoch part, a cancellation)
        # each kept until its vehicle changes: checked when ``_ends_dirty`` says something
        # may have (an epoch part, a cancellation, a report the vehicle model acts on)
        self._plan_ends: dict[float, PlanEnds] = {}
        self._ends_dirty = False
        self._ends_checked: set[float] = set()  # decision times checked since a change
        self._dispatcher = dispatcher or make_dispatcher(scenario)
        self._rebalancer = rebalancer or make_rebalancer(scenario)
        self.decider: DecisionProcess | None = None
        if decisions == "process":
            self.decider = DecisionProcess(scenario, nice=decisions_nice)
            self._dispatcher = self.decider.dispatcher(self._dispatcher)
            self._rebalancer = self.decider.rebalancer(self._rebalancer)
        self._response_times = (scenario_response_times(scenario) if response_times is None
                                else response_times)
        stored = store.get_meta("scenario")
        text = scenario.to_toml()
        if stored is None:
            store.set_meta("scenario", text)
        elif stored != text:
            raise InputError("the store holds another scenario's service (zone, fleet, SFL "
                             "or settings differ): use another --db or the same settings",
                             field="--db")
        self._keep_options(new_store=stored is None)
        self._rebuild()
        if self.decider is not None:  # ready before the first call, not during the load
            self.decider.wait_ready()

    def _keep_options(self, *, new_store: bool) -> None:
        """Record ``lookahead`` and ``acknowledge`` in the store, or refuse ones other than
        those it ran with (a store written before they existed ran with the defaults)."""
        store = self.store
        for key, value, default in (("lookahead", self.lookahead, "epoch"),
                                    ("acknowledge", self.acknowledge, "off")):
            had = store.get_meta(key)
            if had is None and not new_store:
                had = default
            if had is not None and had != value:
                raise InputError(f"the store's service ran with --{key} {had}: use it "
                                 "again, or another --db", field=f"--{key}")
            if store.get_meta(key) is None:
                store.set_meta(key, value)

    # ----- state ------------------------------------------------------------------------
    @contextlib.contextmanager
    def _exclusive(self) -> Iterator[None]:
        """Every lock: nothing is applied meanwhile, position events included."""
        with self.lock, self.bookings_lock, self.events_lock:
            yield

    def _rebuild(self) -> None:
        """A fresh engine, with every journalled input applied again in order: all or
        nothing (if the store cannot be read, or an input not applied, the state is the
        one before and the error raised)."""
        with self._exclusive():
            before = {name: getattr(self, name) for name in _STATE if hasattr(self, name)}
            try:
                self._replay()
            except BaseException:
                for name, value in before.items():
                    setattr(self, name, value)
                raise

    def _replay(self) -> None:
        """:meth:`_rebuild`'s work."""
        self.engine = Engine(
            self.zone, empty_demand(self.zone), self.scenario,
            dispatcher=RecordingDispatcher(self._dispatcher, self.store,
                                           self.store.decisions("dispatch")),
            rebalancer=RecordingRebalancer(self._rebalancer, self.store,
                                           self.store.decisions("rebalance")),
            response_times=self._response_times,
            acknowledge=self.acknowledge == "required")
        self.engine.defer_moves = self.lookahead == "none"
        self.now = self.engine.service_start_s
        self._plan_ends = {}
        self._advancing = False  # (a rebuild during an advance completes it)
        self._advance_ends = None
        self._held = []
        self.riders: list[Rider] = []
        self.by_request_id: dict[str, int] = {}
        self.vehicle_events: list[list[dict[str, Any]]] = [[] for _ in range(self.scenario.fleet)]
        # read from them by every check and view, kept as they come (a pass over a day's
        # events, thousands a vehicle, under the lock, would not be): each vehicle's
        # reports by request (type -> time), and the stop it arrived at and has not left
        self._reports: list[dict[int, dict[str, float]]] = [{} for _ in range(self.scenario.fleet)]
        self._at_stop: list[str | None] = [None] * self.scenario.fleet
        inputs = self.store.inputs()
        for inp in inputs:
            self._apply(inp.kind, inp.body)
        self.restored = len(inputs)

    def _rebuild_or_refuse(self) -> None:
        """After a failed write (under the lock): the state rebuilt from the store, or, if
        that fails too (the store is unreachable, say), every call refused with 503 until
        a rebuild succeeds: the state before holds inputs the store does not."""
        try:
            self._rebuild()
        except Exception as exc:
            logger.exception("store: rebuilding the state from it failed; refusing calls "
                             "until it succeeds")
            self._refusal = (f"the service is rebuilding its state from the store after a "
                             f"failed write ({type(exc).__name__}): retry later")
            self._retry_at = time.monotonic() + REBUILD_RETRY_S
        else:
            self._refusal = None

    def check_usable(self, *, read: bool = False) -> None:
        """Raise :class:`ServiceError` 503 while the service refuses calls until its
        state is rebuilt from the store (it tries again at most every
        :data:`REBUILD_RETRY_S`), or, unless ``read``, while it is stopping; every route
        calls it first."""
        if self._refusal is None and not self.stopping:
            return
        with self.lock:
            self._usable(read=read)

    def _usable(self, *, read: bool = False) -> None:
        """:meth:`check_usable` under the lock."""
        if self.stopping and not read:
            raise ServiceError(503, "the service is stopping")
        if self._refusal is not None and time.monotonic() >= self._retry_at:
            self._rebuild_or_refuse()
        if self._refusal is not None:
            raise ServiceError(503, self._refusal)

    def _apply(self, kind: str, body: dict[str, Any]) -> dict[str, Any]:
        """Apply one checked input to the engine (live, or replayed on restart)."""
        if kind == "request":
            n = len(self.riders)
            self.riders.append(Rider(body["request_id"], body["user_id"], body["pickup"],
                                     body["dropoff"]))
            self.by_request_id[body["request_id"]] = n
            if self._advancing:  # the engine takes it when the advance is over
                self._held.append(body)
            else:
                self._add_to_engine(n, body)
            return {"id": n}
        if kind == "advance":
            self._ends_dirty = True
            ran = self._run_epochs(self.engine, float(body["to"]))
            self.now = max(self.now, float(body["to"]))
            return {"epochs": ran}
        if kind == "event":
            vid = int(body["vehicle"])
            if body["type"] in TWIN_EVENTS:
                self._ends_dirty = True  # what the vehicle model does changes
            if body["type"] == "no_show":
                self.engine.report_no_show(int(body["request"]))
            elif body["type"] == "acknowledged":
                self.engine.acknowledge_work(vid, float(body["t"]))
            self.vehicle_events[vid].append(body)
            if "request" in body:
                self._reports[vid].setdefault(int(body["request"]), {})[body["type"]] = body["t"]
            elif body["type"] in ("arrived", "departed"):
                self._at_stop[vid] = body["stop"] if body["type"] == "arrived" else None
            return {}
        if kind == "cancel":
            n, t = int(body["request"]), float(body["t"])
            self._ends_dirty = True
            self.engine.cancel_request(n, t)
            self.riders[n].t_cancel = t
            return {}
        raise MicrotransitError(f"unknown journal entry kind {kind!r}")

    def _add_to_engine(self, n: int, body: dict[str, Any]) -> None:
        got = self.engine.add_request(pickup=body["pickup"], dropoff=body["dropoff"],
                                      passengers=body["passengers"],
                                      t_request=body["t_request"],
                                      t_booked=body.get("t_booked"))
        if got != n:
            raise MicrotransitError(f"the engine gave request {n} index {got}")

    def _idempotent(self, scope: str, key: str | None, body: dict[str, Any],
                    ) -> tuple[int, dict[str, Any]] | Pending | None:
        """The stored reply to ``key`` (same body), or the same input still waiting for
        its commit (``commit = "group"``: the caller answers once it is committed), or a
        409 (another body), or None."""
        if key is None:
            return None
        full = f"{scope}:{key}"
        queued = self.journal.queued(full)
        if queued is not None:
            if queued.values["body_hash"] != body_hash(body):
                raise ServiceError(409, "this Idempotency-Key was used with another body",
                                   field="Idempotency-Key")
            return queued
        found = self.store.by_key(full)
        if found is None:
            return None
        digest, status, response = found
        if digest != body_hash(body):
            raise ServiceError(409, "this Idempotency-Key was used with another body",
                               field="Idempotency-Key")
        return status, response

    def _commit(self, kind: str, body: dict[str, Any], status: int, response: dict[str, Any],
                idem: str | None, sent: dict[str, Any] | None = None) -> Pending:
        """Journal an input just applied (under the lock); :meth:`_committed` answers it.
        With ``commit = "each"`` it is committed here, under the lock. On a store
        failure the state is rebuilt from the store (it must never hold what the journal
        does not) and :class:`~microtransit.service.journal.CommitError` raised."""
        pending = self.journal.add(
            input_row(kind, body, status_code=status, response=response, idem_key=idem,
                      request_hash=None if sent is None else body_hash(sent)),
            idem, (status, response))
        if self.commit == "each":
            self.journal.wait(pending)
        return pending

    def _committed(self, pending: Pending, point: str | None = "committed",
                   ) -> tuple[int, dict[str, Any]]:
        """``pending``'s reply once it is committed (called outside the lock: with
        ``commit = "group"`` it waits for the group commit holding it)."""
        self.journal.wait(pending)
        if point is not None:
            kill_point(point)
        return pending.reply

    # ----- riders -----------------------------------------------------------------------
    def _stop(self, place: Any, name: str) -> int:
        """A zone stop index from ``{"stop": id}`` or ``{"lat", "lon"}`` (snapped)."""
        if not isinstance(place, dict):
            raise InputError("must be an object with \"stop\", or \"lat\" and \"lon\"",
                             field=name)
        if place.get("stop") is not None:
            stop = place["stop"]
            if not isinstance(stop, str) or stop not in self.zone.stop_index:
                raise InputError(f"unknown stop {stop!r} (not a stop of zone "
                                 f"{self.zone.name})", field=f"{name}.stop")
            return self.zone.stop_index[stop]
        lat, lon = place.get("lat"), place.get("lon")
        for key, value, lo, hi in (("lat", lat, -90, 90), ("lon", lon, -180, 180)):
            if (not isinstance(value, int | float) or isinstance(value, bool)
                    or not lo <= value <= hi):
                raise InputError(f"a stop id or a {key} in [{lo}, {hi}] is needed",
                                 field=f"{name}.{key}")
        assert isinstance(lat, int | float)
        assert isinstance(lon, int | float)
        dist = haversine_m(float(lat), float(lon), self.zone.stop_lat, self.zone.stop_lon)
        k = int(np.argmin(dist))
        if not contains(self.area, float(lat), float(lon)):
            raise InputError(f"({lat}, {lon}) is outside zone {self.zone.name}'s service area "
                             f"(the nearest stop is {dist[k]:.0f} m away)", field=name)
        return k

    def submit(self, body: dict[str, Any], idem_key: str | None = None,
               ) -> tuple[int, dict[str, Any]]:
        """Book a ride (``POST /v1/requests``); returns the HTTP status and the reply."""
        if self._advancing:
            during = self._book_during_advance(body, idem_key)
            if during is not None:
                return during
        with self.lock, self.bookings_lock:
            self._usable()
            done = self._idempotent("request", idem_key, body)
            if isinstance(done, tuple):
                return done
            if done is None:
                done = self._book(body, idem_key)
                point: str | None = "committed"
            else:  # the same booking, its commit under way: its reply once committed
                point = None
        return self._committed(done, point)

    def _book_during_advance(self, body: dict[str, Any], idem_key: str | None,
                             ) -> tuple[int, dict[str, Any]] | None:
        """:meth:`submit` while a clock advance runs, holding the bookings' lock only, not
        the service's, so the booking never waits for an epoch's part (the engine's own
        work under the lock); None when it must take the service's lock after all.

        A booking during an advance changes nothing the engine reads: the engine takes it
        when the advance is over (:meth:`advance`). What it reads of the engine does not
        change meanwhile, or not so that its checks could differ: the clock and the end
        of service are fixed, and :meth:`Engine.check_request`'s time limit is the start
        of the last simulated epoch, which stays before the clock however many of the
        advance's epochs have run (each starts before the clock). Its quote comes from
        the plan ends of the clock's next decision that the advance brings up to date
        between its epochs' parts (:attr:`_advance_ends`); a booking for another decision
        time takes the lock. So does a booking while the service refuses calls or stops
        (503 there), with quotes at request (the offer copies the engine), and with
        ``commit = "each"`` (its commit is made under the lock)."""
        if self.commit != "group" or quoting(self.scenario.dispatch):
            return None
        with self.bookings_lock:
            # (the advance ends holding this lock: while it is held, the advance runs on)
            if not self._advancing or self._refusal is not None or self.stopping:
                return None
            done = self._idempotent("request", idem_key, body)
            if isinstance(done, tuple):
                return done
            if done is None:
                ends = self._advance_ends
                if ends is None:
                    return None
                try:
                    done = self._book(body, idem_key, ends=ends)
                except _NeedsLockError:
                    return None
                point: str | None = "committed"
            else:  # the same booking, its commit under way: its reply once committed
                point = None
        return self._committed(done, point)

    def _book(self, body: dict[str, Any], idem_key: str | None,
              ends: PlanEnds | None = None) -> Pending:
        """:meth:`submit`'s booking, checked, applied and journalled (under the lock);
        ``ends``: quoted from these plan ends (during an advance,
        :meth:`_book_during_advance`), or :class:`_NeedsLockError` before anything is
        applied if they are not for the booking's decision time."""
        unknown = sorted(set(body) - {"pickup", "dropoff", "passengers", "t_request",
                                      "pickup_at", "request_id", "user_id"})
        if unknown:
            raise InputError("unknown field", field=unknown[0])
        pickup = self._stop(body.get("pickup"), "pickup")
        dropoff = self._stop(body.get("dropoff"), "dropoff")
        pax = body.get("passengers", 1)
        if not isinstance(pax, int) or isinstance(pax, bool):
            raise InputError("must be a whole number of persons", field="passengers")
        if pax > self.scenario.dispatch.capacity or pax < 1:
            raise InputError(f"{pax} passengers: every shuttle seats 1 to "
                             f"{self.scenario.dispatch.capacity}", field="passengers")
        # a ride requested for a time (t_request: known to the dispatcher from then),
        # or booked now for a pickup time (pickup_at: a prebooked ride, known now)
        when = "pickup_at" if "pickup_at" in body else "t_request"
        if when == "pickup_at" and "t_request" in body:
            raise InputError("give t_request (a ride requested at that time) or pickup_at "
                             "(a ride booked now for that time), not both",
                             field="pickup_at")
        t_req = self._bookable_time(body.get(when, self.now), when)
        t_booked = self.now if when == "pickup_at" else None
        n = len(self.riders)
        rid = body.get("request_id", f"r{n}")
        if not isinstance(rid, str) or not rid or rid in self.by_request_id:
            raise InputError(f"request_id {rid!r} is empty or already used",
                             field="request_id")
        uid = body.get("user_id", rid)
        if not isinstance(uid, str):
            raise InputError("must be a string", field="user_id")
        self.engine.check_request(pickup=pickup, dropoff=dropoff, passengers=pax,
                                  t_request=t_req, t_booked=t_booked)
        # a prebooked ride is planned from now on, and picked up no earlier than asked
        # (quoted before it is applied: the plan ends do not depend on it)
        quote = max(self._quote(pickup, self.now if t_booked is not None else t_req, ends),
                    t_req)
        entry: dict[str, Any] = {"pickup": pickup, "dropoff": dropoff, "passengers": pax,
                                 "t_request": t_req, "request_id": rid, "user_id": uid}
        if t_booked is not None:
            entry["t_booked"] = t_booked
        self._apply("request", entry)
        reply = {"id": n, "request_id": rid, "status": "pending", "quoted_pickup_s": quote}
        if quoting(self.scenario.dispatch):
            # the offer the day makes at the ride's first decision (docs/service.md)
            offer = promised_quote(self.engine, n)
            reply["quoted_pickup_s"] = None if offer is None else offer[0]
            reply["promised_pickup_by_s"] = None if offer is None else offer[1]
        return self._commit("request", entry, 201, reply,
                            None if idem_key is None else f"request:{idem_key}", body)

    def _bookable_time(self, value: Any, name: str) -> float:
        """A ride's time from the body: seconds since midnight, from the clock to the booking
        horizon (the end of service, at most :data:`BOOKING_HORIZON_S` ahead)."""
        if not isinstance(value, int | float) or isinstance(value, bool) \
                or not math.isfinite(value):
            raise InputError("must be seconds since midnight", field=name)
        t = float(value)
        if t < self.now:
            raise InputError(f"{t:g} s is in the past (the clock is at {self.now:g} s)",
                             field=name)
        end = self.engine.service_end_s
        if t > min(self.now + BOOKING_HORIZON_S, end):
            raise InputError(f"{t:g} s is beyond the booking horizon (the end of service "
                             f"{end:g} s, at most {BOOKING_HORIZON_S:g} s ahead)", field=name)
        return t

    def _quote(self, pickup: int, t_req: float, ends: PlanEnds | None = None) -> float:
        """A pickup time to promise: the earliest any vehicle could be at ``pickup`` after
        finishing its current plan, no earlier than the first decision after ``t_req``;
        ``ends``: from these plan ends (:class:`_NeedsLockError` if they are for another
        decision time), else from those kept (under the lock)."""
        t_dec = self._decision_time(t_req)
        if ends is None:
            end_t, rows = self._ends_at(t_dec)
        elif ends.t_dec == t_dec:
            end_t, rows = ends.end_t, ends.rows
        else:
            raise _NeedsLockError
        return float(np.min(np.maximum(end_t, t_dec) + rows[:, pickup]))

    def _decision_time(self, t_req: float) -> float:
        """The first decision after ``t_req``."""
        start, epoch_s = self.engine.service_start_s, self.scenario.dispatch.epoch_s
        return start + math.floor((t_req - start) / epoch_s + 1) * epoch_s

    def _ends_at(self, t_dec: float) -> tuple[FloatArray, FloatArray]:
        """Each vehicle's plan as planned at ``t_dec``: when it ends, and the travel times
        from where it ends (one row a vehicle). The same for every booking until the
        vehicles change, so a booking costs a column of it, not a pass over the fleet;
        after a change (or for a new decision time) only the vehicles whose inputs
        differ are timed again (:class:`PlanEnds`), and during a clock advance the
        advance does that outside the lock (:meth:`_refresh_plan_ends`)."""
        if self._ends_dirty:
            self._ends_dirty = False
            self._ends_checked = set()
        ends = self._plan_ends.get(t_dec)
        if ends is None or t_dec not in self._ends_checked:
            ends = self._ends_from(t_dec)
            if ends is None:
                ends = PlanEnds.of(self.engine, t_dec)
            else:
                ends.refresh(self.engine)
            self._keep_ends(ends)
        return ends.end_t, ends.rows

    def _ends_from(self, t_dec: float) -> PlanEnds | None:
        """What :meth:`PlanEnds.refresh` brings to ``t_dec`` (under the lock): the ends
        kept for it, or a copy of the most recently used, or None (none kept)."""
        ends = self._plan_ends.get(t_dec)
        if ends is None and self._plan_ends:
            ends = next(reversed(self._plan_ends.values())).copy(t_dec)
        return ends

    def _keep_ends(self, ends: PlanEnds) -> None:
        """Keep ``ends`` as checked against the vehicles now, the most recently used
        (under the lock)."""
        self._plan_ends.pop(ends.t_dec, None)
        if len(self._plan_ends) >= PLAN_ENDS_KEPT:  # the least recently used goes
            self._ends_checked.discard(self._plan_ends.pop(next(iter(self._plan_ends))).t_dec)
        self._plan_ends[ends.t_dec] = ends
        self._ends_checked.add(ends.t_dec)

    def _refresh_plan_ends(self, engine: Engine) -> None:
        """During a clock advance, between its parts (the vehicles do not change
        meanwhile: ``epoch_lock`` is held, and a decision reads them only): bring the plan
        ends of the clock's next decision up to date outside the lock, so the next
        booking finds them checked instead of timing the fleet under the lock."""
        with self.lock:
            if self.engine is not engine or self.stopping:
                return
            t_dec = self._decision_time(self.now)
            if not self._ends_dirty and t_dec in self._ends_checked:
                self._publish_ends(self._plan_ends[t_dec])
                return
            ends = self._ends_from(t_dec)
            if ends is not None and ends is self._plan_ends.get(t_dec):
                ends = ends.copy(t_dec)  # bookings may read the one kept meanwhile
        if ends is None:
            ends = PlanEnds.of(engine, t_dec)
        else:
            ends.refresh(engine)
        with self.lock:
            if self.engine is engine:
                if self._ends_dirty:  # (what was checked before is not any more)
                    self._ends_dirty = False
                    self._ends_checked = set()
                self._keep_ends(ends)
                self._publish_ends(ends)

    def _publish_ends(self, ends: PlanEnds) -> None:
        """During an advance (under the lock, between its parts), ``ends`` are what
        bookings are quoted from until the next (:meth:`_book_during_advance`)."""
        if self._advancing:
            self._advance_ends = ends

    def rider_of(self, n: int) -> str | None:
        """The user id request ``n`` was booked as (None: no such request); the token
        guard lets a rider see only its own (:mod:`microtransit.service.auth`)."""
        riders = self.riders
        return riders[n].user_id if 0 <= n < len(riders) else None

    def request(self, n: int) -> dict[str, Any]:
        """``GET /v1/requests/{id}``: status, vehicle and current ETA."""
        with self.lock:
            self._usable(read=True)
            if not 0 <= n < len(self.riders):
                raise ServiceError(404, f"no request {n}", field="id")
            return self._request_view(n)

    def _request_view(self, n: int) -> dict[str, Any]:
        eng, log, rider = self.engine, self.engine.log, self.riders[n]
        known = n < eng.n
        t_pick = float(log.t_pickup[n]) if known else math.nan
        t_drop = float(log.t_dropoff[n]) if known else math.nan
        vid = int(log.vehicle[n]) if known else -1
        if self._cancelled(n, t_pick):
            status = "cancelled"
        elif known and log.status[n] in ("rejected", "no_show"):
            status = str(log.status[n])
        elif t_drop <= self.now:
            status = "completed"
        elif t_pick <= self.now:
            status = "onboard"
        elif vid >= 0:
            status = "assigned"
        else:
            status = "pending"
        view: dict[str, Any] = {"id": n, "request_id": rider.request_id, "status": status,
                                "vehicle": vid if vid >= 0 else None,
                                "pickup_stop": self.zone.stop_id[rider.pickup],
                                "dropoff_stop": self.zone.stop_id[rider.dropoff]}
        if status in ("assigned", "onboard"):
            view["eta_pickup_s"], view["eta_dropoff_s"] = self._etas(n, vid)
        if status == "completed":
            view["eta_pickup_s"], view["eta_dropoff_s"] = t_pick, t_drop
        if known and log.quoted is not None and math.isfinite(log.quoted[n]):
            by = eng.requests.pickup_by
            view["quoted_pickup_s"] = float(log.quoted[n])
            view["promised_pickup_by_s"] = float(by[n]) if by is not None else None
        if vid >= 0:
            view["reported"] = dict(self._reports[vid].get(n, {}))
        return view

    def _cancelled(self, n: int, t_pick: float) -> bool:
        """Whether request ``n``'s rider has cancelled by the clock, before being picked up
        (``t_pick``, NaN: not yet)."""
        t_cancel = self.riders[n].t_cancel
        return t_cancel is not None and t_cancel <= self.now and not t_pick < t_cancel

    def cancel(self, n: int, at: Any = None) -> tuple[int, dict[str, Any]]:
        """``DELETE /v1/requests/{id}``: the rider cancels, at the clock (or at ``at``,
        seconds since midnight, not before it), by the engine's own cancellation
        (:meth:`Engine.cancel_request`): the place is freed at the next decision as in a
        simulated day. Journalled before the reply; 200 with the request's status. A
        request cancelled already gets the same answer again (the first cancellation
        stands); one picked up (or to be picked up within the epoch under way, which the
        vehicle model has carried out already) is 409. It waits for a clock advance under
        way: it changes what the next decision sees."""
        with self.epoch_lock:
            with self.lock:
                self._usable()
                done = self._cancel(n, at)
            return done if isinstance(done, tuple) else self._committed(done)

    def _cancel(self, n: int, at: Any) -> tuple[int, dict[str, Any]] | Pending:
        """:meth:`cancel` under the locks: the reply (cancelled already) or the journalled
        cancellation."""
        if not 0 <= n < len(self.riders):
            raise ServiceError(404, f"no request {n}", field="id")
        rider = self.riders[n]
        if rider.t_cancel is not None:
            return 200, self._cancel_reply(n)
        if at is None:
            t = self.now
        elif (not isinstance(at, int | float) or isinstance(at, bool)
                or not math.isfinite(at)):
            raise InputError("must be seconds since midnight", field="at")
        else:
            t = float(at)
        if t < self.now:
            raise InputError(f"{t:g} s is in the past (the clock is at {self.now:g} s)",
                             field="at")
        if t > self.now + BOOKING_HORIZON_S:
            raise InputError(f"{t:g} s is beyond the booking horizon "
                             f"({BOOKING_HORIZON_S:g} s ahead)", field="at")
        eng = self.engine
        status = self._request_view(n)["status"]
        if status in ("onboard", "completed"):
            raise ServiceError(409, f"request {n} is {status}: a ride is cancelled "
                               "before its pickup only", field="id")
        if n < eng.n:
            t_pick = float(eng.log.t_pickup[n])
            if t_pick < t:
                raise ServiceError(409, f"request {n} is picked up at {t_pick:g} s, "
                                   f"before the cancellation at {t:g} s", field="at")
            if not math.isnan(t_pick):
                raise ServiceError(409, f"too late: request {n}'s shuttle picks it up at "
                                   f"{t_pick:g} s, in the epoch under way (its plan is "
                                   "carried out up to the next epoch start)", field="id")
            if eng.log.status[n]:
                raise ServiceError(409, f"request {n} is closed ({eng.log.status[n]})",
                                   field="id")
        entry = {"request": n, "t": t}
        self._apply("cancel", entry)
        return self._commit("cancel", entry, 200, self._cancel_reply(n), None)

    def _cancel_reply(self, n: int) -> dict[str, Any]:
        view = self._request_view(n)
        return {"id": n, "request_id": view["request_id"], "status": view["status"],
                "t_cancel": self.riders[n].t_cancel}

    def _etas(self, n: int, vid: int) -> tuple[float | None, float | None]:
        """The pickup and drop-off times of ``n`` on vehicle ``vid``: done, or planned."""
        log = self.engine.log
        pick, drop = float(log.t_pickup[n]), float(log.t_dropoff[n])
        for visit, t in self._plan_times(vid):
            if visit.request == n and visit.pickup:
                pick = t
            elif visit.request == n:
                drop = t
        return (None if math.isnan(pick) else pick), (None if math.isnan(drop) else drop)

    def _plan_times(self, vid: int) -> list[tuple[Visit, float]]:
        if self._times_cache is not None:
            if vid not in self._times_cache:
                self._times_cache[vid] = self._eval_plan(vid)
            return self._times_cache[vid]
        return self._eval_plan(vid)

    def _eval_plan(self, vid: int) -> list[tuple[Visit, float]]:
        """Vehicle ``vid``'s remaining visits with their planned times (a vehicle on a leg
        goes on from the leg's end: its first visit is there, or it is a human driver)."""
        eng = self.engine
        v = eng.vehicles[vid]
        if not v.plan:
            return []
        onboard = tuple(sorted(v.onboard.items()))
        if v.drive is not None:
            st = VehicleState(v.vid, v.drive.leg.end_stop, v.drive.t_arrive, onboard,
                              tuple(v.plan))
        else:
            ready = v.free_at if v.respond_at is None else max(v.free_at, v.respond_at)
            if v.awaiting is not None:
                # waiting for its driver's acknowledgement: timed as if it came when the
                # driver model would give it, and not before the clock
                ready = max(v.free_at, v.awaiting[0] + v.awaiting[1], self.now)
            st = VehicleState(v.vid, v.stop, ready, onboard, tuple(v.plan))
        ev = evaluate_route(st, st.plan, eng.requests, eng.times, eng.params)
        return list(zip(st.plan, ev.times, strict=True))

    # ----- vehicles ---------------------------------------------------------------------
    def _upcoming(self, vid: int) -> list[tuple[float, int, bool]]:
        """Vehicle ``vid``'s visits from one epoch before the clock on, ``(t, request,
        pickup)`` in time order: those the vehicle model has carried out (the engine moves
        vehicles up to the next epoch start; a visit decided and made at an epoch start
        without plan latency is seen only after it), then its remaining plan."""
        log = self.engine.log
        since = min(self.now, self.engine.t_epoch) - self.scenario.dispatch.epoch_s
        mine = np.flatnonzero(log.vehicle == vid)
        out: list[tuple[float, int, bool]] = []
        for n in mine.tolist():
            tp, td = float(log.t_pickup[n]), float(log.t_dropoff[n])
            if tp >= since:
                out.append((tp, n, True))
            if td >= since:
                out.append((td, n, False))
        out.sort()
        # a rider who has cancelled leaves the plan at the next decision: not shown now
        out += [(t, x.request, x.pickup) for x, t in self._plan_times(vid)
                if not self._cancelled(x.request, math.nan)]
        return out

    def _plan_view(self, vid: int) -> dict[str, Any]:
        stops: list[dict[str, Any]] = []
        req = self.engine.requests
        for t, n, pickup in self._upcoming(vid):
            stop = self.zone.stop_id[int(req.pickup[n] if pickup else req.dropoff[n])]
            if not stops or stops[-1]["stop"] != stop or stops[-1]["eta_s"] != t:
                stops.append({"stop": stop, "eta_s": t, "board": [], "alight": []})
            stops[-1]["board" if pickup else "alight"].append(n)
        v = self.engine.vehicles[vid]
        view: dict[str, Any] = {"vehicle": vid, "t": self.now, "version": v.version,
                                "stops": stops}
        if self.acknowledge == "required":
            # the work its driver has to acknowledge (with this version): when it was given,
            # and the delay the engine's driver model takes for it (docs/service.md)
            view["awaiting_ack"] = None if v.awaiting is None else {
                "since_s": v.awaiting[0], "model_delay_s": v.awaiting[1]}
        return view

    def plan(self, vid: int) -> dict[str, Any]:
        """``GET /v1/vehicles/{id}/plan``: the next stops after the clock, each with its
        planned time, who boards and who alights."""
        with self.lock:
            self._usable(read=True)
            self._vehicle(vid)
            return self._plan_view(vid)

    def plans(self) -> list[dict[str, Any]]:
        """``GET /v1/vehicles``: every vehicle's plan (:meth:`plan`)."""
        with self.lock:
            self._usable(read=True)
            return [self._plan_view(v) for v in range(len(self.engine.vehicles))]

    def _vehicle(self, vid: int) -> None:
        if not 0 <= vid < len(self.engine.vehicles):
            raise ServiceError(404, f"no vehicle {vid}", field="id")

    def event(self, vid: int, body: dict[str, Any], idem_key: str | None = None,
              ) -> tuple[int, dict[str, Any]]:
        """``POST /v1/vehicles/{id}/events``: a vehicle reports ``arrived`` or ``departed``
        (``stop``), ``picked_up`` or ``dropped_off`` (``request``), or a ``position``
        (``lat``, ``lon``) at time ``t``. Checked against the vehicle's plan and its earlier
        reports, journalled, answered 201."""
        # a report the vehicle model acts on waits for an advance under way (it changes
        # what the next epoch does), as a cancellation does
        twin = body.get("type") in TWIN_EVENTS
        if body.get("type") == "position" and self.commit == "group":
            return self._position(vid, body, idem_key)
        with self.epoch_lock if twin else contextlib.nullcontext():
            with self.lock, self.events_lock:
                self._usable()
                done, point = self._take_event(vid, body, idem_key)
            return done if isinstance(done, tuple) else self._committed(done, point)

    def _position(self, vid: int, body: dict[str, Any], idem_key: str | None,
                  ) -> tuple[int, dict[str, Any]]:
        """A ``position`` event with group commit: checked, applied and queued holding the
        events' lock only, not the service's, so it never waits for an epoch's part or a
        booking (it reads nothing of the engine: the clock and the vehicle's events)."""
        self.check_usable()
        with self.events_lock:  # (a rebuild holds it: no position is half applied then)
            if self._refusal is not None or self.stopping:
                raise ServiceError(503, self._refusal or "the service is stopping")
            done, point = self._take_event(vid, body, idem_key)
        return done if isinstance(done, tuple) else self._committed(done, point)

    def _take_event(self, vid: int, body: dict[str, Any], idem_key: str | None,
                    ) -> tuple[tuple[int, dict[str, Any]] | Pending, str | None]:
        """:meth:`event` under the locks: the reply stored already for its idempotency
        key, or the input journalled (or the same one queued), with the kill point of
        its reply."""
        self._vehicle(vid)
        done = self._idempotent(f"event:{vid}", idem_key, body)
        if done is not None:  # stored already, or the same event with its commit under way
            return done, None
        entry = self._check_event(vid, body)
        self._apply("event", entry)
        reply = {"vehicle": vid, "accepted": len(self.vehicle_events[vid])}
        return self._commit("event", entry, 201, reply, None if idem_key is None
                            else f"event:{vid}:{idem_key}", body), "committed"

    def _check_event(self, vid: int, body: dict[str, Any]) -> dict[str, Any]:
        """The journal entry of a vehicle event, or the error naming what is wrong."""
        kinds = ("arrived", "departed", "picked_up", "dropped_off", "no_show", "position",
                 "acknowledged")
        kind = body.get("type")
        if kind not in kinds:
            raise InputError(f"type must be one of {', '.join(kinds)}", field="type")
        t = body.get("t")
        if not isinstance(t, int | float) or isinstance(t, bool) or not math.isfinite(t):
            raise InputError("must be seconds since midnight", field="t")
        if t > self.now:
            raise InputError(f"{t:g} s is after the clock ({self.now:g} s)", field="t")
        events = self.vehicle_events[vid]
        if events and t < events[-1]["t"]:
            raise ServiceError(409, f"out of order: the vehicle reported {events[-1]['t']:g} s "
                               "already", field="t")
        entry: dict[str, Any] = {"vehicle": vid, "type": kind, "t": float(t)}
        at = self._at_stop[vid]  # the stop it reported arriving at and has not left
        if kind in ("arrived", "departed"):
            stop = body.get("stop")
            if not isinstance(stop, str) or stop not in self.zone.stop_index:
                raise InputError(f"unknown stop {stop!r}", field="stop")
            if kind == "departed" and at != stop:
                raise ServiceError(409, f"departed from {stop} without arriving there",
                                   field="type")
            entry["stop"] = stop
        elif kind == "position":
            for key in ("lat", "lon"):
                value = body.get(key)
                if not isinstance(value, int | float) or isinstance(value, bool):
                    raise InputError("must be a number", field=key)
                entry[key] = float(value)
        elif kind == "acknowledged":
            entry["version"] = self._check_ack(vid, body, float(t))
        else:
            entry["request"] = self._check_visit(vid, kind, body.get("request"), float(t), at)
        return entry

    def _check_visit(self, vid: int, kind: str, n: Any, t: float, at: str | None) -> int:
        """A ``picked_up``, ``dropped_off`` or ``no_show`` report of request ``n``, the
        vehicle last reported at stop ``at``: the request, or the error."""
        eng = self.engine
        if (not isinstance(n, int) or isinstance(n, bool) or not 0 <= n < eng.n
                or int(eng.log.vehicle[n]) != vid):
            raise InputError(f"request {n!r} is not on vehicle {vid}'s plan", field="request")
        pickup = kind in ("picked_up", "no_show")
        stop = self.zone.stop_id[int(eng.requests.pickup[n] if pickup
                                     else eng.requests.dropoff[n])]
        if at != stop:
            raise ServiceError(409, f"{kind.replace('_', ' ')} before arriving at {stop}",
                               field="type")
        reported = self._reports[vid].get(n, {})  # this request's, by type
        if kind in reported:
            raise ServiceError(409, f"request {n} reported {kind} already", field="request")
        if kind == "no_show":
            self._check_no_show(n, t, reported)
        elif not pickup and "picked_up" not in reported:
            raise ServiceError(409, f"request {n} dropped off before it was picked up",
                               field="request")
        elif pickup and "no_show" in reported:
            raise ServiceError(409, f"request {n} was reported not there", field="request")
        return n

    def _check_no_show(self, n: int, t: float, reported: dict[str, float]) -> None:
        """A ``no_show`` report of request ``n`` (its vehicle at its pickup stop):
        refused when the rider was picked up, is not due yet, or when the vehicle model has
        played the pickup already (it runs ahead of the clock: docs/service.md
        "Lookahead")."""
        eng = self.engine
        if "picked_up" in reported:
            raise ServiceError(409, f"request {n} was reported picked up", field="request")
        t_req = float(eng.requests.t_request[n])
        if t < t_req:
            raise ServiceError(409, f"{t:g} s is before request {n}'s time ({t_req:g} s): its "
                               "rider is not due yet", field="t")
        if eng.log.status[n] or not np.isnan(eng.log.t_pickup[n]):
            done = eng.log.status[n] or f"picked up at {eng.log.t_pickup[n]:g} s"
            hint = (" (the vehicle model runs one epoch ahead of the clock: serve with "
                    "--lookahead none to take no-shows)" if self.lookahead == "epoch" else "")
            raise ServiceError(409, f"too late: the vehicle model has played request {n}'s "
                               f"pickup already ({done}){hint}", field="request")

    def _check_ack(self, vid: int, body: dict[str, Any], t: float) -> int:
        """An ``acknowledged`` report: the vehicle's current plan ``version``, with work
        waiting for it (``--acknowledge required``), given no later than ``t``."""
        if self.acknowledge != "required":
            raise ServiceError(409, "this service does not wait for acknowledgements "
                               "(--acknowledge off)", field="type")
        version = body.get("version")
        if not isinstance(version, int) or isinstance(version, bool):
            raise InputError("must be the plan's version (GET /v1/vehicles/{id}/plan)",
                             field="version")
        v = self.engine.vehicles[vid]
        if version != v.version:
            raise ServiceError(409, f"version {version} is not the vehicle's plan: it is at "
                               f"version {v.version} (read the plan again)", field="version")
        if v.awaiting is None:
            raise ServiceError(409, f"vehicle {vid} has no work waiting for an "
                               "acknowledgement", field="type")
        if t < v.awaiting[0]:
            raise ServiceError(409, f"{t:g} s is before the work was given "
                               f"({v.awaiting[0]:g} s)", field="t")
        return version

    # ----- clock ------------------------------------------------------------------------
    def advance(self, to: Any, *, wall: bool = False) -> tuple[int, dict[str, Any]]:
        """``POST /v1/clock/advance``: move the clock to ``to`` (seconds since midnight),
        deciding every epoch that starts before it. The advance is journalled before the
        epochs run (a restart completes it); each decision commits as it is made.

        The clock reads ``to`` from the start. Each epoch runs under the lock up to its
        decision, which is made outside it (:meth:`Engine.epoch_parts`), and applied under
        it again: bookings, vehicle events and reads go on meanwhile. A booking taken
        during the advance is for ``to`` or later, which no epoch of the advance may see
        (as a request arriving during an epoch in a simulated day); the engine takes it
        when the advance is over, so the journal's order is the engine's.
        """
        with self.epoch_lock:
            with self.lock, self.bookings_lock:
                self._usable()
                if self.clock == "wall" and not wall:
                    raise ServiceError(409, "this service runs on the wall clock "
                                       "(--clock wall)", field="to")
                if (not isinstance(to, int | float) or isinstance(to, bool)
                        or not math.isfinite(to)):
                    raise InputError("must be seconds since midnight", field="to")
                to = float(to)
                if to < self.now:
                    raise ServiceError(409, f"the clock is at {self.now:g} s: it cannot go "
                                       f"back to {to:g} s", field="to")
                if to == self.now:
                    return 200, {"t": self.now, "epochs": 0,
                                 "finished": self.engine.finished, "open": self._open()}
                body = {"to": to}
                journalled = self._commit("advance", body, 200, {"t": to, "epochs": None},
                                          None)
                self.now = to
                self._advancing = True
                engine = self.engine
            failed: Exception | None = None
            ran = 0
            try:
                # committed before its epochs run (a failed commit rebuilds the state)
                self._committed(journalled, "advance")
                try:
                    ran = self._run_epochs(engine, to, live=True)
                except Exception as exc:  # a decision not stored or not made, or stopping
                    failed = exc
            finally:
                with self.lock, self.bookings_lock:
                    self._advancing = False
                    self._advance_ends = None
                    held, self._held = self._held, []
                    first = len(self.riders) - len(held)
                    if self.engine is engine:
                        for k, entry in enumerate(held):
                            self._add_to_engine(first + k, entry)
            with self.lock:
                if failed is not None:
                    self._advance_failed(engine, to, failed)
                return 200, {"t": self.now, "epochs": ran,
                             "finished": self.engine.finished, "open": self._open()}

    def _advance_failed(self, engine: Engine, to: float, exc: Exception) -> None:
        """After an advance's epochs failed (under the lock): the engine stopped inside an
        epoch, but the advance is stored, so the state is rebuilt from the store (which
        completes it); stopping, or when that rebuild fails, :class:`ServiceError` 503."""
        if self.stopping:
            raise ServiceError(503, f"the service is stopping: the advance to {to:g} s is "
                               "stored, and a restart completes its epochs") from exc
        if self.engine is engine:  # not rebuilt meanwhile (after a failed input's commit)
            logger.error("advance to %.0f s: an epoch failed (%s); rebuilding the state "
                         "from the store", to, exc, exc_info=exc)
            self._rebuild_or_refuse()
        self._usable()

    def _run_epochs(self, engine: Engine, to: float, *, live: bool = False) -> int:
        """Simulate every epoch of ``engine`` that starts before ``to`` (the clock), each
        decision made outside the lock; returns how many ran. ``live`` (a clock advance,
        not a replay): the bookings' plan ends are brought up to date outside the lock
        while each decision is made, and at the end (:meth:`_refresh_plan_ends`).

        With ``lookahead = "none"`` the vehicle model stays behind the clock: under the
        paper's plan latency an epoch (which moves the vehicles to its end, then decides)
        runs once the clock has passed its end; without plan latency an epoch decides at
        its start and its vehicles move to its end once the clock has passed that
        (:attr:`Engine.defer_moves`), and a day over then runs no further epoch, as
        ``run`` stops there."""
        ran = 0
        until = to
        if self.lookahead == "none" and engine.latency:
            until = to - self.scenario.dispatch.epoch_s
        elif self.lookahead == "none":
            with self.lock:
                if engine.epoch and engine.t_epoch < to:
                    self._ends_dirty = True
                    engine.complete_moves()
                    if engine.finished:
                        return ran
        if live:  # the ends bookings are quoted from until the first decision is applied
            self._refresh_plan_ends(engine)
        while True:
            with self.lock:
                if self.engine is not engine:  # rebuilt from the store meanwhile
                    return ran
                if self.stopping:  # the advance is stored: a restart completes it
                    raise ServiceError(503, "the service is stopping")
                done = engine.t_epoch >= until
                if not done:
                    parts = engine.epoch_parts()
                    self._ends_dirty = True  # the vehicles move and take new plans
                    try:
                        decision = next(parts)
                    except StopIteration:  # an epoch with nothing to decide
                        ran += 1
                        continue
            if done:
                if live and ran:
                    self._refresh_plan_ends(engine)
                return ran
            while True:
                made = self._make(decision, engine, live=live)
                with self.lock:
                    self._ends_dirty = True
                    try:
                        decision = parts.send(made)
                    except StopIteration:
                        break
            ran += 1

    def _make(self, decision: Any, engine: Engine, *, live: bool) -> Any:
        """``decision`` made (the dispatcher's or the rebalancer's, outside the lock);
        ``live``: meanwhile, in a thread of its own, the bookings' plan ends brought up
        to date (the vehicles do not change until the decision is applied)."""
        if not live:
            return decision.make()
        refresh = threading.Thread(target=self._refresh_plan_ends, args=(engine,),
                                   name="plan-ends")
        refresh.start()
        try:
            return decision.make()
        finally:
            refresh.join()

    def _open(self) -> int:
        """Requests booked and not yet dropped off."""
        eng = self.engine
        return eng.n + len(eng._added) + len(self._held) - eng.dropped - eng.closed

    def run_wall_clock(self, stop: threading.Event) -> None:
        """Move the clock with the local time of day until ``stop`` is set (the epoch
        loop of ``--clock wall``): every epoch start is decided as it passes."""
        import datetime as dt

        epoch_s = self.scenario.dispatch.epoch_s
        while not stop.is_set():
            now = dt.datetime.now()
            t = now.hour * 3600 + now.minute * 60 + now.second + now.microsecond / 1e6
            if t > self.now:
                try:
                    self.advance(t, wall=True)
                except MicrotransitError:
                    logger.exception("wall clock: advancing to %.1f s failed", t)
            stop.wait(epoch_s - (t - self.engine.service_start_s) % epoch_s + 0.01)

    # ----- operator ---------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        """``GET /v1/state``: vehicles, plans, open requests and the day's KPIs so far."""
        with self.lock, self.bookings_lock:
            self._usable(read=True)
            eng = self.engine
            vehicles = []
            for v in eng.vehicles:
                vehicles.append({
                    "id": v.vid, "stop": self.zone.stop_id[v.stop] if v.drive is None else None,
                    "driving_to": (self.zone.stop_id[v.drive.leg.end_stop]
                                   if v.drive is not None else None),
                    "load": v.load, "onboard": sorted(v.onboard),
                    "plan": [[x.request, "pickup" if x.pickup else "dropoff"] for x in v.plan]})
            self._times_cache = {}  # each vehicle's plan timed once for all its riders
            try:
                views = [self._request_view(n) for n in range(len(self.riders))]
            finally:
                self._times_cache = None
            open_ = [r for r in views if r["status"] in ("pending", "assigned", "onboard")]
            done = [n for n, r in enumerate(views) if r["status"] == "completed"]
            waits = [float(eng.log.t_pickup[n] - eng.requests.t_request[n]) for n in done]
            return {"t": self.now, "epoch": eng.epoch, "vehicles": vehicles,
                    "open_requests": open_,
                    "kpis": {"requests": len(self.riders), "completed": len(done),
                             "open": len(open_),
                             "wait_mean_s": float(np.mean(waits)) if waits else None}}

    def tables(self) -> dict[str, Any]:
        """``GET /v1/log``: the day's trips, legs, epochs and driver responses so far (as
        ``{"columns", "data", "dtypes"}``), the idle-stop schedule, and whether the day is
        over (every request known dropped off, every vehicle parked)."""
        with self.lock, self.bookings_lock:
            self._usable(read=True)
            day = self.engine.day_log()
            ids = tuple(r.request_id for r in self.riders)
            users = tuple(r.user_id for r in self.riders)
            import pandas as pd

            responses = pd.DataFrame(day.responses, columns=["vehicle_id", "t", "delay_s"])
            return {"t": self.now, "finished": self.engine.finished,
                    "trips": frame_json(day.log.trips_frame(day.requests, ids, users)),
                    "legs": frame_json(day.log.legs_frame()),
                    "epochs": frame_json(day.log.epochs_frame()),
                    "responses": frame_json(responses),
                    "idle_schedule": [[t, list(stops)] for t, stops in day.idle_schedule]}

    def health(self) -> dict[str, Any]:
        """``GET /v1/health``."""
        return {"status": "ok", "zone": self.zone.name, "fleet": self.scenario.fleet,
                "sfl": self.scenario.sfl, "t": self.now, "clock": self.clock,
                "lookahead": self.lookahead, "acknowledge": self.acknowledge,
                "schema_version": self.store.version, "scenario": self.scenario.to_toml(),
                # inputs journalled since the start and the commits they took (fewer with
                # --commit group)
                "commit": {"mode": self.commit, "inputs": self.journal.committed,
                           "commits": self.journal.commits}}

    def day_log(self) -> Any:
        """The engine's log so far (trips, legs, epochs), under the lock."""
        with self.lock:
            return self.engine.day_log()

    def begin_stop(self) -> None:
        """The first step of :meth:`close`, safe in a signal handler: refuse further
        inputs, and end a decision under way in the decision process."""
        self.stopping = True
        if self.decider is not None:
            self.decider.interrupt()

    def close(self, wait_s: float = STOP_WAIT_S) -> None:
        """Stop (``serve`` on SIGTERM): refuse further inputs (503; reads go on), end a
        clock advance under way after the part it is in, or at once if its decision is
        in the decision process (the advance is stored: a restart completes it, and a
        decision is stored before it is applied), commit the inputs queued, and end the
        decision process. A decision made in this process is waited for, up to
        ``wait_s``. The store is the caller's to close."""
        self.begin_stop()
        if self.decider is not None:
            self.decider.close()
        if self.epoch_lock.acquire(timeout=wait_s):
            self.epoch_lock.release()
        else:
            logger.warning("stopping: an epoch's decision still under way after %.0f s "
                           "(a restart makes it again)", wait_s)
        self.journal.drain()
