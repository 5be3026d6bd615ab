"""Decisions in a process of their own (``serve --decisions process``, docs/service.md
"How it decides").

The service makes each epoch's decisions outside its lock, but in a thread of its own
process they still hold Python's global interpreter lock while they run: a dispatch or
rebalancing decision of seconds (1,000 shuttles) slows every API call made meanwhile, and
the whole service gets one core. :class:`DecisionProcess` runs the scenario's dispatcher
and rebalancer in a child process instead, built there from the scenario exactly as the
service builds its own, and kept there for the day (their caches too): the service sends
each call's arguments through a pipe and waits for the answer without the interpreter
lock. The same inputs give the same decisions as in the service's own process.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import threading
from collections.abc import Sequence
from multiprocessing.connection import Connection
from typing import Any

from microtransit.config import Scenario
from microtransit.control import IdleVehicle, Rebalancer
from microtransit.dispatch.types import DayContext, Dispatcher, DispatchResult, VehicleState
from microtransit.errors import InputError, MicrotransitError

logger = logging.getLogger("microtransit")

#: Where decisions are made: in the service's process, or in a child of its own.
DECISIONS = ("thread", "process")
#: How much lower the decision process's scheduling priority is than the server's
#: (``serve --decisions-nice``, added to its niceness by :func:`os.nice`, 0 to 19), so that
#: the server's API calls get the CPU before the decisions. 0 (the same priority) by
#: default: on the shared 2-core machine, 10 gave the API a worse p99, not a better one
#: (docs/service.md "How it decides").
DECISIONS_NICE = 0


def _serve(conn: Connection, scenario: Scenario, nice: int) -> None:
    """The child: lower its priority by ``nice``, build the scenario's dispatcher and
    rebalancer, then answer calls."""
    from microtransit.control.registry import make_rebalancer
    from microtransit.sim.run import make_dispatcher

    # Ctrl-C, or a SIGTERM to the whole process group, is the service's to act on: it
    # ends this process itself (docs/service.md "Reliability", stopping)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if nice:
        os.nice(nice)
    dispatcher = make_dispatcher(scenario)
    rebalancer = make_rebalancer(scenario)
    conn.send((True, "ready"))
    while True:
        try:
            kind, kwargs = conn.recv()
        except EOFError:  # the service is gone
            return
        try:
            if kind == "prepare":
                dispatcher.prepare(kwargs["day"])
                answer: Any = None
            elif kind == "dispatch":
                answer = dispatcher.dispatch(**kwargs)
            elif kind == "rebalance":
                answer = rebalancer.rebalance(**kwargs)
            else:
                raise MicrotransitError(f"unknown decision call {kind!r}")
        except Exception as exc:  # the service decides what to do with it
            ok, answer = False, f"{type(exc).__name__}: {exc}"
        else:
            ok = True
        try:
            conn.send((ok, answer))
        except OSError:  # the service is gone, or stopped meanwhile
            return


class DecisionProcess:
    """The scenario's dispatcher and rebalancer in a child process; :meth:`dispatcher`
    and :meth:`rebalancer` are their stand-ins in the service (one call at a time);
    ``nice``: how much lower its scheduling priority is (:data:`DECISIONS_NICE`)."""

    def __init__(self, scenario: Scenario, *, nice: int = DECISIONS_NICE) -> None:
        if not 0 <= nice <= 19:
            raise InputError(f"niceness {nice} is not in 0 to 19", field="--decisions-nice")
        # spawn, not fork: the service has threads (uvicorn, the clock) by now
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, scenario, nice), daemon=True,
                                 name="microtransit-decisions")
        self._proc.start()
        child.close()
        self._lock = threading.Lock()
        self.ready = False  # the child has built its dispatcher and rebalancer
        self.closed = False  # ended by close(): a call that fails is not made here
        self._owed = 0  # answers of calls sent without waiting (send), not read yet

    def wait_ready(self, timeout_s: float = 600.0) -> bool:
        """Wait until the child has built its dispatcher and rebalancer (its start takes
        CPU seconds: better before the first call than during the load); False if it
        died or took longer than ``timeout_s`` (its calls then fall back)."""
        with self._lock:
            return self._await_ready(timeout_s)

    def _await_ready(self, timeout_s: float) -> bool:
        if not self.ready:
            try:
                if self._conn.poll(timeout_s):
                    self.ready = self._conn.recv() == (True, "ready")
            except (EOFError, OSError):
                logger.exception("decisions: the decision process did not start")
        return self.ready

    @property
    def pid(self) -> int | None:
        """The child's process id."""
        return self._proc.pid

    def call(self, kind: str, **kwargs: Any) -> Any:
        """One call in the child; raises :class:`MicrotransitError` if it failed there
        (or a call :meth:`send` sent before it did) or the child is gone."""
        failed = None
        with self._lock:
            self._send(kind, kwargs)
            try:
                while self._owed:  # the answers of the calls sent before, then this one's
                    ok, answer = self._conn.recv()
                    self._owed -= 1
                    if not ok and failed is None:
                        failed = answer
            except (EOFError, OSError) as exc:
                self._owed = 0
                raise MicrotransitError(f"the decision process is gone ({exc})") from exc
        if failed is not None:
            raise MicrotransitError(f"the decision process failed: {failed}")
        return answer

    def send(self, kind: str, **kwargs: Any) -> None:
        """A call in the child whose answer is not waited for (``prepare``: its copy of
        the day, sent under the service's lock): the next :meth:`call` reads it first,
        and fails if it failed."""
        with self._lock:
            self._send(kind, kwargs)

    def _send(self, kind: str, kwargs: dict[str, Any]) -> None:
        if self.closed:
            raise MicrotransitError("the decision process was ended")
        if not self._await_ready(600.0):
            raise MicrotransitError("the decision process did not start")
        try:
            self._conn.send((kind, kwargs))
        except OSError as exc:
            raise MicrotransitError(f"the decision process is gone ({exc})") from exc
        self._owed += 1

    def dispatcher(self, inner: Dispatcher) -> RemoteDispatcher:
        """The dispatcher's stand-in; ``inner``: the same one here, for when the child
        cannot decide."""
        return RemoteDispatcher(self, inner)

    def rebalancer(self, inner: Rebalancer) -> RemoteRebalancer:
        """The rebalancer's stand-in (``inner`` as for :meth:`dispatcher`)."""
        return RemoteRebalancer(self, inner)

    def interrupt(self) -> None:
        """Take no more calls, and end the child at once if a call is under way (its
        caller gets :class:`MicrotransitError`); safe in a signal handler."""
        self.closed = True
        if self._lock.locked() and self._proc.is_alive():
            self._proc.kill()  # it holds nothing but the decision: no clean-up to wait for

    def close(self) -> None:
        """End the child: at once if a call is under way (:meth:`interrupt`), else once
        it has read the end of its pipe."""
        self.interrupt()
        self._lock.acquire()  # a call under way has seen the pipe's end
        try:
            self._conn.close()
            self._proc.join(timeout=10)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join()
        finally:
            self._lock.release()


