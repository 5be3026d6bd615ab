"""Outputs the tool must refuse, before any work, leaving everything as it was.

docs/simulation.md "Outputs": ``--out`` is a new path, an empty directory or an earlier
output of the same kind (replaced only with ``--force`` and only when it holds nothing
else); a file output exists only with ``--force``. Each case puts an obstacle in the
working directory and checks the refusal (one line, exit 2) and that nothing changed.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from microtransit.base.outputs import write_marker

from .conftest import Refuse

Setup = Callable[[Path], None]


def _nothing(work: Path) -> None:
    pass


def _file(name: str) -> Setup:
    def make(work: Path) -> None:
        (work / name).write_text("someone's notes\n")
    return make


def _foreign_dir(work: Path) -> None:
    (work / "d").mkdir()
    (work / "d" / "ch1.tex").write_text("\\chapter{Introduction}\n")


def _marked(kind: str, *, foreign: bool = False, name: str = "prev") -> Setup:
    """A directory ``name`` the tool wrote as a ``kind`` output (plus a foreign file)."""
    files = {"run": ("summary.json", "config.toml", "trips.parquet"),
             "plan": ("plan.csv", "plan.json", "plan.html", "runs.json"),
             "sweep": ("sweep.json",), "report": ("report.html", "map.html")}[kind]

    def make(work: Path) -> None:
        d = work / name
        d.mkdir()
        for f in files:
            (d / f).write_text("{}\n")
        write_marker(d, kind)  # type: ignore[arg-type]
        if foreign:
            (d / "notes.txt").write_text("mine, not the tool's\n")
    return make


def _legacy_run(work: Path) -> None:
    """A version 0.1 run directory (no marker): summary.json and config.toml."""
    (work / "prev").mkdir()
    (work / "prev" / "summary.json").write_text("{}\n")
    (work / "prev" / "config.toml").write_text('zone = "belvedere"\n')


# (setup, --out value, extra flags, what the message must say)
DIR_CASES: dict[str, tuple[Setup, str, tuple[str, ...], str]] = {
    "existing-file": (_file("f.txt"), "f.txt", (), "is not a directory"),
    "foreign-dir": (_foreign_dir, "d", (), "ch1.tex"),
    "foreign-dir-force": (_foreign_dir, "d", ("--force",), "ch1.tex"),
    "empty-string": (_nothing, "", (), "field '--out'"),
    "dot": (_nothing, ".", (), "working or home directory"),
    "proc": (_nothing, "/proc/x", (), "cannot write here"),
    "under-a-file": (_file("file.txt"), "file.txt/sub", (), "is a file"),
    "under-a-file-deep": (_file("file.txt"), "file.txt/a/b", (), "is a file"),
}

DIR_COMMANDS: dict[str, tuple[str, ...]] = {
    "run": ("run", "--quiet"),
    "sweep": ("sweep", "paper"),
    "plan": ("plan",),
}


def _drop_force(command: str, flags: tuple[str, ...]) -> tuple[str, ...]:
    return () if command == "sweep" else flags  # sweep has no --force: it resumes


@pytest.mark.parametrize("command", list(DIR_COMMANDS))
@pytest.mark.parametrize("case", list(DIR_CASES))
def test_directory_output_refused(refuse: Refuse, work: Path, command: str, case: str) -> None:
    setup, out, flags, says = DIR_CASES[case]
    setup(work)
    refuse(*DIR_COMMANDS[command], "--out", out, *_drop_force(command, flags),
           says=(says, "field '--out'"))


# earlier outputs of the tool, and outputs of another kind
EARLIER_CASES: dict[str, tuple[str, Setup, tuple[str, ...], str]] = {
    "run-rerun-no-force": ("run", _marked("run"), (), "pass --force"),
    "run-rerun-force-foreign": ("run", _marked("run", foreign=True), ("--force",), "notes.txt"),
    # no marker: not proven the tool's, even with --force (issue: old-format outputs)
    "run-legacy-no-force": ("run", _legacy_run, (), "to rerun it"),
    "run-legacy-force": ("run", _legacy_run, ("--force",), "did not write"),
    "run-into-sweep": ("run", _marked("sweep"), ("--force",), "is a sweep directory"),
    "run-into-plan": ("run", _marked("plan"), ("--force",), "is a plan directory"),
    "plan-rerun-no-force": ("plan", _marked("plan"), (), "pass --force"),
    "plan-rerun-force-foreign": ("plan", _marked("plan", foreign=True), ("--force",),
                                 "notes.txt"),
    "plan-into-run": ("plan", _marked("run"), ("--force",), "is a run directory"),
    "sweep-into-run": ("sweep", _marked("run"), (), "is a run directory"),
    "sweep-into-plan": ("sweep", _marked("plan"), (), "is a plan directory"),
}


@pytest.mark.parametrize("case", list(EARLIER_CASES))
def test_earlier_output_kept(refuse: Refuse, work: Path, case: str) -> None:
    command, setup, flags, says = EARLIER_CASES[case]
    setup(work)
    refuse(*DIR_COMMANDS[command], "--out", "prev", *flags, says=(says, "prev"))


def test_real_earlier_run_with_a_foreign_file_is_kept(refuse: Refuse, work: Path,
                                                      finished_run: Path) -> None:
    """A run directory the tool really wrote, plus someone's file: --force refuses it."""
    shutil.copytree(finished_run, work / "prev")
    (work / "prev" / "analysis.ipynb").write_text("{}\n")
    refuse("run", "--quiet", "--out", "prev", "--force", says="analysis.ipynb")


