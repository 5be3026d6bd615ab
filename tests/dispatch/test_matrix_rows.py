"""The dispatchers' travel-time matrix as lists, shared by the days of one process."""

from __future__ import annotations

import numpy as np

from microtransit.dispatch._common import matrix_rows


def test_rows_are_the_matrix_and_shared_while_it_is_unchanged() -> None:
    rng = np.random.default_rng(3)
    a = rng.random((6, 6)) * 600.0
    rows = matrix_rows(a)
    assert rows == a.tolist()
    assert matrix_rows(a) is rows  # the same array, the same values: built once
    b = a.copy()  # equal values, another array: its own rows
    assert matrix_rows(b) is not rows
    assert matrix_rows(b) == rows
    a[2, 3] += 1.0  # changed in place: the rows follow
    again = matrix_rows(a)
    assert again is not rows
    assert again == a.tolist()
    assert again[2][3] == rows[2][3] + 1.0


def test_a_few_matrices_are_kept_the_oldest_dropped() -> None:
    arrays = [np.full((3, 3), float(k)) for k in range(5)]
    first = [matrix_rows(x) for x in arrays]
    assert [matrix_rows(x) for x in arrays[-2:]] == first[-2:]
    assert matrix_rows(arrays[-1]) is first[-1]
    assert matrix_rows(arrays[0]) == arrays[0].tolist()
