from __future__ import annotations

import dataclasses
import functools
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from microtransit.errors import InputError
from microtransit.experiments import (
    DaskExecutor,
    ProcessExecutor,
    ResultStore,
    SerialExecutor,
    make_executor,
    run_sweep,
)

from .helpers import small_grid, snapshot
from .standin import fake_run

TESTS_DIR = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    root = tmp_path_factory.mktemp("serial")
    res = run_sweep(small_grid(), root, run_fn=fake_run, executor=SerialExecutor())
    assert (res.done, res.failed) == (len(small_grid()), 0)
    return snapshot(root)


def test_process_pool_gives_identical_results(tmp_path: Path, reference: dict) -> None:
    seen = []
    res = run_sweep(small_grid(), tmp_path, run_fn=fake_run, executor=ProcessExecutor(2),
                    progress=lambda p: seen.append((p.done, p.failed, p.total)))
    assert res.done == len(small_grid())
    assert snapshot(tmp_path) == reference
    assert seen[0] == (0, 0, 8)
    assert seen[-1] == (8, 0, 8)


# an existing cluster reached by its address: test_dask_cluster.py (dask scheduler/worker)


def test_dask_unreachable_scheduler_is_an_input_error(tmp_path: Path) -> None:
    ex = DaskExecutor(scheduler="tcp://127.0.0.1:9", connect_timeout_s=1.0)
    with pytest.raises(InputError, match="Dask scheduler"):
        list(ex.imap_unordered(_inverse, [1]))


def test_executor_errors_are_reported_per_item() -> None:
    for ex in (SerialExecutor(), ProcessExecutor(1)):
        got = sorted((item, r, type(e).__name__ if e else None)
                     for item, r, e in ex.imap_unordered(_inverse, [1, 0, 4]))
        assert got == [(0, None, "ZeroDivisionError"), (1, 1.0, None), (4, 0.25, None)]


def _inverse(x: int) -> float:
    return 1 / x


def test_make_executor_validates() -> None:
    assert make_executor("serial").name == "serial"
    assert make_executor("process", workers=3).workers == 3
    with pytest.raises(InputError, match="unknown executor"):
        make_executor("threads")
    with pytest.raises(InputError, match="scheduler"):
        make_executor("process", scheduler="tcp://x:8786")


SCRIPT = textwrap.dedent(
    """
    import functools, sys
    sys.path.insert(0, {tests!r})
    from experiments.helpers import small_grid
    from experiments.standin import fake_run
    from microtransit.experiments import ProcessExecutor, run_sweep

    if __name__ == "__main__":
        run_sweep(small_grid(), sys.argv[1], executor=ProcessExecutor(2),
                  run_fn=functools.partial(fake_run, sleep_s=0.4))
    """
)


def test_sigkill_midway_then_resume_gives_identical_results(
    tmp_path: Path, reference: dict
) -> None:
    script = tmp_path / "sweep.py"
    script.write_text(SCRIPT.format(tests=str(TESTS_DIR)))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, str(script), str(out)], start_new_session=True)
    store = ResultStore(out)
    deadline = time.monotonic() + 60
    try:
        while len(store.finished_keys()) < 3 and time.monotonic() < deadline:
            assert proc.poll() is None, "the sweep ended before it could be killed"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its worker processes
        proc.wait()
    finished = len(store.finished_keys())
    assert 3 <= finished < len(small_grid())
    # every run in runs/ is complete; in-flight runs left only temp dirs
    for key in store.finished_keys():
        assert {p.name for p in (store.runs_dir / key).iterdir()} >= {
            "summary.json", "config.toml", "trips.parquet", "legs.parquet"}
    res = run_sweep(small_grid(), out, run_fn=functools.partial(fake_run, sleep_s=0.0))
    assert res.skipped == finished
    assert res.done == len(small_grid()) - finished
    assert list((out / ".tmp").iterdir()) == []
    assert snapshot(out) == reference


class _WorkerSeesAnotherDisk:
    """An executor whose worker writes each run under another root: a cluster's worker on
    a machine that does not share the sweep directory."""

    name = "elsewhere"
    workers = 1

    def __init__(self, other: Path) -> None:
        self.other = other

    def imap_unordered(self, fn, items):  # type: ignore[no-untyped-def]
        for task in items:
            yield task, fn(dataclasses.replace(task, root=str(self.other), lease="")), None


def test_runs_a_worker_wrote_out_of_sight_are_failures(tmp_path: Path) -> None:
    res = run_sweep(small_grid(), tmp_path / "out", run_fn=fake_run,
                    executor=_WorkerSeesAnotherDisk(tmp_path / "elsewhere"))
    assert (res.done, res.failed) == (0, len(small_grid()))
    assert "shared file system" in (res.failures[0].error or "")
    store = ResultStore(tmp_path / "out")
    assert store.finished_keys() == []
    assert len(store.failures()) == len(small_grid())
    # rerun on an executor that shares the directory: every run done, records cleared
    again = run_sweep(small_grid(), tmp_path / "out", run_fn=fake_run)
    assert (again.done, again.failed) == (len(small_grid()), 0)
    assert store.failures() == []


class _Recording(SerialExecutor):
    def __init__(self) -> None:
        self.order: list[str] = []

    def imap_unordered(self, fn, items):  # type: ignore[no-untyped-def]
        for task in items:
            self.order.append(task.key)
            yield task, fn(task), None


def test_runs_are_submitted_longest_first_in_grid_order_among_equals(tmp_path: Path) -> None:
    from microtransit.config import Scenario
    from microtransit.experiments.store import run_key

    grid = [Scenario(zone="belvedere", fleet=f, sfl="II", ridership=r)
            for f, r in ((3, 1), (2, 3), (3, 3), (4, 2), (5, 3), (6, 1))]
    ex = _Recording()
    run_sweep(grid, tmp_path, run_fn=fake_run, executor=ex)
    # ridership x fleet: 15, 9, 8, then 6 twice (in grid order), then 3
    expected = [grid[i] for i in (4, 2, 3, 1, 5, 0)]
    assert ex.order == [run_key(s) for s in expected]
    # the grid file keeps the grid's order
    assert [sc.fleet for sc in ResultStore(tmp_path).read_grid()] == [3, 2, 3, 4, 5, 6]
