"""``report DIR``: a sweep directory that is missing, empty, or holds damaged files.

The report reads every input before it writes anything (docs/simulation.md "Where the
tool writes").
"""

from __future__ import annotations

import shutil
from pathlib import Path

from .conftest import Refuse


def test_empty_directory(refuse: Refuse, work: Path) -> None:
    Path("sw").mkdir()
    refuse("report", "sw", says="sw")


def test_missing_directory(refuse: Refuse, work: Path) -> None:
    refuse("report", "sw", says="sw")


def test_a_file_not_a_directory(refuse: Refuse, work: Path) -> None:
    Path("sw").write_text("not a sweep\n")
    refuse("report", "sw", says="sw")


def test_truncated_summary(refuse: Refuse, work: Path, finished_sweep: Path) -> None:
    shutil.copytree(finished_sweep, "sw")
    summary = next(Path("sw", "runs").iterdir()) / "summary.json"
    summary.write_bytes(summary.read_bytes()[:40])
    refuse("report", "sw", says="summary.json")


def test_garbage_sweep_json(refuse: Refuse, work: Path, finished_sweep: Path) -> None:
    shutil.copytree(finished_sweep, "sw")
    Path("sw", "sweep.json").write_bytes(b"\x00\x01 not json {")
    refuse("report", "sw", says="sweep.json")


def test_no_such_map_run(refuse: Refuse, work: Path, finished_sweep: Path) -> None:
    shutil.copytree(finished_sweep, "sw")
    refuse("report", "sw", "--map-run", "belvedere-f9-I-r1-s0", says="no such run")
