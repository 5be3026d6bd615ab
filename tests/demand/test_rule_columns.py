"""The request file's operating-rule columns (docs/operating-rules.md): read, kept in
request order when the day is sorted, and written back exactly."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from microtransit.demand import read_requests, write_requests
from microtransit.demand.io import demand_from_frame
from microtransit.zone.model import Zone


@pytest.fixture
def rules_frame(requests_frame: pd.DataFrame) -> pd.DataFrame:
    df = requests_frame.iloc[::-1].reset_index(drop=True)  # c, b, a: sorted when read
    df["t_booked"] = ["", "20000", ""]
    df["t_cancel"] = ["41000", "", ""]
    df["no_show"] = ["false", "TRUE", "0"]
    return df


def test_rule_columns_follow_their_rows(grid: Zone, rules_frame: pd.DataFrame) -> None:
    d = demand_from_frame(rules_frame, grid)
    assert d.request_id == ("a", "b", "c")
    np.testing.assert_array_equal(d.t_booked, [np.nan, 20000.0, np.nan])
    np.testing.assert_array_equal(d.t_cancel, [np.nan, np.nan, 41000.0])
    assert list(d.no_show) == [False, True, False]
    np.testing.assert_array_equal(d.t_known, [25200.0, 20000.0, 40000.5])
    assert d.has_rules
    sub = d.select([2, 1])
    assert sub.request_id == ("b", "c")
    assert list(sub.no_show) == [True, False]


def test_a_file_without_them_has_none(grid: Zone, requests_frame: pd.DataFrame) -> None:
    d = demand_from_frame(requests_frame, grid)
    assert not d.has_rules
    assert np.isnan(d.t_booked).all()
    assert "t_booked" not in d.to_frame(grid).columns  # files without rules stay as they were


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_rule_columns_round_trip(grid: Zone, rules_frame: pd.DataFrame, tmp_path,
                                 suffix: str) -> None:
    d = demand_from_frame(rules_frame, grid)
    path = tmp_path / f"day{suffix}"
    write_requests(d, grid, path)
    back = read_requests(path, grid)
    np.testing.assert_array_equal(back.t_booked, d.t_booked)
    np.testing.assert_array_equal(back.t_cancel, d.t_cancel)
    np.testing.assert_array_equal(back.no_show, d.no_show)
