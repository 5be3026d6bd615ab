"""Nothing the tool did not write is ever touched: each case starts from a user's files.

docs/simulation.md "Where the tool writes": a marker is a signed record of every file the
tool wrote (size and sha256); a directory is replaced only when its whole tree is exactly
that. Each case below is one way a hostile trial lost a user's files; each must now be a
refusal (one line, exit 2) with every file as it was.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import pytest

from microtransit.base.outputs import MARKER

from .conftest import Refuse, invoke, snapshot


def _thesis(d: Path) -> None:
    d.mkdir()
    (d / "thesis.tex").write_text("\\documentclass{book}\n")
    (d / "results.csv").write_text("fleet,wait\n3,412\n")


def _entry(p: Path) -> dict[str, object]:
    return {"size": p.stat().st_size, "sha256": hashlib.sha256(p.read_bytes()).hexdigest()}


def _forged_v1(d: Path, kind: str) -> None:
    """What the earlier tool trusted: a hand-made marker listing the user's files."""
    (d / MARKER).write_text(json.dumps({"kind": kind, "files": ["thesis.tex", "results.csv"]}))


def _forged_v2(d: Path, kind: str) -> None:
    """A marker in today's format with the right sizes and hashes, signed by nobody."""
    files = {n: _entry(d / n) for n in ("thesis.tex", "results.csv")}
    (d / MARKER).write_text(json.dumps({"kind": kind, "format": 2, "files": files,
                                        "dirs": [], "mac": "0" * 64}))


@pytest.mark.parametrize("forge", [_forged_v1, _forged_v2])
def test_forged_run_marker_with_force(refuse: Refuse, work: Path, forge: object) -> None:
    _thesis(work / "d")
    forge(work / "d", "run")  # type: ignore[operator]
    refuse("run", "--quiet", "--out", "d", "--force", says=("does not verify", "field '--out'"))


def test_a_real_marker_copied_over_a_users_files(refuse: Refuse, work: Path,
                                                 finished_run: Path) -> None:
    """A valid marker, but of other files: the user's are not what it records."""
    _thesis(work / "d")
    shutil.copy(finished_run / MARKER, work / "d" / MARKER)
    refuse("run", "--quiet", "--out", "d", "--force", says="thesis.tex")


@pytest.mark.parametrize("forge", [_forged_v1, _forged_v2])
def test_forged_report_marker(refuse: Refuse, work: Path, finished_sweep: Path,
                              forge: object) -> None:
    """A report is rebuilt without --force: a forged report marker must not let it."""
    shutil.copytree(finished_sweep, work / "sw")
    _thesis(work / "d")
    forge(work / "d", "report")  # type: ignore[operator]
    refuse("report", "sw", "--out", "d", says="does not verify")


@pytest.fixture
def built_report(work: Path, finished_sweep: Path) -> Path:
    shutil.copytree(finished_sweep, work / "sw")
    code, err, _ = invoke(["report", "sw", "--out", "rep"])
    assert code == 0, err
    return work / "rep"


@pytest.mark.parametrize("added", ["figures/annotated.png", "tables/extra.csv",
                                   "figures/mine/deep.txt", "notes/todo.md"])
def test_report_rebuild_keeps_files_in_subdirectories(refuse: Refuse, built_report: Path,
                                                      added: str) -> None:
    p = built_report / added
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text("mine\n")
    refuse("report", "sw", "--out", "rep", says=added.split("/")[0])


def test_report_rebuild_keeps_an_edited_file(refuse: Refuse, built_report: Path) -> None:
    html = built_report / "report.html"
    html.write_text(html.read_text() + "<!-- my annotations -->\n")
    refuse("report", "sw", "--out", "rep", says="report.html")


def test_report_rebuild_replaces_its_own(work: Path, built_report: Path) -> None:
    code, err, _ = invoke(["report", "sw", "--out", "rep"])
    assert code == 0, err
    assert (built_report / "report.html").is_file()
    assert not list(work.glob(".rep.*")), "litter left beside the report"


