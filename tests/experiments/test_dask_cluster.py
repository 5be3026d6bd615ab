"""A real Dask cluster: a scheduler and two workers started as separate processes with
Dask's own ``dask scheduler`` / ``dask worker`` commands on 127.0.0.1, reached by
``--scheduler tcp://HOST:PORT``; its results are those of the serial and pool runs."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from typer.testing import CliRunner

from microtransit.cli import app
from microtransit.errors import InputError
from microtransit.experiments import (
    DaskExecutor,
    ProcessExecutor,
    ResultStore,
    SerialExecutor,
    grid_from_toml,
    run_sweep,
)
from microtransit.experiments.executors import scheduler_address

from .helpers import small_grid, snapshot
from .standin import fake_run

TESTS_DIR = Path(__file__).resolve().parents[1]
START_TIMEOUT_S = 120.0  # a loaded 2-core machine starts a worker in several seconds

GRID_TOML = """
seeds = 1
[base]
zone = "belvedere"
fleet = 3
[[product]]
sfl = ["I", "III"]
"""


def _dask_command() -> list[str]:
    """Dask's own command line: the ``dask`` script beside this Python, else ``-m dask``."""
    script = Path(sys.executable).with_name("dask")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "dask"]


def _start(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    env = {**os.environ,
           "PYTHONPATH": os.pathsep.join([str(TESTS_DIR), os.environ.get("PYTHONPATH", "")])}
    with open(log, "ab") as fh:
        # a session of its own, so that stopping it stops the nanny's worker process too
        return subprocess.Popen([*_dask_command(), *args], stdout=fh, stderr=subprocess.STDOUT,
                                env=env, start_new_session=True)


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=20)


@contextlib.contextmanager
def dask_cluster(root: Path, workers: int) -> Iterator[str]:
    """A scheduler on a free loopback port and ``workers`` one-thread workers; yields the
    scheduler's address; always stops every process it started."""
    from distributed import Client

    log = root / "dask.log"
    file = root / "scheduler.json"
    procs: list[subprocess.Popen[bytes]] = []
    try:
        procs.append(_start(["scheduler", "--host", "127.0.0.1", "--port", "0",
                             "--no-dashboard", "--scheduler-file", str(file)], log))
        deadline = time.monotonic() + START_TIMEOUT_S
        address = None
        while address is None and time.monotonic() < deadline:
            assert procs[0].poll() is None, log.read_text()
            with contextlib.suppress(OSError, ValueError, KeyError):  # not (fully) written
                address = json.loads(file.read_text())["address"]
            time.sleep(0.1)
        assert address, f"no scheduler after {START_TIMEOUT_S} s:\n{log.read_text()}"
        assert address.startswith("tcp://127.0.0.1:")
        for i in range(workers):
            procs.append(_start(["worker", address, "--nthreads", "1", "--nworkers", "1",
                                 "--host", "127.0.0.1", "--no-dashboard", "--death-timeout",
                                 "60", "--local-directory", str(root / f"worker-{i}")], log))
        if workers:
            with Client(address, timeout=START_TIMEOUT_S) as client:
                client.wait_for_workers(workers, timeout=START_TIMEOUT_S)
        yield address
    finally:
        _stop(procs)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    with dask_cluster(tmp_path_factory.mktemp("dask"), workers=2) as address:
        yield address


def test_stand_in_grid_identical_on_the_cluster_serially_and_on_1_or_2_pool_workers(
        cluster: str, tmp_path: Path) -> None:
    snaps = {}
    for name, ex in (("serial", SerialExecutor()), ("cluster", DaskExecutor(scheduler=cluster)),
                     ("pool-1", ProcessExecutor(1)), ("pool-2", ProcessExecutor(2))):
        res = run_sweep(small_grid(), tmp_path / name, run_fn=fake_run, executor=ex)
        assert (res.done, res.failed) == (len(small_grid()), 0)
        snaps[name] = snapshot(tmp_path / name)
    assert snaps["cluster"] == snaps["serial"] == snaps["pool-1"] == snaps["pool-2"]


def test_real_sweep_from_the_cli_on_the_cluster_is_the_serial_sweep(
        cluster: str, tmp_path: Path, data_dir: Path) -> None:
    grid = tmp_path / "grid.toml"
    grid.write_text(GRID_TOML)
    res = CliRunner().invoke(app, ["sweep", str(grid), "--out", str(tmp_path / "cluster"),
                                   "--executor", "dask", "--scheduler", cluster,
                                   "--data", str(data_dir)])
    assert res.exit_code == 0, res.output
    assert f"on the Dask cluster at {cluster}" in res.output
    assert "2 done, 0 failed" in res.output
    serial = tmp_path / "serial"
    r = run_sweep(grid_from_toml(grid), serial, executor=SerialExecutor(), data_dir=data_dir)
    assert (r.done, r.failed) == (2, 0), ResultStore(serial).failures()
    assert snapshot(tmp_path / "cluster") == snapshot(serial)


def test_a_scheduler_without_workers_is_one_clear_error(tmp_path: Path) -> None:
    with dask_cluster(tmp_path, workers=0) as address:
        ex = DaskExecutor(scheduler=address, connect_timeout_s=2.0)
        with pytest.raises(InputError, match="has no worker after 2 s"):
            run_sweep(small_grid(), tmp_path / "out", run_fn=fake_run, executor=ex)
    assert not (tmp_path / "out").exists()  # nothing left of a sweep that could not start


@pytest.mark.parametrize("address", [
    "foo", "tcp://127.0.0.1", "http://127.0.0.1:8786", "tcp://127.0.0.1:99999",
    "tcp://127.0.0.1:0", "tcp://:8786", "tcp://127.0.0.1:8786/x", ""])
def test_malformed_scheduler_addresses_are_refused(address: str) -> None:
    with pytest.raises(InputError, match="not a Dask scheduler address") as err:
        scheduler_address(address)
    assert err.value.field == "scheduler"


def test_scheduler_addresses_accepted() -> None:
    assert scheduler_address("tcp://127.0.0.1:8786") == "tcp://127.0.0.1:8786"
    assert scheduler_address("127.0.0.1:8786") == "tcp://127.0.0.1:8786"
    assert scheduler_address("tls://[::1]:8786") == "tls://[::1]:8786"
