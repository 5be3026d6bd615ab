"""Executors: run a function over many items, serially, in a process pool, or on Dask.

Every executor has one method, :meth:`Executor.imap_unordered`, which yields
``(item, result, error)`` as each item finishes, in completion order, in the calling
process; exactly one of ``result`` and ``error`` is None. The function and items must be
picklable for the process and Dask executors (a module-level function; the process pool
uses the ``spawn`` start method through its own context, and nothing here runs at
import time).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, Literal, Protocol, TypeVar

from microtransit.errors import InputError

log = logging.getLogger("microtransit")

T = TypeVar("T")
R = TypeVar("R")

ExecutorName = Literal["serial", "process", "dask"]
EXECUTORS: tuple[ExecutorName, ...] = ("serial", "process", "dask")


class Executor(Protocol):
    """Runs ``fn`` over ``items`` and yields each ``(item, result, error)`` when done."""

    name: str
    workers: int

    def imap_unordered(
        self, fn: Callable[[T], R], items: Iterable[T]
    ) -> Iterator[tuple[T, R | None, BaseException | None]]:
        """Call ``fn`` on every item and yield ``(item, result, error)`` as each finishes,
        in completion order, in the calling process.

        Exactly one of ``result`` and ``error`` is None: an exception raised by ``fn`` is
        yielded, never raised, so one failed item does not stop the others. Completion
        order may differ from run to run.
        """
        ...


class SerialExecutor:
    """In the calling process, one item after the other (debugging, tiny grids)."""

    name = "serial"
    workers = 1

    def imap_unordered(
        self, fn: Callable[[T], R], items: Iterable[T]
    ) -> Iterator[tuple[T, R | None, BaseException | None]]:
        """Call ``fn`` on each item in turn; an exception becomes that item's ``error``."""
        for item in items:
            try:
                result = fn(item)
            except Exception as exc:
                yield item, None, exc
            else:
                yield item, result, None


def die_with_parent(parent_pid: int) -> None:
    """Pool initializer: end this worker when the process that started it ends.

    On Linux the kernel sends SIGKILL when the parent dies (``PR_SET_PDEATHSIG``), even
    when the parent itself was SIGKILLed; a watchdog thread that polls the parent's pid
    covers the other systems. Workers left alive would keep running, and writing, after
    their sweep is gone.
    """
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent_pid:  # the parent died before this line
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True,
                     name="microtransit-parent-watch").start()


def _watch_parent(parent_pid: int) -> None:
    while True:
        time.sleep(1.0)
        if os.getppid() != parent_pid:
            os._exit(1)


class ProcessExecutor:
    """A local ``concurrent.futures`` process pool (spawned workers).

    At most ``2 * workers`` items are submitted ahead, so a killed sweep has few items in
    flight and memory stays flat on long grids.
    """

    name = "process"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or os.cpu_count() or 1
        if self.workers < 1:
            raise ValueError("workers must be at least 1")

    def imap_unordered(
        self, fn: Callable[[T], R], items: Iterable[T]
    ) -> Iterator[tuple[T, R | None, BaseException | None]]:
        """Run ``fn`` in spawned worker processes, at most ``2 * workers`` items in flight,
        yielding in completion order."""
        ctx = multiprocessing.get_context("spawn")
        pending: dict[Future[R], T] = {}
        it = iter(items)
        with ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx,
                                 initializer=die_with_parent,
                                 initargs=(os.getpid(),)) as pool:
            exhausted = False
            while True:
                while not exhausted and len(pending) < 2 * self.workers:
                    try:
                        item = next(it)
                    except StopIteration:
                        exhausted = True
                        break
                    pending[pool.submit(fn, item)] = item
                if not pending:
                    return
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    item = pending.pop(fut)
                    exc = fut.exception()
                    yield (item, None, exc) if exc is not None else (item, fut.result(), None)


SCHEDULER_SCHEMES = ("tcp", "tls")


