"""``plan --force`` over an earlier plan whose ``runs.json`` (the rerun cache) was damaged
or edited: never a traceback, never a KPI taken on trust (issue 16 item 11).

The earlier plan is written by the real CLI on a two-request day (SFLs II and I, fleets
1 and 2, a target no fleet meets: six runs). A ``runs.json`` edited after the plan was
written no longer matches the plan's signed marker, so ``--force`` refuses the directory
before any work (docs/simulation.md "Where the tool writes"). Behind that, the cache is
still not trusted: each case damages ``runs.json`` and re-signs the marker (as a bug of
the tool, or another version, would write it), reruns with ``--force`` and must get exit
0, a warning naming ``runs.json`` or the cached run, the entries it could not trust
simulated again, and the very plan the untouched runs give.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from microtransit.base.outputs import update_marker

from .conftest import Refuse, invoke

Runs = dict[str, dict[str, Any]]


def _plan_args(root: Path, out: Path, data_dir: Path) -> list[str]:
    return ["plan", "--config", str(root / "short.toml"), "--requests", str(root / "day.csv"),
            "--sfl", "II,I", "--seeds", "2", "--start", "1", "--max-fleet", "2",
            "--target-min", "0.01", "--executor", "serial", "--out", str(out),
            "--data", str(data_dir)]


@pytest.fixture(scope="module")
def earlier_plan(tmp_path_factory: pytest.TempPathFactory, data_dir: Path,
                 stops: tuple[str, str, str]) -> Path:
    root = tmp_path_factory.mktemp("plan")
    a, b, c = stops
    (root / "short.toml").write_text("service_start_s = 25000\nservice_end_s = 26800\n")
    (root / "day.csv").write_text(
        "request_id,user_id,passengers,pickup_stop,dropoff_stop,t_request\n"
        f"q1,u1,1,{a},{b},25200\nq2,u2,2,{b},{c},25300\n")
    code, err, _ = invoke(_plan_args(root, root / "p", data_dir))
    assert code == 0, err
    return root


def _signed(runs: Runs) -> dict[str, Any]:
    """runs.json as the plan writes it, for ``runs`` (the checksum recomputed)."""
    text = json.dumps(runs, sort_keys=True, separators=(",", ":"))
    return {"format": 2, "sha256": hashlib.sha256(text.encode()).hexdigest(), "runs": runs}


def _first(runs: Runs) -> dict[str, Any]:
    return runs[sorted(runs)[0]]


def _set(field: str, value: Any) -> Callable[[Runs], Any]:
    def edit(runs: Runs) -> Any:
        _first(runs)[field] = value
        return _signed(runs)
    return edit


def _all_waits_zero(runs: Runs) -> Any:  # a hand edit: the checksum is left as it was
    for r in runs.values():
        r.update(wait_p95_s=0.0, wait_mean_s=0.0, wait_max_s=0.0)
    return None


def _drop(field: str) -> Callable[[Runs], Any]:
    def edit(runs: Runs) -> Any:
        del _first(runs)[field]
        return _signed(runs)
    return edit


def _counts(requests: int, users: int) -> Callable[[Runs], Any]:
    def edit(runs: Runs) -> Any:
        _first(runs).update(requests=requests, users=users)
        return _signed(runs)
    return edit


#: case -> (edit of the runs returning the new runs.json content, or None to keep the
#: rest of the file as it was; what the warning says; how many runs are simulated again)
CASES: dict[str, tuple[Callable[[Runs], Any], str, int]] = {
    "kpi-string": (_set("wait_p95_s", "fast"), "wait_p95_s", 1),
    "kpi-null": (_set("wait_p95_s", None), "wait_p95_s", 1),
    "kpi-nan": (_set("wait_mean_s", float("nan")), "wait_mean_s", 1),
    "kpi-infinity": (_set("travel_p95_s", float("inf")), "travel_p95_s", 1),
    "kpi-negative": (_set("wait_max_s", -5.0), "wait_max_s", 1),
    "kpi-bool": (_set("travel_mean_s", True), "travel_mean_s", 1),
    "requests-string": (_set("requests", "2"), "requests", 1),
    "requests-fraction": (_set("requests", 2.5), "requests", 1),
    "users-below-requests": (_set("users", 1), "users", 1),
    "mean-above-max": (_set("wait_mean_s", 1e5), "largest wait", 1),
    "field-missing": (_drop("wait_p95_s"), "wait_p95_s", 1),
    "entry-not-an-object": (lambda r: _signed({**r, sorted(r)[0]: [1, 2]}),
                            "not a JSON object", 1),
    "key-not-a-hash": (lambda r: _signed({**r, "../../etc": _first(r)}), "scenario hash", 0),
    "counts-unlike-the-day": (_counts(3, 4), "its day of requests has 2 and 3", 1),
    "users-over-capacity": (_counts(2, 13), "dispatch.capacity", 1),
    "values-edited": (_all_waits_zero, "checksum", 6),
    "old-format": (lambda r: r, "format 2", 6),
    "not-an-object": (lambda r: [1, 2, 3], "format 2", 6),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_damaged_cache_is_not_trusted(earlier_plan: Path, data_dir: Path, work: Path,
                                        case: str) -> None:
    edit, says, resimulated = CASES[case]
    out = work / "p"
    shutil.copytree(earlier_plan / "p", out)
    cache = json.loads((out / "runs.json").read_text())
    new = edit(json.loads(json.dumps(cache["runs"])))
    if new is None:  # edited in place, the rest of the file kept
        new = {**cache, "runs": cache["runs"]}
        _all_waits_zero(new["runs"])
    (out / "runs.json").write_text(json.dumps(new))
    update_marker(out, "plan", ["runs.json"])
    code, err, stdout = invoke([*_plan_args(earlier_plan, out, data_dir), "--force"])
    assert "Traceback" not in err, err
    assert code == 0, err
    assert says in err, err
    assert "WARNING" in err, err
    assert f"{resimulated} runs simulated, {6 - resimulated} reused" in stdout, stdout
    # the plan the untouched runs give: no fleet meets, both levels evaluated at 1 and 2
    assert (out / "plan.csv").read_text() == (earlier_plan / "p" / "plan.csv").read_text()


def test_unreadable_cache_bytes(earlier_plan: Path, data_dir: Path, work: Path) -> None:
    out = work / "p"
    shutil.copytree(earlier_plan / "p", out)
    (out / "runs.json").write_bytes(b"\xff\xfe\x00garbage{")
    update_marker(out, "plan", ["runs.json"])
    code, err, stdout = invoke([*_plan_args(earlier_plan, out, data_dir), "--force"])
    assert code == 0, err
    assert "runs.json: unreadable" in err, err
    assert "6 runs simulated, 0 reused" in stdout


def test_an_edited_cache_stops_the_replace(earlier_plan: Path, data_dir: Path, work: Path,
                                           refuse: Refuse) -> None:
    """Edited by hand after the plan was written: the plan directory is not the tool's as
    it was, so it is refused up front, naming the file, and nothing is simulated."""
    out = work / "p"
    shutil.copytree(earlier_plan / "p", out)
    cache = json.loads((out / "runs.json").read_text())
    _all_waits_zero(cache["runs"])
    (out / "runs.json").write_text(json.dumps(cache))
    refuse(*_plan_args(earlier_plan, out, data_dir), "--force", says="runs.json")
