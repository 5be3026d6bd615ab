"""The audit's rows (audit._context.records) are pandas' itertuples, value for value."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
from hypothesis import given, settings
from hypothesis import strategies as st

from microtransit.audit._context import records


def same_rows(want: list[Any], got: list[Any]) -> bool:
    """Equal length, field names, values and the type of every value (NaN equal to NaN)."""
    if len(want) != len(got):
        return False
    for a, b in zip(want, got, strict=True):
        if a._fields != b._fields or len(a) != len(b):
            return False
        for x, y in zip(a, b, strict=True):
            if type(x) is not type(y):
                return False
            if isinstance(x, float) and math.isnan(x):
                if not math.isnan(y):
                    return False
            elif x is not y and x != y:
                return False
    return True


def test_every_kind_of_column_as_itertuples_gives_it() -> None:
    df = pd.DataFrame({
        "vehicle_id": np.array([3, 1, 2], dtype=np.int64),
        "t": [1.5, np.nan, -0.0],
        "ok": [True, False, True],
        "a b": ["x", "y", "z"],  # not an identifier: renamed as pandas renames it
        "1st": [0.1, 0.2, 0.3],
        "kind": pd.Categorical(["p", "q", "p"]),
        "obj": ["u", None, 3],
    })
    df["stop"] = pd.array(["S1", None, ""], dtype="string")
    want = list(df.itertuples(index=False))
    assert same_rows(want, records(df))
    # a nullable integer column (no run table has one): equal values, where itertuples
    # gives numpy integers and records Python ones
    nullable = pd.DataFrame({"count": pd.array([1, None, 3], dtype="Int64")})
    assert [tuple(r) for r in records(nullable)] == [
        tuple(r) for r in nullable.itertuples(index=False)]
    # a slice with a gappy index, and no rows
    assert same_rows(list(df.iloc[[2, 0]].itertuples(index=False)), records(df.iloc[[2, 0]]))
    assert records(df.iloc[:0]) == []
    twice = pd.DataFrame([[1, 2.5], [3, 4.5]], columns=["a", "a"])  # a repeated name
    assert same_rows(list(twice.itertuples(index=False)), records(twice))
    assert same_rows(list(pd.DataFrame(index=[0, 1]).itertuples(index=False)),
                     records(pd.DataFrame(index=[0, 1])))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(-5, 5), st.floats(allow_infinity=True),
                          st.one_of(st.none(), st.text(max_size=3)), st.booleans()),
                max_size=12))
def test_records_of_a_run_table_like_frame(rows: list[tuple[int, float, str | None, bool]]) -> None:
    df = pd.DataFrame(rows, columns=["vehicle_id", "t_depart", "from_stop", "cut"])
    df = df.astype({"vehicle_id": "int64", "t_depart": "float64", "cut": "bool"})
    df["from_stop"] = df["from_stop"].astype("string")
    assert same_rows(list(df.itertuples(index=False)), records(df))
