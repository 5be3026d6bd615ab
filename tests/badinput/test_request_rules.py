"""``run --requests F`` with the operating-rule columns (docs/operating-rules.md):
``t_booked``, ``t_cancel``, ``no_show``. Each case changes one cell of an otherwise valid
two-request day on belvedere; the one line names the file, the row and the column, exit 2,
nothing written.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from .conftest import Refuse
from .test_requests import HEADER, Stops, _run


def _rules_day(columns: str, first: str, second: str):  # type: ignore[no-untyped-def]
    def make(s: Stops) -> str:
        a, b, c = s
        return "\n".join((f"{HEADER},{columns}", f"q1,u1,1,{a},{b},25200,{first}",
                          f"q2,u2,2,{b},{c},30000,{second}")) + "\n"
    return make


CASES = {
    "booked-after-request": (_rules_day("t_booked", "", "30001"),
                             ("row 2", "field 't_booked'", "after its request time")),
    "booked-negative": (_rules_day("t_booked", "-5", ""),
                        ("row 1", "field 't_booked'", "negative")),
    "booked-word": (_rules_day("t_booked", "", "yesterday"), ("row 2", "field 't_booked'")),
    "booked-infinite": (_rules_day("t_booked", "", "-inf"), ("row 2", "field 't_booked'")),
    "cancel-before-booking": (_rules_day("t_booked,t_cancel", "20000,", "20000,19999"),
                              ("row 2", "field 't_cancel'", "before it was booked")),
    "cancel-before-request": (_rules_day("t_cancel", "", "29999"),
                              ("row 2", "field 't_cancel'", "before it was requested")),
    "cancel-negative": (_rules_day("t_cancel", "-1", ""), ("row 1", "field 't_cancel'")),
    "cancel-word": (_rules_day("t_cancel", "never", ""), ("row 1", "field 't_cancel'")),
    "no-show-word": (_rules_day("no_show", "false", "maybe"),
                     ("row 2", "field 'no_show'", "true or false")),
    "no-show-number": (_rules_day("no_show", "2", "false"), ("row 1", "field 'no_show'")),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_rule_cell(refuse: Refuse, work: Path, data_dir: Path, stops: Stops,
                       case: str) -> None:
    make, says = CASES[case]
    Path("day.csv").write_text(make(stops))
    _run(refuse, data_dir, "day.csv", says=("day.csv", *says))


def test_bad_rule_cell_in_parquet(refuse: Refuse, work: Path, data_dir: Path,
                                  stops: Stops) -> None:
    import pandas as pd

    a, b, c = stops
    pd.DataFrame({"request_id": ["q1", "q2"], "user_id": ["u1", "u2"], "passengers": [1, 1],
                  "pickup_stop": [a, b], "dropoff_stop": [b, c],
                  "t_request": [25200.0, 30000.0], "t_booked": [25000.0, 30500.0],
                  "no_show": [False, True]}).to_parquet("day.parquet")
    _run(refuse, data_dir, "day.parquet", says=("day.parquet", "row 2", "field 't_booked'"))
