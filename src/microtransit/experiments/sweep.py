"""Run a grid of scenarios into a results store, resumably, on any executor."""

from __future__ import annotations

import functools
import json
import logging
import threading
import time
import traceback
import uuid
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from microtransit.base.outputs import check_output_dir
from microtransit.config import Scenario
from microtransit.errors import InputError
from microtransit.experiments.executors import Executor, SerialExecutor
from microtransit.experiments.store import (
    SUMMARY,
    Outcome,
    ResultStore,
    RunFunction,
    Task,
    execute,
    record_failure,
    run_key,
)

if TYPE_CHECKING:
    from microtransit.demand.model import Demand
    from microtransit.zone import Zone

log = logging.getLogger("microtransit")


#: Scenario fields that :func:`~microtransit.sim.run.scenario_demand` does not read: the
#: runs of a sweep that differ only in these share one loaded day of requests (the seed
#: only through :attr:`Scenario.demand_seed_used`). tests/experiments/test_input_cache.py
#: checks that changing them does not change the demand.
DEMAND_BLIND_FIELDS = ("fleet", "sfl", "seed", "demand_seed")


class RunInputs:
    """The zones and days of requests one process has loaded for the runs of a sweep.

    A sweep runs many scenarios on few inputs (the paper's 234 runs on 2 zones and 6 days
    of requests), and loading them is a large part of a short run. Each entry is keyed by
    everything its loader reads and by the sweep's token, so a long-lived worker (a Dask
    cluster's) never reuses an input across sweeps, when the files may have changed. Both
    kinds are kept least recently used first, a few at a time. A demand's arrays are made
    read-only, so a run that tried to change the shared copy would fail, not leak.
    """

    MAX_ZONES = 3
    MAX_DEMANDS = 24

    def __init__(self) -> None:
        self._zones: OrderedDict[tuple[str, ...], Zone] = OrderedDict()
        self._demands: OrderedDict[tuple[str, ...], Demand] = OrderedDict()
        self._histories: OrderedDict[tuple[str, ...], pd.DataFrame] = OrderedDict()
        self._lock = threading.Lock()  # a Dask worker may run several threads

    def zone(self, token: str, scenario: Scenario, data_dir: str | None) -> Zone:
        """The scenario's zone, as :func:`~microtransit.zone.load_zone` gives it."""
        from microtransit.zone import load_zone

        key = (token, scenario.zone, str(data_dir))
        with self._lock:
            if key in self._zones:
                self._zones.move_to_end(key)
                return self._zones[key]
        zone = load_zone(scenario.zone, data_dir=data_dir)
        with self._lock:
            _put(self._zones, key, zone, self.MAX_ZONES)
        return zone

    def demand(self, token: str, scenario: Scenario, zone: Zone,
               data_dir: str | None) -> Demand:
        """The scenario's day of requests, as :func:`~microtransit.sim.run.scenario_demand`
        gives it."""
        from microtransit.demand.load import NYC_ZONE
        from microtransit.sim.run import scenario_demand

        fields = {k: v for k, v in scenario.to_dict().items() if k not in DEMAND_BLIND_FIELDS}
        fields["demand_seed_used"] = scenario.demand_seed_used
        key = (token, str(data_dir), json.dumps(fields, sort_keys=True, default=str))
        with self._lock:
            if key in self._demands:
                self._demands.move_to_end(key)
                return self._demands[key]
        history = None
        if not scenario.requests_file and zone.name != NYC_ZONE:
            history = self._history(token, scenario, zone, data_dir).copy()
        demand = scenario_demand(scenario, zone, data_dir=data_dir, history=history)
        for value in vars(demand).values():
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
        with self._lock:
            _put(self._demands, key, demand, self.MAX_DEMANDS)
        return demand

    def _history(self, token: str, scenario: Scenario, zone: Zone,
                 data_dir: str | None) -> pd.DataFrame:
        """The zone's synthetic history drawn with the scenario's demand seed: the same
        for each of its ridership levels and days, so drawn once (a copy is handed on)."""
        from microtransit.demand.synthetic import synthetic_history

        key = (token, scenario.zone, str(data_dir), str(scenario.demand_seed_used))
        with self._lock:
            if key in self._histories:
                self._histories.move_to_end(key)
                return self._histories[key]
        history = synthetic_history(zone, seed=scenario.demand_seed_used)
        with self._lock:
            _put(self._histories, key, history, self.MAX_ZONES)
        return history

    def clear(self) -> None:
        """Forget every loaded input."""
        with self._lock:
            self._zones.clear()
            self._demands.clear()
            self._histories.clear()


def _put(cache: OrderedDict[Any, Any], key: Any, value: Any, size: int) -> None:
    cache[key] = value
    cache.move_to_end(key)
    while len(cache) > size:
        cache.popitem(last=False)


#: This process's inputs (a pool or Dask worker keeps them between the tasks it runs).
RUN_INPUTS = RunInputs()


def simulate_into(
    scenario: Scenario, out_dir: Path, *, data_dir: str | Path | None = None,
    inputs_token: str | None = None,
) -> Mapping[str, Any]:
    """The default run function of a sweep: :func:`microtransit.sim.run_scenario`, writing
    the run directory (trips, legs, epochs, summary, config) into ``out_dir``; returns the
    summary. (:func:`microtransit.sim.simulate` is the in-memory run of a zone and demand.)

    With ``inputs_token`` (one per sweep), the zone and the day of requests come from this
    process's :data:`RUN_INPUTS`, loaded by the first run that needs them.
    """
    from microtransit.sim import run_scenario  # type: ignore[attr-defined,unused-ignore]

    if inputs_token is None:
        return dict(run_scenario(scenario, data_dir=data_dir, out_dir=out_dir).summary)
    root = None if data_dir is None else str(data_dir)
    zone = RUN_INPUTS.zone(inputs_token, scenario, root)
    demand = RUN_INPUTS.demand(inputs_token, scenario, zone, root)
    return dict(run_scenario(scenario, data_dir=data_dir, out_dir=out_dir, zone=zone,
                             demand=demand).summary)


def simulator(data_dir: str | Path | None = None) -> RunFunction:
    """:func:`simulate_into` bound to a data directory and a new inputs token (picklable,
    for worker processes): the runs it makes share each worker's loaded inputs."""
    return functools.partial(simulate_into, data_dir=None if data_dir is None else str(data_dir),
                             inputs_token=uuid.uuid4().hex)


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


def expected_cost(scenario: Scenario) -> float:
    """A run's relative cost, to start the longest runs first: ridership x fleet (a day's
    work grows with its requests and with the shuttles each is priced for; the paper's
    larger zone has the larger fleets). Only the order of submission depends on it."""
    return float(scenario.ridership * scenario.fleet)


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
        # longest first, so that no long run starts last while the other workers idle
        todo = sorted((s for s in scenarios if not store.is_done(s)), key=expected_cost,
                      reverse=True)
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
            elif outcome.ok and not (store.runs_dir / task.key / SUMMARY).is_file():
                # a worker of a cluster that does not see this directory wrote elsewhere
                message = (f"the worker reported run {task.key} finished, but it is not in "
                           f"{store.runs_dir}: the workers must see the sweep directory at "
                           "the same path (a shared file system)")
                record_failure(store.root, task.key, task.scenario, message, "", outcome.wall_s)
                outcome = Outcome(task.key, ok=False, wall_s=outcome.wall_s, error=message)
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
