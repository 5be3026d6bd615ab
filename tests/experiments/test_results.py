"""Which finished runs count as results: every summary.json field against its schema, the
scenario against the run's directory name, the tables readable (issue 16 item 12)."""

from __future__ import annotations

import json
import logging
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from microtransit.config import Scenario
from microtransit.errors import InputError
from microtransit.experiments import ResultStore
from microtransit.experiments.results import run_problem
from microtransit.experiments.store import Task, execute, run_key

from .standin import fake_run

Summary = dict[str, Any]


@pytest.fixture(scope="module")
def good_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("results")
    sc = Scenario(zone="belvedere", fleet=3)
    assert execute(Task(run_key(sc), sc.to_dict(), str(root), fake_run)).ok
    return root / "runs" / run_key(sc)


def _set(name: str, value: Any) -> Callable[[Summary], None]:
    return lambda s: s.__setitem__(name, value)


def _scenario(name: str, value: Any) -> Callable[[Summary], None]:
    return lambda s: s["scenario"].__setitem__(name, value)


def _km_short(s: Summary) -> None:
    s["km_per_vehicle"] = s["km_per_vehicle"][:-1]


def _km_doubled(s: Summary) -> None:
    s["km_total"] = 2 * s["km_total"]


#: case -> (the edit of summary.json, what the reason says)
CASES: dict[str, tuple[Callable[[Summary], None], str]] = {
    "wait-string": (_set("wait_mean_s", "fast"), 'wait_mean_s = "fast"'),
    "wait-nan": (_set("wait_p95_s", float("nan")), "wait_p95_s = NaN"),
    "wait-infinity": (_set("wait_max_s", float("inf")), "wait_max_s = Infinity"),
    "wait-null": (_set("wait_sd_s", None), "wait_sd_s = null"),
    "wait-negative": (_set("travel_mean_s", -1.0), "travel_mean_s = -1.0"),
    "wait-bool": (_set("travel_p95_s", True), "travel_p95_s = true"),
    "mean-above-max": (_set("wait_mean_s", 1e6), "above wait_max_s"),
    "requests-string": (_set("requests", "39"), 'requests = "39"'),
    "requests-fraction": (_set("requests", 39.5), "requests = 39.5"),
    "users-below-requests": (_set("users", 3), "users = 3 below requests"),
    "km-negative": (_set("empty_km", -2.0), "empty_km = -2.0"),
    "km-string": (_set("km_total", "many"), 'km_total = "many"'),
    "part-above-total": (_set("shared_km", 1e4), "shared_km"),
    "km-per-vehicle-short": (_km_short, "km_per_vehicle has 2 shuttles, its scenario 3"),
    "km-per-vehicle-word": (_set("km_per_vehicle", "lots"), "km_per_vehicle"),
    "km-total-not-the-sum": (_km_doubled, "km_per_vehicle sums to"),
    "rate-above-one": (_set("ridesharing_rate", 1.5), "ridesharing_rate = 1.5"),
    "wall-string": (_set("wall_s", "slow"), 'wall_s = "slow"'),
    "field-missing": (lambda s: s.pop("wait_p95_s"), "has no wait_p95_s"),
    "fleet-string": (_scenario("fleet", "3"), "field 'fleet'"),
    "sfl-unknown": (_scenario("sfl", "V"), "field 'sfl'"),
    "scenario-edited": (_scenario("fleet", 5), "directory name"),
    "scenario-not-a-table": (_set("scenario", [1]), "scenario is not a table"),
}


def _judge(run: Path, summary: Summary) -> str | None:
    """What the store decides of the run in ``run`` with ``summary``, as
    :meth:`ResultStore.load_results` does: its key, then its content."""
    try:
        scenario = ResultStore(run.parent.parent).run_scenario(run.name, summary)
    except InputError as exc:
        return str(exc)
    return run_problem(run, summary, scenario)


@pytest.mark.parametrize("case", list(CASES))
def test_a_tampered_summary_is_named(good_run: Path, tmp_path: Path, case: str) -> None:
    edit, says = CASES[case]
    run = tmp_path / "runs" / good_run.name
    shutil.copytree(good_run, run)
    summary = json.loads((run / "summary.json").read_text())
    edit(summary)
    problem = _judge(run, summary)
    assert problem is not None
    assert says in problem


def test_a_sound_run_passes(good_run: Path) -> None:
    assert _judge(good_run, json.loads((good_run / "summary.json").read_text())) is None


@pytest.mark.parametrize(("table", "damage"), [
    ("trips.parquet", lambda b: b[: len(b) // 2]),
    ("legs.parquet", lambda b: b"PAR1" + b"\x00" * 64 + b"PAR1"),
    ("trips.parquet", lambda b: b"not parquet at all\n"),
])
def test_an_unreadable_table_is_named(good_run: Path, tmp_path: Path, table: str,
                                      damage: Callable[[bytes], bytes]) -> None:
    run = tmp_path / "runs" / good_run.name
    shutil.copytree(good_run, run)
    (run / table).write_bytes(damage((run / table).read_bytes()))
    problem = _judge(run, json.loads((run / "summary.json").read_text()))
    assert problem is not None
    assert f"{table} unreadable" in problem


def test_the_store_leaves_bad_runs_out_with_a_warning(
        good_run: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    other = Scenario(zone="belvedere", fleet=4)
    assert execute(Task(run_key(other), other.to_dict(), str(tmp_path), fake_run)).ok
    shutil.copytree(good_run, tmp_path / "runs" / good_run.name)
    (tmp_path / "runs" / good_run.name / "summary.json").write_text('{"requests": ')
    store = ResultStore(tmp_path)
    with caplog.at_level(logging.WARNING, logger="microtransit"):
        runs, left_out = store.load_results()
    assert list(runs["key"]) == [run_key(other)]
    assert [lo.key for lo in left_out] == [good_run.name]
    assert "summary.json" in left_out[0].reason
    assert any(good_run.name in r.getMessage() and "left out" in r.getMessage()
               for r in caplog.records)
    # every run left out: one error naming the first and why
    shutil.rmtree(tmp_path / "runs" / run_key(other))
    with pytest.raises(InputError, match=f"all 1 finished runs are left out .{good_run.name}"):
        store.load_results()
