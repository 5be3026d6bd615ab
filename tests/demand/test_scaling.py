"""Ridership scaling: the non-overlap rule by hand, then Hypothesis properties."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from microtransit.demand import scale_ridership
from microtransit.demand.scaling import trip_windows, windows_overlap
from microtransit.errors import InputError
from microtransit.zone import Zone

BASE = "2022-08-31"


def _history(rows: list[tuple[str, str, str, str, str, float]]) -> pd.DataFrame:
    return pd.DataFrame(
        [{"request_id": r, "user_id": u, "passengers": 1, "pickup_stop": p,
          "dropoff_stop": d, "t_request": t, "day": day, "kind": "direct"}
         for r, u, p, d, t, day in rows])


# Line zone: s0 - s1 - s2, 40 s a block. Tolerance 100 s, so a trip s0->s1 requested at t
# occupies [t, t + 140), s0->s2 [t, t + 180).
HAND = _history([
    ("r1", "A", "s0", "s1", 25200.0, BASE),          # base: A busy [25200, 25340)
    ("a1", "A", "s0", "s2", 25300.0, "2022-08-30"),  # overlaps r1 -> never taken
    ("a2", "A", "s1", "s2", 25340.0, "2022-08-30"),  # starts as r1 ends -> taken
    ("b1", "B", "s0", "s1", 25200.0, "2022-08-30"),  # another user -> taken
    ("c1", "C", "s0", "s1", 26000.0, "2022-08-29"),
    ("c2", "A", "s2", "s0", 25400.0, "2022-08-29"),  # overlaps a2 (sampled) -> never taken
    ("c3", "A", "s1", "s0", 30000.0, "2022-08-29"),
    ("z1", "D", "s0", "s1", 30000.0, "2022-09-01"),  # after the base day -> never taken
])


def test_windows_overlap_is_strict_at_the_ends() -> None:
    assert windows_overlap((0.0, 10.0), (5.0, 20.0))
    assert windows_overlap((5.0, 6.0), (0.0, 20.0))
    assert not windows_overlap((0.0, 10.0), (10.0, 20.0))
    assert not windows_overlap((10.0, 20.0), (0.0, 10.0))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize(("level", "expected"), [
    (1, {"r1"}),
    (3, {"r1", "a2", "b1"}),
    (5, {"r1", "a2", "b1", "c1", "c3"}),
])
def test_non_overlap_rule_on_a_hand_made_history(line: Zone, level: int, expected: set[str],
                                                 seed: int) -> None:
    d = scale_ridership(HAND, line, level, tolerance_s=100.0, seed=seed)
    assert set(d.request_id) == expected
    assert d.day == BASE
    assert dict(zip(d.request_id, d.source_day, strict=True))["r1"] == BASE


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_level_four_adds_one_eligible_trip_of_the_next_day(line: Zone, seed: int) -> None:
    d = scale_ridership(HAND, line, 4, tolerance_s=100.0, seed=seed)
    ids = set(d.request_id)
    assert {"r1", "a2", "b1"} < ids
    assert len(ids & {"c1", "c3"}) == 1


def test_level_two_takes_the_latest_earlier_day_first(line: Zone) -> None:
    d = scale_ridership(HAND, line, 2, tolerance_s=100.0)
    assert set(d.request_id) in ({"r1", "a2"}, {"r1", "b1"})


def test_exhausted_history_and_missing_base_day(line: Zone) -> None:
    with pytest.raises(InputError, match="supplies only 4 trips"):
        scale_ridership(HAND, line, 6, tolerance_s=100.0)
    with pytest.raises(InputError, match="base day 2022-07-01"):
        scale_ridership(HAND, line, 2, base_day="2022-07-01")


def test_a_larger_tolerance_rejects_more(line: Zone) -> None:
    # With 900 s, c2 (A at 25400) and a2 overlap r1 and each other; c3 still fits.
    d = scale_ridership(HAND, line, 4, tolerance_s=900.0)
    assert set(d.request_id) == {"r1", "b1", "c1", "c3"}


STOPS = [f"s{k}" for k in range(16)]


@st.composite
def histories(draw: st.DrawFn) -> tuple[pd.DataFrame, int]:
    n_days = draw(st.integers(1, 4))
    days = [BASE, *(f"2022-08-{30 - k:02d}" for k in range(n_days))]
    rows = []
    for day in days:
        for k in range(draw(st.integers(1 if day == BASE else 0, 6))):
            p, d = draw(st.lists(st.sampled_from(STOPS), min_size=2, max_size=2, unique=True))
            u = draw(st.sampled_from(["A", "B", "C", "D"]))
            t = 21600.0 + 60.0 * draw(st.integers(0, 90))
            rows.append((f"{day}-{k}", u, p, d, t, day))
    return _history(rows), draw(st.integers(1, 3))


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=histories(), seed=st.integers(0, 3))
def test_scaled_sets_keep_the_rules(grid: Zone, case: tuple[pd.DataFrame, int], seed: int
                                    ) -> None:
    hist, level = case
    tol = 300.0
    try:
        d = scale_ridership(hist, grid, level, tolerance_s=tol, seed=seed)
    except InputError:
        assume(False)
        return
    base_ids = set(hist.loc[hist["day"] == BASE, "request_id"])
    # the whole base day, no trip twice, exactly level x base trips
    assert base_ids <= set(d.request_id)
    assert len(set(d.request_id)) == len(d.request_id) == level * len(base_ids)
    # no sampled trip overlaps another trip of its user
    w = trip_windows(d, grid, tolerance_s=tol)
    by_user = defaultdict(list)
    for i, u in enumerate(d.user_id):
        by_user[u].append(i)
    for idx in by_user.values():
        for a in idx:
            for b in idx:
                if a < b and not (d.source_day[a] == BASE and d.source_day[b] == BASE):
                    assert not windows_overlap(tuple(w[a]), tuple(w[b]))
    # days go back from the base day: any trip of a day later than the earliest day
    # used but left out must clash with its user's chosen trips
    used = [s for s in d.source_day if s != BASE]
    if used:
        earliest = min(used)
        chosen = set(d.request_id)
        t = dict(zip(d.request_id, w, strict=True))
        for row in hist.itertuples():
            if earliest < row.day < BASE and row.request_id not in chosen:
                start = row.t_request
                end = start + grid.time_s[grid.stop_index[row.pickup_stop],
                                          grid.stop_index[row.dropoff_stop]] + tol
                mine = [t[r] for r, u in zip(d.request_id, d.user_id, strict=True)
                        if u == row.user_id]
                assert any(windows_overlap((start, end), tuple(x)) for x in mine)
    assert np.all(np.diff(d.t_request) >= 0)
