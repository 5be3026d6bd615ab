"""The synthetic phase-2 history: calibration targets, structure, determinism."""

from __future__ import annotations

import dataclasses
from collections import defaultdict

import numpy as np
import pandas as pd
import pytest

from microtransit.demand import load_demand, synthetic_history, write_requests
from microtransit.demand.io import history_from_frame
from microtransit.demand.synthetic import Calibration, calibration_for, phase2_days
from microtransit.errors import InputError
from microtransit.zone import Zone

from .conftest import station_grid


def test_phase2_has_the_78_weekdays() -> None:
    days = phase2_days()
    assert days[0] == "2022-05-16"
    assert days[-1] == "2022-08-31"
    assert len(days) == 78  # 15 weeks and Mon-Wed
    assert "2022-07-04" in days  # the pilot ran on federal holidays
    assert "2022-05-21" not in days  # a Saturday


@pytest.mark.parametrize(("trips", "users"), [(39, 43), (82, 89), (5, 5), (10, 40)])
def test_base_day_has_exact_counts_and_is_the_maximum(grid: Zone, trips: int, users: int
                                                      ) -> None:
    cal = Calibration(base_trips=trips, base_users=users)
    hist = synthetic_history(grid, seed=3, calibration=cal)
    per_day = hist.groupby("day")["passengers"].agg(["size", "sum"])
    assert tuple(per_day.loc["2022-08-31"]) == (trips, users)
    others = per_day.drop(index="2022-08-31")
    assert (others["size"] < trips).all() or trips == 1
    assert set(hist["day"]) == set(phase2_days())


def test_history_is_valid_and_shaped_like_the_pilot(grid: Zone) -> None:
    cal = Calibration(base_trips=39, base_users=43)
    hist = synthetic_history(grid, seed=0, calibration=cal)
    history_from_frame(hist, grid)  # passes the file validation
    assert hist["passengers"].between(1, 4).all()
    kinds = np.asarray(grid.stop_kind)
    idx = grid.stop_index
    is_station = [kinds[idx[p]] == "station" or kinds[idx[d]] == "station"
                  for p, d in zip(hist["pickup_stop"], hist["dropoff_stop"], strict=True)]
    assert list(hist["kind"] == "station") == is_station
    assert 0.35 < np.mean(is_station) < 0.8  # most trips connect to rail
    # ridership grows: the last 4 weeks carry more trips a day than the first 4
    per_day = hist.groupby("day").size()
    assert per_day.iloc[-20:].mean() > 1.3 * per_day.iloc[:20].mean()
    # morning and afternoon peaks stand above midday
    h = np.floor(hist["t_request"] / 3600).astype(int).value_counts()
    assert h.get(7, 0) > 2 * h.get(13, 0)
    assert h.get(16, 0) + h.get(17, 0) > 2 * h.get(13, 0)
    # riders repeat across days; no rider's trips of one day overlap
    assert hist["user_id"].nunique() < len(hist) / 5
    for (_, _), g in hist.groupby(["day", "user_id"]):
        t = g["t_request"].to_numpy()
        ends = t + [grid.time_s[idx[p], idx[d]] for p, d in
                    zip(g["pickup_stop"], g["dropoff_stop"], strict=True)]
        order = np.argsort(t)
        assert np.all(t[order][1:] >= ends[order][:-1] + cal.min_gap_s)


def test_same_seed_same_history_other_seed_other(grid: Zone) -> None:
    a = synthetic_history(grid, seed=11)
    pd.testing.assert_frame_equal(a, synthetic_history(grid, seed=11))
    assert not a.equals(synthetic_history(grid, seed=12))


def test_same_seed_gives_byte_identical_files(grid: Zone, tmp_path) -> None:
    for k in range(2):
        d = load_demand(grid, ridership=3, seed=5)
        write_requests(d, grid, tmp_path / f"{k}.csv")
        write_requests(d, grid, tmp_path / f"{k}.parquet")
    assert (tmp_path / "0.csv").read_bytes() == (tmp_path / "1.csv").read_bytes()
    assert (tmp_path / "0.parquet").read_bytes() == (tmp_path / "1.parquet").read_bytes()
    other = load_demand(grid, ridership=3, seed=6)
    write_requests(other, grid, tmp_path / "2.csv")
    assert (tmp_path / "2.csv").read_bytes() != (tmp_path / "0.csv").read_bytes()


def test_calibration_targets_by_zone_name() -> None:
    assert calibration_for(station_grid("belvedere")).base_trips == 39
    assert calibration_for(station_grid("west-atlanta")).base_users == 89
    other = calibration_for(station_grid("somewhere"))  # 16 stops -> the minimum 5
    assert (other.base_trips, other.base_users) == (5, 5)


def test_zone_without_stations_makes_direct_trips(line: Zone) -> None:
    hist = synthetic_history(line, seed=0)
    assert set(hist["kind"]) == {"direct"}


def test_load_demand_levels_and_days(grid: Zone) -> None:
    z = dataclasses.replace(grid, name="belvedere")
    counts = {lvl: load_demand(z, ridership=lvl).n_requests for lvl in (1, 2, 3)}
    assert counts == {1: 39, 2: 78, 3: 117}
    assert load_demand(z).n_users == 43
    hist = synthetic_history(z, seed=0)
    day = load_demand(z, day="2022-07-01")
    assert day.n_requests == int((hist["day"] == "2022-07-01").sum())
    with pytest.raises(InputError, match="not in the history"):
        load_demand(z, day="2022-07-02")  # a Saturday
    with pytest.raises(InputError, match="ridership"):
        load_demand(z, ridership=0)


def test_trips_of_a_user_in_a_scaled_day(grid: Zone) -> None:
    z = dataclasses.replace(grid, name="west-atlanta")
    d = load_demand(z, ridership=3)
    assert d.n_requests == 246
    by_user: dict[str, int] = defaultdict(int)
    for u in d.user_id:
        by_user[u] += 1
    assert max(by_user.values()) >= 2  # riders do come back in a day
