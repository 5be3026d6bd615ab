"""SFL IV: shift windows and each shift's most frequent pickup stops."""

from __future__ import annotations

import numpy as np

from microtransit.control import shift_idle_stops
from microtransit.control.idle_stops import shift_index, shift_windows

from .helpers import bad_argument

H = 3600.0


def test_top_pickup_stops_with_tie_rule():
    pickups = np.array([7, 3, 7, 5, 3, 9, 7, 5, 2])  # 7 x3; 3, 5 x2; 2, 9 x1
    assert shift_idle_stops(pickups, 3, fallback=np.array([0, 1, 4])).tolist() == [7, 3, 5]
    # ties at the cut go to the smaller stop index
    assert shift_idle_stops(pickups, 4, fallback=np.array([0])).tolist() == [7, 3, 5, 2]
    assert shift_idle_stops(pickups, 2, fallback=np.array([0])).tolist() == [7, 3]


def test_fills_from_fallback_skipping_duplicates():
    pickups = np.array([8, 8, 4])
    got = shift_idle_stops(pickups, 4, fallback=np.array([4, 1, 8, 6, 2]))
    assert got.tolist() == [8, 4, 1, 6]
    assert shift_idle_stops(np.zeros(0, np.int64), 2, fallback=np.array([5, 6])).tolist() == [5, 6]


def test_not_enough_stops():
    with bad_argument():
        shift_idle_stops(np.array([1, 1]), 3, fallback=np.array([1, 2]))
    with bad_argument():
        shift_idle_stops(np.array([1]), 0, fallback=np.array([2]))


def test_shift_windows():
    assert shift_windows(6 * H, 19 * H) == [(6 * H, 13 * H), (13 * H, 19 * H)]
    assert shift_windows(6 * H, 9 * H) == [(6 * H, 9 * H)]  # a morning service: one shift
    assert shift_windows(14 * H, 22 * H) == [(14 * H, 22 * H)]
    assert shift_windows(13 * H, 19 * H) == [(13 * H, 19 * H)]
    assert shift_windows(6 * H, 19 * H, split_s=12 * H) == [(6 * H, 12 * H), (12 * H, 19 * H)]
    with bad_argument():
        shift_windows(9 * H, 9 * H)


def test_shift_index_last_window_closed():
    w = shift_windows(6 * H, 19 * H)
    t = np.array([6 * H, 13 * H - 1, 13 * H, 19 * H, 19 * H + 1, 5 * H])
    assert shift_index(t, w).tolist() == [0, 0, 1, 1, -1, -1]


def test_ties_go_to_the_stop_closest_to_the_shift_pickups():
    # Stops 0..4 on a line, 60 s apart; pickups 0, 2, 4 once each and 3 twice. Stop 3 is
    # the most frequent; among the tied 0, 2, 4 the central stop 2 is closest to all
    # pickups (sum 360 s against 720 s for 0 and 480 s for 4).
    pos = np.arange(5) * 60.0
    times = np.abs(pos[:, None] - pos[None, :])
    chosen = shift_idle_stops(np.array([0, 2, 4, 3, 3]), 2, fallback=np.array([1]),
                              times=times)
    assert chosen.tolist() == [3, 2]
    # without travel times the tie goes to the smaller index
    assert shift_idle_stops(np.array([0, 2, 4, 3, 3]), 2,
                            fallback=np.array([1])).tolist() == [3, 0]
