"""What a reader sees in the report: counts as counts, fleets in words, short totals in
seconds, spread bars that fit their data, and a slider date only where the run has one."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
import pytest

from microtransit.config import Scenario
from microtransit.report.html import duration
from microtransit.report.maps import DEFAULT_DATE, run_date
from microtransit.report.plots import fleet_label, plot_ridesharing
from microtransit.report.tables import scenario_stats, waits_table

matplotlib.use("Agg")


def runs(rates: list[float], requests: list[int]) -> pd.DataFrame:
    n = len(rates)
    return pd.DataFrame({
        "zone": ["belvedere"] * n, "fleet": [3] * n, "sfl": ["I"] * n, "ridership": [1] * n,
        "seed": list(range(n)), "requests": requests, "users": requests,
        "ridesharing_rate": rates, "wait_mean_s": [300.0] * n, "wait_sd_s": [60.0] * n,
        "wait_p95_s": [500.0] * n, "travel_mean_s": [400.0] * n, "travel_sd_s": [90.0] * n,
    })


def test_seed_sd_and_the_ridesharing_bars() -> None:
    stats = scenario_stats(runs([0.03, 0.08], [39, 39]))
    sd = float(np.std([3.0, 8.0], ddof=1))  # percent
    assert stats["ridesharing_rate_seed_sd"].iloc[0] * 100 == pytest.approx(sd)
    ax = plot_ridesharing(stats, "belvedere").axes[0]
    (bar,) = [c for c in ax.containers if hasattr(c, "lines")]
    segments = bar.lines[2][0].get_segments()
    lo, hi = segments[0][:, 1]
    assert (lo, hi) == pytest.approx((5.5 - sd, 5.5 + sd))  # +-1 sd, not a 95% CI of 2 seeds
    assert ax.get_title() == "Belvedere, 3 shuttles"
    one = scenario_stats(runs([0.05], [39]))
    assert np.isnan(one["ridesharing_rate_seed_sd"].iloc[0])


def test_requests_are_a_count_when_every_seed_agrees() -> None:
    same = waits_table(scenario_stats(runs([0.1, 0.2], [39, 39])))
    assert str(same["requests"].dtype) == "Int64"
    assert same["requests"].iloc[0] == 39
    differ = waits_table(scenario_stats(runs([0.1, 0.2], [78, 79])))
    assert differ["requests"].iloc[0] == pytest.approx(78.5)


@pytest.mark.parametrize(("seconds", "text"), [
    (2.04, "2.0 s"), (59.9, "59.9 s"), (60.0, "1.0 min"), (90.0, "1.5 min"),
    (7200.0, "2.0 h")])
def test_duration(seconds: float, text: str) -> None:
    assert duration(seconds) == text


def test_fleet_label() -> None:
    assert (fleet_label(1), fleet_label(4)) == ("1 shuttle", "4 shuttles")


def test_the_slider_date_is_the_runs(tmp_path: Path) -> None:
    def run(**fields: str) -> Path:
        d = tmp_path / "-".join(fields) if fields else tmp_path / "base"
        d.mkdir()
        (d / "config.toml").write_text(Scenario(**fields).to_toml())  # type: ignore[arg-type]
        return d

    assert run_date(run()) == DEFAULT_DATE  # the synthetic base day
    assert run_date(run(day="2022-09-07")) == dt.date(2022, 9, 7)
    assert run_date(run(requests_file="my-day.csv")) is None  # a file: no date assumed
    assert run_date(tmp_path / "nothing") is None