class RemoteDispatcher:
    """A :class:`~microtransit.dispatch.types.Dispatcher` whose calls run in a
    :class:`DecisionProcess`; ``inner``, the same dispatcher in this process, decides
    when the child cannot (logged), and is what a copy of the day takes
    (:func:`microtransit.gofs.wait_time.dry_copy`)."""

    def __init__(self, worker: DecisionProcess, inner: Dispatcher) -> None:
        self.worker = worker
        self.inner = inner
        self._day: DayContext | None = None
        self._local = False  # the child failed: decide here from now on

    def prepare(self, day: DayContext) -> None:
        """Prepare the child's dispatcher for the day."""
        self._day = day
        if self._local:
            self.inner.prepare(day)
            return
        try:  # not waited for: the next decision reads its answer first
            self.worker.send("prepare", day=day)
        except MicrotransitError:
            if self.worker.closed:  # the service is stopping
                raise
            logger.exception("decisions: preparing in the child failed; deciding here")
            self._go_local()

    def dispatch(self, *, t_epoch: float, vehicles: Sequence[VehicleState],
                 pending: Sequence[int]) -> DispatchResult:
        """The child dispatcher's decision."""
        if not self._local:
            try:
                result: DispatchResult = self.worker.call(
                    "dispatch", t_epoch=t_epoch, vehicles=list(vehicles),
                    pending=list(pending))
                return result
            except MicrotransitError:
                if self.worker.closed:  # the service is stopping
                    raise
                logger.exception("decisions: the child failed at %.0f s; deciding here",
                                 t_epoch)
                self._go_local()
        return self.inner.dispatch(t_epoch=t_epoch, vehicles=vehicles, pending=pending)

    def _go_local(self) -> None:
        self._local = True
        if self._day is not None:
            self.inner.prepare(self._day)


class RemoteRebalancer:
    """A :class:`~microtransit.control.Rebalancer` whose calls run in a
    :class:`DecisionProcess`; ``inner`` as for :class:`RemoteDispatcher`."""

    def __init__(self, worker: DecisionProcess, inner: Rebalancer) -> None:
        self.worker = worker
        self.inner = inner
        self._local = False

    def rebalance(self, *, t_now: float, idle_stops: Any, moving: Sequence[IdleVehicle],
                  parked: Any, t_request: Any, pickup_idle: Any) -> dict[int, int]:
        """The child rebalancer's targets."""
        if not self._local:
            try:
                targets: dict[int, int] = self.worker.call(
                    "rebalance", t_now=t_now, idle_stops=idle_stops, moving=list(moving),
                    parked=parked, t_request=t_request, pickup_idle=pickup_idle)
                return targets
            except MicrotransitError:
                if self.worker.closed:  # the service is stopping
                    raise
                logger.exception("decisions: the child failed at %.0f s; deciding here",
                                 t_now)
                self._local = True
        return self.inner.rebalance(t_now=t_now, idle_stops=idle_stops, moving=moving,
                                    parked=parked, t_request=t_request,
                                    pickup_idle=pickup_idle)