def test_real_earlier_run_without_force(refuse: Refuse, work: Path,
                                        finished_run: Path) -> None:
    shutil.copytree(finished_run, work / "prev")
    refuse("run", "--quiet", "--out", "prev", says="pass --force")


# file outputs: demand --out and zone show --map
FILE_CASES: dict[str, tuple[Setup, str, tuple[str, ...], str]] = {
    "existing-file": (_file("out.x"), "out.x", (), "pass --force"),
    "directory": (_foreign_dir, "d", (), "is a directory"),
    "directory-force": (_foreign_dir, "d", ("--force",), "is a directory"),
    "empty-dir": (lambda w: (w / "e").mkdir(), "e", ("--force",), "is a directory"),
    "empty-string": (_nothing, "", (), "is a directory"),
    "proc": (_nothing, "/proc/x.out", (), "cannot write here"),
    "under-a-file": (_file("file.txt"), "file.txt/sub.out", (), "is a file"),
}

FILE_COMMANDS: dict[str, tuple[tuple[str, ...], str]] = {
    "demand": (("demand", "belvedere"), "--out"),
    "zone-show-map": (("zone", "show", "belvedere"), "--map"),
}


@pytest.mark.parametrize("command", list(FILE_COMMANDS))
@pytest.mark.parametrize("case", list(FILE_CASES))
def test_file_output_refused(refuse: Refuse, work: Path, data_dir: Path, command: str,
                             case: str) -> None:
    setup, out, flags, says = FILE_CASES[case]
    setup(work)
    args, flag = FILE_COMMANDS[command]
    refuse(*args, "--data", data_dir, flag, out, *flags, says=(says, f"field '{flag}'"))


def test_demand_unknown_file_type(refuse: Refuse, work: Path, data_dir: Path) -> None:
    refuse("demand", "belvedere", "--data", data_dir, "--out", "day.txt",
           says="unknown request file type")


# report --out
REPORT_CASES: dict[str, tuple[Setup, str]] = {
    "existing-file": (_file("f.txt"), "f.txt"),
    "proc": (_nothing, "/proc/x"),
    "under-a-file": (_file("file.txt"), "file.txt/sub"),
    "foreign-dir": (_foreign_dir, "d"),
    "earlier-report-with-foreign-file": (_marked("report", foreign=True), "prev"),
    "a-run-directory": (_marked("run"), "prev"),
    "a-sweep-directory": (_marked("sweep"), "prev"),
}


@pytest.mark.parametrize("case", list(REPORT_CASES))
def test_report_output_refused(refuse: Refuse, work: Path, finished_sweep: Path,
                               case: str) -> None:
    shutil.copytree(finished_sweep, work / "sw")
    setup, out = REPORT_CASES[case]
    setup(work)
    refuse("report", "sw", "--out", out, says="field '--out'")

