"""The in-process harness tells the truth: the console script gives the same refusal.

A few cases, one of each kind, run both ways: in this process (``refuse``) and as the
installed ``microtransit`` script in a subprocess; exit code and stderr must be identical
and the working directory unchanged by either.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from .conftest import Refuse, Snapshot, invoke, snapshot

SCRIPT = Path(sys.executable).parent / "microtransit"

Setup = Callable[[tuple[str, str, str]], None]


def _write(name: str, text: str) -> Setup:
    def make(stops: tuple[str, str, str]) -> None:
        a, b, c = stops
        Path(name).write_text(text.format(a=a, b=b, c=c))
    return make


CASES: dict[str, tuple[Setup, tuple[str, ...]]] = {
    "scenario-field": (_write("s.toml", "[dispatch]\ncapacity = 2.5\n"),
                       ("run", "--quiet", "--config", "s.toml", "--out", "r")),
    "output-exists": (_write("f.txt", "notes\n"), ("run", "--quiet", "--out", "f.txt")),
    "usage-error": (lambda s: None, ("run", "--fleet", "0")),
    "request-cell": (_write("day.csv", "request_id,user_id,passengers,pickup_stop,"
                            "dropoff_stop,t_request\nq1,u1,1,{a},{b},25200\n"
                            "q2,u2,7,{b},{c},30000\n"),
                     ("run", "--quiet", "--requests", "day.csv", "--out", "r")),
    "missing-command": (lambda s: None, ("zone",)),
}


Launched = dict[str, tuple[list[str], subprocess.Popen[str], Path, Snapshot]]


@pytest.fixture(scope="module")
def launched(tmp_path_factory: pytest.TempPathFactory, data_dir: Path,
             stops: tuple[str, str, str]) -> Iterator[Launched]:
    """Every case started at once as the console script, each in a directory of its own
    set up like the in-process case's (the machine is shared: waiting once, not 5 times)."""
    if not SCRIPT.is_file():
        pytest.skip("the console script is not installed")
    out: Launched = {}
    here = Path.cwd()
    try:
        for case, (setup, args) in CASES.items():
            d = tmp_path_factory.mktemp(f"script-{case}")
            os.chdir(d)
            setup(stops)
            argv = [*args, "--data", str(data_dir)] if args[0] == "run" else list(args)
            proc = subprocess.Popen([str(SCRIPT), *argv], stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
            out[case] = (argv, proc, d, snapshot(d))
    finally:
        os.chdir(here)
    yield out
    for _, proc, _, _ in out.values():
        if proc.poll() is None:
            proc.kill()
        proc.communicate()


@pytest.mark.parametrize("case", list(CASES))
def test_console_script_matches(refuse: Refuse, work: Path, launched: Launched,
                                stops: tuple[str, str, str], case: str) -> None:
    argv, proc, where, before = launched[case]
    CASES[case][0](stops)  # the same files, here
    err = refuse(*argv)
    stdout, stderr = proc.communicate(timeout=300)
    assert (proc.returncode, stderr) == (2, err)
    assert stdout == invoke(argv)[2]  # e.g. the help printed for a missing command
    assert snapshot(where) == before