def test_a_users_sweep_json_is_not_a_sweep(refuse: Refuse, work: Path) -> None:
    d = work / "d"
    (d / ".tmp" / "my_drafts").mkdir(parents=True)
    (d / ".tmp" / "my_drafts" / "chapter2.tex").write_text("\\chapter{Two}\n")
    (d / "sweep.json").write_text('{"my": "own notes"}\n')
    (work / "grid.toml").write_text('[[product]]\nzone = "belvedere"\nfleet = 3\n')
    refuse("sweep", "grid.toml", "--out", "d", says="did not write")


def test_an_edited_sweep_json_is_not_overwritten(refuse: Refuse, work: Path,
                                                 finished_sweep: Path) -> None:
    shutil.copytree(finished_sweep, work / "sw")
    (work / "sw" / "sweep.json").write_text('{"runs": [], "mine": true}\n')
    (work / "grid.toml").write_text('[[product]]\nzone = "belvedere"\nfleet = 3\n')
    refuse("sweep", "grid.toml", "--out", "sw", says="sweep.json")


@pytest.mark.parametrize("names", [("summary.json", "config.toml"),
                                   ("summary.json", "config.toml", "trips.parquet")])
def test_old_format_run_refused_up_front(refuse: Refuse, work: Path,
                                         names: tuple[str, ...]) -> None:
    (work / "d").mkdir()
    for n in names:
        (work / "d" / n).write_text('zone = "belvedere"\n')
    err = refuse("run", "--quiet", "--out", "d", "--force", says="did not write")
    assert "microtransit run --config d/config.toml" in err  # how to reuse it


def test_old_format_report_refused_up_front(refuse: Refuse, work: Path,
                                            finished_sweep: Path) -> None:
    shutil.copytree(finished_sweep, work / "sw")
    (work / "d" / "figures").mkdir(parents=True)
    (work / "d" / "report.html").write_text("<html>mine</html>\n")
    refuse("report", "sw", "--out", "d", says="did not write")


@pytest.mark.parametrize("command", ["run", "report", "plan"])
def test_out_a_symlink_to_an_empty_directory(refuse: Refuse, work: Path,
                                             finished_sweep: Path, command: str) -> None:
    (work / "real").mkdir()
    (work / "link").symlink_to(work / "real")
    args = {"run": ("run", "--quiet"), "plan": ("plan",), "report": ("report", "sw")}[command]
    if command == "report":
        shutil.copytree(finished_sweep, work / "sw")
    refuse(*args, "--out", "link", says="symbolic link")


def test_out_a_symlink_to_an_earlier_run(refuse: Refuse, work: Path,
                                         finished_run: Path) -> None:
    shutil.copytree(finished_run, work / "real")
    (work / "link").symlink_to(work / "real")
    refuse("run", "--quiet", "--out", "link", "--force", says="symbolic link")


def test_symlink_inside_an_earlier_run_is_foreign(refuse: Refuse, work: Path,
                                                  finished_run: Path) -> None:
    """A link the user put in a run is not followed, and stops the replace."""
    shutil.copytree(finished_run, work / "prev")
    (work / "mine").mkdir()
    (work / "mine" / "data.csv").write_text("a\n")
    (work / "prev" / "mine").symlink_to(work / "mine")
    refuse("run", "--quiet", "--out", "prev", "--force", says="mine")


def test_forced_rerun_replaces_a_real_run(work: Path, finished_run: Path,
                                          data_dir: Path) -> None:
    shutil.copytree(finished_run, work / "prev")
    before = snapshot(work / "prev")
    code, err, _ = invoke(["run", "--quiet", "--zone", "belvedere", "--fleet", "3", "--sfl",
                           "II", "--data", str(data_dir), "--out", "prev", "--force"])
    assert code == 0, err
    assert snapshot(work / "prev").keys() == before.keys()
    assert sorted(p.name for p in work.iterdir()) == ["prev"]  # no litter beside it
    assert os.path.isfile(work / "prev" / MARKER)
