"""``report DIR``: a sweep directory that is missing, empty, or holds damaged files.

The report reads every input before it writes anything (docs/simulation.md "Where the
tool writes").
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from .conftest import Refuse, invoke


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


# --- a tampered run is left out, named, and the rest reported (issue 16 item 12) ----------


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory: pytest.TempPathFactory, finished_sweep: Path,
             data_dir: Path) -> Path:
    """The finished sweep plus a second run (fleet 4), by the real ``microtransit sweep``
    resuming it; and ``baseline/``, the report of the second run alone."""
    root = tmp_path_factory.mktemp("two-runs")
    shutil.copytree(finished_sweep, root / "sw")
    grid = root / "grid.toml"
    grid.write_text('[[product]]\nzone = "belvedere"\nfleet = [3, 4]\nsfl = "II"\n')
    code, err, _ = invoke(["sweep", str(grid), "--out", str(root / "sw"), "--executor",
                           "serial", "--data", str(data_dir)])
    assert code == 0, err
    shutil.copytree(root / "sw", root / "alone")
    shutil.rmtree(_tampered_run(root / "alone"))
    code, err, _ = invoke(["report", str(root / "alone"), "--out", str(root / "baseline")])
    assert code == 0, err
    return root


def _tampered_run(sweep: Path) -> Path:
    """The run the cases damage: the fleet-3 one."""
    return next(p for p in (sweep / "runs").iterdir() if "-f3-" in p.name)


def _edit_summary(**changes: Any) -> Callable[[Path], None]:
    def edit(run: Path) -> None:
        s = json.loads((run / "summary.json").read_text())
        for k, v in changes.items():
            if k.startswith("scenario."):
                s["scenario"][k.split(".", 1)[1]] = v
            else:
                s[k] = v
        (run / "summary.json").write_text(json.dumps(s))  # NaN and Infinity as JSON tokens
    return edit


def _garbage(name: str) -> Callable[[Path], None]:
    return lambda run: (run / name).write_bytes(b"\x00\x01 not parquet \xff" * 40)


TAMPERED: dict[str, tuple[Callable[[Path], None], str]] = {
    "wait-string": (_edit_summary(wait_mean_s="fast"), 'wait_mean_s = "fast"'),
    "fleet-string": (_edit_summary(**{"scenario.fleet": "3"}), "field 'fleet'"),
    "sfl-V": (_edit_summary(**{"scenario.sfl": "V"}), "field 'sfl'"),
    "wait-nan": (_edit_summary(wait_p95_s=float("nan")), "wait_p95_s = NaN"),
    "wait-null": (_edit_summary(wait_mean_s=None), "wait_mean_s = null"),
    "km-infinity": (_edit_summary(km_total=float("inf")), "km_total = Infinity"),
    "km-negative": (_edit_summary(empty_km=-4.0), "empty_km = -4.0"),
    "trips-garbage": (_garbage("trips.parquet"), "trips.parquet unreadable"),
    "legs-garbage": (_garbage("legs.parquet"), "legs.parquet unreadable"),
}


@pytest.mark.parametrize("case", list(TAMPERED))
def test_a_tampered_run_is_left_out_and_named(work: Path, two_runs: Path, case: str) -> None:
    edit, says = TAMPERED[case]
    shutil.copytree(two_runs / "sw", "sw")
    run = _tampered_run(Path("sw"))
    edit(run)
    code, err, _ = invoke(["report", "sw", "--out", "rep"])
    assert "Traceback" not in err, err
    assert code == 0, err
    warning = [line for line in err.splitlines() if line.startswith("WARNING")]
    assert len(warning) == 1, err
    assert run.name in warning[0]
    assert says in warning[0]
    page = Path("rep", "report.html").read_text()
    assert "Runs left out" in page
    assert run.name in page
    # every table is the report of the other run alone: the tampered one is in none
    for table in sorted((two_runs / "baseline" / "tables").iterdir()):
        assert Path("rep", "tables", table.name).read_text() == table.read_text(), table.name


def test_a_tampered_run_cannot_be_mapped(refuse: Refuse, work: Path, two_runs: Path) -> None:
    shutil.copytree(two_runs / "sw", "sw")
    run = _tampered_run(Path("sw"))
    _edit_summary(wait_mean_s="fast")(run)
    refuse("report", "sw", "--map-run", run.name, says=(run.name, "left out"))
