"""A sweep's workers die with it and never write without its lock; bad starts leave nothing."""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from microtransit.config import Scenario
from microtransit.errors import InputError
from microtransit.experiments import DaskExecutor, ResultStore, run_sweep
from microtransit.experiments.grids import grid_from_dict
from microtransit.experiments.store import Task, execute, run_key

from .helpers import small_grid
from .standin import fake_run

TESTS_DIR = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent(
    """
    import functools, sys
    sys.path.insert(0, {tests!r})
    from experiments.helpers import small_grid
    from experiments.standin import fake_run
    from microtransit.experiments import DaskExecutor, ProcessExecutor, run_sweep

    if __name__ == "__main__":
        ex = ProcessExecutor(2) if sys.argv[2] == "process" else DaskExecutor(2)
        run_sweep(small_grid(), sys.argv[1], executor=ex,
                  run_fn=functools.partial(fake_run, sleep_s=1.5))
    """
)


def _descendants(pid: int) -> set[int]:
    """Every live process below ``pid`` (read from /proc)."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            parents[int(entry.name)] = int(stat.rpartition(")")[2].split()[1])
    out: set[int] = set()
    frontier = {pid}
    while frontier:
        frontier = {p for p, pp in parents.items() if pp in frontier} - out
        out |= frontier
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rpartition(")")[2].split()[0] != "Z"  # a zombie has ended


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
@pytest.mark.parametrize("executor", ["process", "dask"])
def test_workers_die_with_a_killed_sweep_and_write_nothing(tmp_path: Path, executor: str) -> None:
    script = tmp_path / "sweep.py"
    script.write_text(SCRIPT.format(tests=str(TESTS_DIR)))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, str(script), str(out), executor])
    store = ResultStore(out)
    deadline = time.monotonic() + 90
    while len(store.finished_keys()) < 1 and time.monotonic() < deadline:
        assert proc.poll() is None, "the sweep ended before it could be killed"
        time.sleep(0.05)
    workers = _descendants(proc.pid)
    assert workers, "the sweep runs no worker process"
    os.kill(proc.pid, signal.SIGKILL)  # the driver only: its workers must notice
    proc.wait()
    finished = set(store.finished_keys())
    gone_by = time.monotonic() + 20
    while any(_alive(w) for w in workers) and time.monotonic() < gone_by:
        time.sleep(0.1)
    assert not [w for w in workers if _alive(w)], "workers outlived their sweep"
    time.sleep(2.0)  # longer than a run: a surviving writer would have committed by now
    # nothing was committed after the driver died (the runs in flight were 1.5 s long)
    assert set(store.finished_keys()) == finished


def test_a_task_whose_sweep_is_gone_writes_nothing(tmp_path: Path) -> None:
    sc = Scenario(fleet=3)
    (tmp_path / ".lock").write_text("somehost 1 a-lease-that-ended\n")
    task = Task(run_key(sc), sc.to_dict(), str(tmp_path), fake_run, lease="myhost 2 other")
    outcome = execute(task)
    assert not outcome.ok
    assert "gone" in (outcome.error or "")
    assert not (tmp_path / "runs").exists()
    assert not (tmp_path / "failed").exists()


def test_lease_of_a_dead_local_process_is_not_held(tmp_path: Path) -> None:
    import socket

    from microtransit.experiments.store import lease_held

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    lease = f"{socket.gethostname()} {dead.stdout.strip()} token"
    (tmp_path / ".lock").write_text(lease + "\n")
    assert not lease_held(tmp_path, lease)
    mine = f"{socket.gethostname()} {os.getpid()} token"
    (tmp_path / ".lock").write_text(mine + "\n")
    assert lease_held(tmp_path, mine)
    assert not lease_held(tmp_path, mine + "x")


def test_the_lock_holds_the_lease_only_while_the_sweep_runs(tmp_path: Path) -> None:
    seen: list[str] = []

    def run_fn(scenario: Scenario, out_dir: Path) -> dict[str, object]:
        seen.append((tmp_path / ".lock").read_text().strip())
        return fake_run(scenario, out_dir)

    run_sweep([Scenario(fleet=3)], tmp_path, run_fn=run_fn)
    assert len(seen) == 1
    assert str(os.getpid()) in seen[0]
    assert (tmp_path / ".lock").read_text() == ""  # released: no lease left to honour


def test_unreachable_scheduler_leaves_nothing(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    ex = DaskExecutor(scheduler="tcp://127.0.0.1:9", connect_timeout_s=1.0)
    with pytest.raises(InputError, match="Dask scheduler"):
        run_sweep(small_grid(), out, run_fn=fake_run, executor=ex)
    assert not out.exists()


def test_empty_grid_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no scenario"):
        run_sweep([], tmp_path / "s", run_fn=fake_run)
    assert not (tmp_path / "s").exists()
    with pytest.raises(InputError, match=r"\[\[product\]\]"):
        grid_from_dict({"seeds": 2}, file="g.toml")
    with pytest.raises(InputError, match="product"):
        grid_from_dict({"product": []}, file="g.toml")


@pytest.mark.parametrize("make", ["file", "foreign"])
def test_sweep_out_on_something_else_is_refused(tmp_path: Path, make: str) -> None:
    out = tmp_path / "out"
    if make == "file":
        out.write_text("notes")
    else:
        out.mkdir()
        (out / "ch1.tex").write_text("ch1")
    with pytest.raises(InputError, match="--out"):
        run_sweep([Scenario(fleet=3)], out, run_fn=functools.partial(fake_run))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert (out.read_text() if make == "file" else (out / "ch1.tex").read_text()) in (
        "notes", "ch1")
    if make == "foreign":
        assert sorted(p.name for p in out.iterdir()) == ["ch1.tex"]
