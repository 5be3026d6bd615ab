"""Run a grid of scenarios into a results store, resumably, on any executor."""

from __future__ import annotations

import functools
import logging
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from microtransit.base.outputs import check_output_dir
from microtransit.config import Scenario
from microtransit.errors import InputError
from microtransit.experiments.executors import Executor, SerialExecutor
from microtransit.experiments.store import (
    Outcome,
    ResultStore,
    RunFunction,
    Task,
    execute,
    record_failure,
    run_key,
)

log = logging.getLogger("microtransit")


def simulate_into(
    scenario: Scenario, out_dir: Path, *, data_dir: str | Path | None = None
) -> Mapping[str, Any]:
    """The default run function of a sweep: :func:`microtransit.sim.run_scenario`, writing
    the run directory (trips, legs, epochs, summary, config) into ``out_dir``; returns the
    summary. (:func:`microtransit.sim.simulate` is the in-memory run of a zone and demand.)"""
    from microtransit.sim import run_scenario  # type: ignore[attr-defined,unused-ignore]

    return dict(run_scenario(scenario, data_dir=data_dir, out_dir=out_dir).summary)


def simulator(data_dir: str | Path | None = None) -> RunFunction:
    """:func:`simulate_into` bound to a data directory (picklable, for worker processes)."""
    return functools.partial(simulate_into, data_dir=None if data_dir is None else str(data_dir))


@dataclass
class SweepProgress:
    """Passed to the progress callback after every finished run (and once at the start)."""

    total: int  # runs to do in this invocation (finished ones excluded)
    skipped: int  # runs already finished before this invocation
    done: int = 0
    failed: int = 0
    elapsed_s: float = 0.0
    last: Outcome | None = None

    @property
    def finished(self) -> int:
        """Runs of this invocation finished so far, done or failed."""
        return self.done + self.failed

    @property
    def eta_s(self) -> float | None:
        """Estimated time left from the mean wall time per finished run so far."""
        if self.finished == 0:
            return None
        return self.elapsed_s / self.finished * (self.total - self.finished)


@dataclass
class SweepResult:
    """What a sweep did."""

    root: Path
    total: int
    skipped: int
    done: int
    failed: int
    wall_s: float
    failures: list[Outcome] = field(default_factory=list)


def run_sweep(
    scenarios: Sequence[Scenario],
    out: str | Path,
    *,
    run_fn: RunFunction | None = None,
    executor: Executor | None = None,
    data_dir: str | Path | None = None,
    progress: Callable[[SweepProgress], None] | None = None,
) -> SweepResult:
    """Run every scenario not yet finished in ``out`` and store each result atomically.

    Parameters
    ----------
    scenarios
        The grid (e.g. :func:`~microtransit.experiments.grids.paper_grid`).
    out
        The sweep directory (created if missing). Finished runs there are skipped;
        failed ones are retried.
    run_fn
        ``(scenario, out_dir) -> summary``; default: the simulator with ``data_dir``.
    executor
        Default: :class:`~microtransit.experiments.executors.SerialExecutor`.
    progress
        Called with a :class:`SweepProgress` at the start and after each run.

    Returns
    -------
    SweepResult
        Counts; a failed run never stops the sweep (see ``failed/`` in the store).
    """
    if not scenarios:
        raise InputError("the grid has no scenario to run")
    check_output_dir(out, "sweep")
    store = ResultStore(out)
    fn = run_fn if run_fn is not None else simulator(data_dir)
    executor = executor or SerialExecutor()
    t0 = time.perf_counter()
    created = not store.root.exists()
    try:
        return _run_locked(store, scenarios, fn, executor, progress, t0)
    except BaseException:
        # a sweep that failed to start (an unreachable scheduler, a full disk) leaves
        # nothing behind in a directory it created
        if created and not store.finished_keys() and not store.failures():
            store.remove_if_unused()
        raise


def _run_locked(store: ResultStore, scenarios: Sequence[Scenario], fn: RunFunction,
                executor: Executor, progress: Callable[[SweepProgress], None] | None,
                t0: float) -> SweepResult:
    out = store.root
    with store.lock() as lease:
        stale = store.clean_tmp()
        if stale:
            log.info("removed %d unfinished runs left by an interrupted sweep", stale)
        store.write_grid(scenarios)
        todo = [s for s in scenarios if not store.is_done(s)]
        state = SweepProgress(total=len(todo), skipped=len(scenarios) - len(todo))
        if progress:
            progress(state)
        tasks = [Task(run_key(s), s.to_dict(), str(store.root), fn, lease) for s in todo]
        failures: list[Outcome] = []
        for task, outcome, error in executor.imap_unordered(execute, tasks):
            if outcome is None:  # the worker itself died (killed process, lost Dask worker)
                message = f"{type(error).__name__}: {error}"
                tb = "".join(traceback.format_exception(error)) if error else ""
                record_failure(store.root, task.key, task.scenario, message, tb, 0.0)
                outcome = Outcome(task.key, ok=False, wall_s=0.0, error=message)
            if outcome.ok:
                state.done += 1
            else:
                state.failed += 1
                failures.append(outcome)
            state.elapsed_s = time.perf_counter() - t0
            state.last = outcome
            if progress:
                progress(state)
    wall = time.perf_counter() - t0
    log.info("sweep %s: %d done, %d failed, %d skipped in %.1f s", out, state.done,
             state.failed, state.skipped, wall)
    return SweepResult(store.root, state.total, state.skipped, state.done, state.failed, wall,
                       failures)
