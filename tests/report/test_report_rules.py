"""The operating rules' tables in the sweep report (docs/operating-rules.md "Outputs"):
requests by status, KPIs per vehicle type and waits per group of requests, from the runs'
summaries, each only when a run has it (a report of runs without them is unchanged:
tests/report/test_report.py lists its tables)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from microtransit.config import Scenario
from microtransit.experiments import run_sweep
from microtransit.report import build_report
from microtransit.report.tables import request_group_table, status_table, vehicle_type_table

RULES: dict[int, dict[str, Any]] = {
    # per seed: what a run with fleet groups, promises and wheelchair riders adds
    0: {"served_rate": 0.9, "rejected_rate": 0.05, "cancelled_rate": 0.03,
        "no_show_rate": 0.02, "promises_late": 1,
        "by_vehicle_type": {
            "shuttle": {"vehicles": 3, "km": 300.0, "hours_in_service": 39.0,
                        "breaks_taken": 0, "trips": 100, "users": 120, "wait_mean_s": 300.0},
            "van": {"vehicles": 1, "km": 90.0, "hours_in_service": 7.0, "breaks_taken": 1,
                    "trips": 20, "users": 22, "wait_mean_s": 600.0}},
        "by_request_group": {
            "wheelchair": {"trips": 10, "served": 9, "wait_mean_s": 720.0,
                           "wait_p95_s": 1200.0},
            "other": {"trips": 120, "served": 111, "wait_mean_s": 300.0,
                      "wait_p95_s": 600.0}}},
    1: {"served_rate": 0.8, "rejected_rate": 0.15, "cancelled_rate": 0.05,
        "no_show_rate": 0.0, "promises_late": 0,
        "by_vehicle_type": {
            "shuttle": {"vehicles": 3, "km": 360.0, "hours_in_service": 39.0,
                        "breaks_taken": 0, "trips": 90, "users": 100, "wait_mean_s": 420.0},
            "van": {"vehicles": 1, "km": 110.0, "hours_in_service": 7.0, "breaks_taken": 1,
                    "trips": 16, "users": 16, "wait_mean_s": float("nan")}},
        "by_request_group": {
            "wheelchair": {"trips": 10, "served": 7, "wait_mean_s": 840.0,
                           "wait_p95_s": 1500.0},
            "other": {"trips": 120, "served": 99, "wait_mean_s": 420.0,
                      "wait_p95_s": 660.0}}},
}


def rules_run(scenario: Scenario, out_dir: Path) -> dict[str, Any]:
    from experiments.standin import fake_run

    return {**fake_run(scenario, out_dir), **RULES[scenario.seed]}


@pytest.fixture(scope="module")
def rules_sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("rules_sweep")
    scenarios = [Scenario(zone="belvedere", fleet=4, sfl="I", seed=s) for s in (0, 1)]
    assert run_sweep(scenarios, root, run_fn=rules_run).done == 2
    return root


def test_rule_tables_are_the_means_over_seeds(rules_sweep: Path, tmp_path: Path) -> None:
    rep = build_report(rules_sweep, out_dir=tmp_path / "rep")
    names = {p.name for p in rep.tables}
    assert {"requests_by_status.csv", "by_vehicle_type.csv", "by_request_group.csv"} <= names
    status = pd.read_csv(tmp_path / "rep" / "tables" / "requests_by_status.csv")
    assert status[["zone", "fleet", "sfl", "ridership", "n"]].values.tolist() == [
        ["belvedere", 4, "I", 1, 2]]
    row = status.iloc[0]
    assert (row.served_pct, row.rejected_pct, row.cancelled_pct, row.no_show_pct) == (
        pytest.approx(85.0), pytest.approx(10.0), pytest.approx(4.0), pytest.approx(1.0))
    assert row.promises_late == 0.5
    types = pd.read_csv(tmp_path / "rep" / "tables" / "by_vehicle_type.csv").set_index("type")
    assert types.loc["shuttle", "km"] == 330.0
    assert types.loc["shuttle", "wait_mean_min"] == 6.0  # (300 + 420) / 2 s
    assert types.loc["van", "breaks_taken"] == 1.0
    assert types.loc["van", "wait_mean_min"] == 10.0  # one seed's van carried no one: NaN
    groups = pd.read_csv(tmp_path / "rep" / "tables" / "by_request_group.csv").set_index("group")
    assert groups.loc["wheelchair", "served"] == 8.0
    assert groups.loc["wheelchair", "wait_mean_min"] == 13.0  # (720 + 840) / 2 s
    assert groups.loc["wheelchair", "wait_p95_min"] == 22.5
    assert groups.loc["other", "wait_p95_min"] == 10.5
    page = rep.html.read_text()
    for title in ("Requests by status", "Per vehicle type", "Per group of requests"):
        assert title in page


def test_no_rule_tables_without_the_rules() -> None:
    runs = pd.DataFrame({"zone": ["z"], "fleet": [2], "sfl": ["II"], "ridership": [1],
                         "served_rate": [1.0], "rejected_rate": [0.0],
                         "cancelled_rate": [0.0], "no_show_rate": [0.0],
                         "by_vehicle_type": [math.nan]})
    assert status_table(runs).empty
    assert vehicle_type_table(runs).empty
    assert request_group_table(runs).empty
    assert status_table(runs.drop(columns="served_rate")).empty  # an older summary
