"""Request files: round trips, byte-identical writes, and one clear error per bad input."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from microtransit.demand import Demand, read_history, read_requests, write_requests
from microtransit.demand.io import demand_from_frame
from microtransit.errors import InputError
from microtransit.zone import Zone


def test_from_frame_sorts_and_maps_stops(grid: Zone, requests_frame: pd.DataFrame) -> None:
    d = demand_from_frame(requests_frame.iloc[::-1].reset_index(drop=True), grid)
    assert d.request_id == ("a", "b", "c")  # sorted by (t_request, request_id)
    assert list(d.pickup) == [0, 5, 3]
    assert list(d.dropoff) == [5, 0, 12]
    assert d.n_requests == 3
    assert d.n_users == 7
    assert d.day == "2022-08-31"
    assert d.kind == ("station", "station", "direct")
    assert d[2].passengers == 4
    assert list(d.trips_per_hour(start_h=6, end_h=12)) == [0, 2, 0, 0, 0, 1]


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_round_trip_is_exact_and_bytes_repeat(grid: Zone, requests_frame: pd.DataFrame,
                                              tmp_path, suffix: str) -> None:
    d = demand_from_frame(requests_frame, grid)
    a, b = tmp_path / f"a{suffix}", tmp_path / f"b{suffix}"
    write_requests(d, grid, a)
    write_requests(demand_from_frame(requests_frame, grid), grid, b)
    assert a.read_bytes() == b.read_bytes()
    back = read_requests(a, grid)
    assert back.request_id == d.request_id
    assert back.user_id == d.user_id
    np.testing.assert_array_equal(back.t_request, d.t_request)
    np.testing.assert_array_equal(back.pickup, d.pickup)
    np.testing.assert_array_equal(back.passengers, d.passengers)
    assert back.kind == d.kind
    assert back.day == d.day
    assert not list(tmp_path.glob(".*.tmp"))  # atomic write left nothing behind


def _write_csv(df: pd.DataFrame, path) -> None:  # type: ignore[no-untyped-def]
    df.to_csv(path, index=False)


BAD_CASES = [
    # (column, row index 0-based, new value, field named, words in the message)
    ("pickup_stop", 1, "nowhere", "pickup_stop", "unknown stop"),
    ("dropoff_stop", 2, "s99", "dropoff_stop", "unknown stop"),
    ("passengers", 1, 7, "passengers", "capacity"),
    ("passengers", 0, 0, "passengers", "outside 1..6"),
    ("passengers", 2, "two", "passengers", "integer"),
    ("passengers", 2, "1.5", "passengers", "integer"),
    ("dropoff_stop", 1, "s5", "dropoff_stop", "equals pickup"),
    ("t_request", 0, 3600.0, "t_request", "outside the service day"),
    ("t_request", 2, 19 * 3600 + 1, "t_request", "outside the service day"),
    ("t_request", 1, "7am", "t_request", "number of seconds"),
    ("t_request", 1, "", "t_request", "missing value"),
    ("request_id", 2, "a", "request_id", "duplicate request id"),
    ("user_id", 0, "", "user_id", "missing value"),
    ("kind", 0, "taxi", "kind", "kind must be"),
    ("day", 2, "2022-08-30", "day", "one service day"),
    ("day", 1, "31/08/2022", "day", "ISO date"),
]


@pytest.mark.parametrize(("column", "row", "value", "field", "words"), BAD_CASES)
def test_each_bad_input_names_file_row_and_field(
    grid: Zone, requests_frame: pd.DataFrame, tmp_path, column: str, row: int, value: object,
    field: str, words: str,
) -> None:
    df = requests_frame.astype(object)
    df.loc[row, column] = value
    path = tmp_path / "bad.csv"
    _write_csv(df, path)
    with pytest.raises(InputError, match=words) as info:
        read_requests(path, grid)
    err = info.value
    assert err.file == str(path)
    assert err.row == row + 1
    assert err.field == field


def test_first_bad_row_is_reported_with_the_count_of_others(
        grid: Zone, requests_frame: pd.DataFrame) -> None:
    df = requests_frame.astype(object)
    df.loc[2, "passengers"] = 9
    df.loc[1, "pickup_stop"] = "zz"
    with pytest.raises(InputError, match=r"1 more problems") as info:
        demand_from_frame(df, grid, file="x.csv")
    assert (info.value.row, info.value.field) == (2, "pickup_stop")


def test_missing_column(grid: Zone, requests_frame: pd.DataFrame) -> None:
    with pytest.raises(InputError, match="missing column 'dropoff_stop'") as info:
        demand_from_frame(requests_frame.drop(columns="dropoff_stop"), grid)
    assert info.value.field == "dropoff_stop"
    assert info.value.row is None


def test_capacity_and_service_are_parameters(grid: Zone, requests_frame: pd.DataFrame) -> None:
    with pytest.raises(InputError, match=r"outside 1\.\.3"):
        demand_from_frame(requests_frame, grid, capacity=3)
    with pytest.raises(InputError, match="service day"):
        demand_from_frame(requests_frame, grid, service=(6 * 3600.0, 9 * 3600.0))


def test_parquet_type_errors(grid: Zone, requests_frame: pd.DataFrame, tmp_path) -> None:
    df = requests_frame.copy()
    df["passengers"] = [1.0, 2.5, 1.0]  # a float column: 2.5 is no group size
    path = tmp_path / "bad.parquet"
    df.to_parquet(path)
    with pytest.raises(InputError, match="integer") as info:
        read_requests(path, grid)
    assert (info.value.row, info.value.field) == (2, "passengers")
    df = requests_frame.copy()
    df["t_request"] = [True, False, True]
    df.to_parquet(path)
    with pytest.raises(InputError, match="boolean") as info:
        read_requests(path, grid)
    assert info.value.row == 1


def test_missing_and_unknown_files(grid: Zone, tmp_path) -> None:
    with pytest.raises(InputError, match="file not found"):
        read_requests(tmp_path / "nope.csv", grid)
    (tmp_path / "x.txt").write_text("request_id\n")
    with pytest.raises(InputError, match=r"use \.csv or \.parquet"):
        write_requests(Demand("grid", (), (), np.zeros(0), np.zeros(0), np.zeros(0),
                              np.zeros(0), ()), grid, tmp_path / "x.txt")


def test_history_keeps_several_days_and_needs_unique_ids(
        grid: Zone, requests_frame: pd.DataFrame, tmp_path) -> None:
    df = requests_frame.copy()
    df["day"] = ["2022-08-30", "2022-08-31", "2022-08-29"]
    path = tmp_path / "h.csv"
    _write_csv(df, path)
    hist = read_history(path, grid)
    assert list(hist["day"]) == ["2022-08-29", "2022-08-30", "2022-08-31"]
    df.loc[2, "request_id"] = "a"
    _write_csv(df, path)
    with pytest.raises(InputError, match="duplicate") as info:
        read_history(path, grid)
    assert info.value.row == 3
    df = requests_frame.copy()
    df.loc[1, "day"] = ""
    _write_csv(df, path)
    with pytest.raises(InputError, match="missing value") as info:
        read_history(path, grid)
    assert (info.value.row, info.value.field) == (2, "day")