def scheduler_address(address: str) -> str:
    """``address`` checked as a Dask scheduler's: ``tcp://HOST:PORT`` (or ``tls://``), a
    port from 1 to 65535; a bare ``HOST:PORT`` means ``tcp://``.

    Raises
    ------
    InputError
        Naming the ``scheduler`` field, for anything else.
    """
    text = address.strip()
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    host, colon, port = rest.rpartition(":")
    host = host.strip("[]")  # an IPv6 literal: tcp://[::1]:8786
    if (scheme not in SCHEDULER_SCHEMES or not colon or not host or "/" in rest
            or not port.isdigit() or not 1 <= int(port) <= 65535):
        raise InputError(f"not a Dask scheduler address: {address!r} (expected "
                         "tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786)", field="scheduler")
    return f"{scheme}://{rest}"


class DaskExecutor:
    """Dask distributed: a ``LocalCluster`` of processes by default, or an existing
    cluster at ``scheduler`` (``tcp://host:8786``, started with ``dask scheduler`` and
    ``dask worker``).

    With an existing cluster, the workers must see the sweep directory at the same path
    (a shared file system): they write each run's results there themselves.
    """

    name = "dask"

    def __init__(
        self,
        workers: int | None = None,
        *,
        scheduler: str | None = None,
        threads_per_worker: int = 1,
        connect_timeout_s: float = 30.0,
    ) -> None:
        self.scheduler = None if scheduler is None else scheduler_address(scheduler)
        self.connect_timeout_s = connect_timeout_s
        self.workers = workers or os.cpu_count() or 1
        self.threads_per_worker = threads_per_worker

    def imap_unordered(
        self, fn: Callable[[T], R], items: Iterable[T]
    ) -> Iterator[tuple[T, R | None, BaseException | None]]:
        """Submit every item to the cluster (a fresh ``LocalCluster`` unless ``scheduler``
        was given), yield in completion order, and close what was opened.

        Raises :class:`~microtransit.errors.InputError` when the scheduler cannot be reached.
        """
        from distributed import Client, LocalCluster, as_completed

        cluster: Any = None
        if self.scheduler is None:
            cluster = LocalCluster(
                n_workers=self.workers,
                threads_per_worker=self.threads_per_worker,
                processes=True,
                # the scheduler always serves HTTP: a free port, so clusters never clash
                dashboard_address=":0",
                silence_logs=logging.ERROR,
            )
            client = Client(cluster)
        else:
            client = self._connect(Client)
        try:
            items = list(items)
            futures = [client.submit(fn, item, pure=False) for item in items]
            index = {f.key: i for i, f in enumerate(futures)}
            for fut in as_completed(futures):
                item = items[index[fut.key]]
                if fut.status == "error":
                    yield item, None, fut.exception()
                else:
                    yield item, fut.result(), None
                fut.release()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


    def _connect(self, client_class: Any) -> Any:
        """A client of the cluster at ``scheduler`` that has at least one worker."""
        try:
            client = client_class(self.scheduler, timeout=self.connect_timeout_s)
        except (OSError, ValueError) as exc:
            raise InputError(f"cannot reach the Dask scheduler at {self.scheduler}: {exc} "
                             "(is `dask scheduler` running there?)", field="scheduler") from None
        try:
            client.wait_for_workers(1, timeout=self.connect_timeout_s)
        except (TimeoutError, OSError):
            client.close()
            raise InputError(f"the Dask scheduler at {self.scheduler} has no worker after "
                             f"{self.connect_timeout_s:g} s (start one with `dask worker "
                             f"{self.scheduler}`)", field="scheduler") from None
        # the cluster's size, for messages (it may change while the sweep runs)
        self.workers = max(1, len(client.nthreads()))
        return client


def make_executor(
    name: str = "process", *, workers: int | None = None, scheduler: str | None = None
) -> Executor:
    """The executor called ``name`` (``serial``, ``process`` or ``dask``).

    Raises
    ------
    InputError
        For an unknown name, or ``scheduler`` with an executor other than ``dask``.
    """
    if scheduler is not None and name != "dask":
        raise InputError("--scheduler needs --executor dask", field="scheduler")
    if name == "serial":
        return SerialExecutor()
    if name == "process":
        return ProcessExecutor(workers)
    if name == "dask":
        return DaskExecutor(workers, scheduler=scheduler)
    raise InputError(f"unknown executor {name!r} (choose {', '.join(EXECUTORS)})", field="executor")


def workers_label(n: int) -> str:
    """``"1 worker"``, ``"2 workers"``: an executor's worker count for messages."""
    return f"{n} worker" + ("" if n == 1 else "s")
