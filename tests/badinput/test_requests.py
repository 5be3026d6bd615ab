"""``run --requests F``: request files that are empty, malformed, or hold a bad cell.

docs/design.md §3: every row is checked before anything is simulated; the one line names
the file, the first bad row (1-based over data rows) and its field. Each case changes
one thing in an otherwise valid two-request day on belvedere.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest

from .conftest import Refuse

HEADER = "request_id,user_id,passengers,pickup_stop,dropoff_stop,t_request"
Stops = tuple[str, str, str]


def _day(a: str, b: str, c: str, *, header: str = HEADER, rows: tuple[str, ...] = ()) -> str:
    rows = rows or (f"q1,u1,1,{a},{b},25200", f"q2,u2,2,{b},{c},30000")
    return "\n".join((header, *rows)) + "\n"


def _row2(cells: str) -> Callable[[Stops], str]:
    """The valid day with its second row replaced (``{a}``, ``{b}``, ``{c}`` = stops)."""
    def make(s: Stops) -> str:
        a, b, c = s
        return _day(a, b, c, rows=(f"q1,u1,1,{a},{b},25200",
                                   cells.format(a=a, b=b, c=c)))
    return make


def _drop_column(col: str) -> Callable[[Stops], str]:
    def make(s: Stops) -> str:
        names = HEADER.split(",")
        keep = [i for i, n in enumerate(names) if n != col]
        lines = _day(*s).splitlines()
        return "\n".join(",".join(line.split(",")[i] for i in keep) for line in lines) + "\n"
    return make


CSV_CASES: dict[str, tuple[Callable[[Stops], str], tuple[str, ...]]] = {
    "header-only": (lambda s: HEADER + "\n", ("only a header",)),
    **{f"missing-{col}": (_drop_column(col), (f"missing column '{col}'",))
       for col in HEADER.split(",")},
    "t_request-word": (_row2("q2,u2,1,{b},{c},noon"), ("row 2", "field 't_request'")),
    "t_request-nan": (_row2("q2,u2,1,{b},{c},nan"), ("row 2", "field 't_request'")),
    "t_request-inf": (_row2("q2,u2,1,{b},{c},inf"), ("row 2", "field 't_request'")),
    "t_request-empty": (_row2("q2,u2,1,{b},{c},"), ("row 2", "field 't_request'")),
    "t_request-clock": (_row2("q2,u2,1,{b},{c},08:20"), ("row 2", "field 't_request'")),
    "t_request-before-service": (_row2("q2,u2,1,{b},{c},3600"),
                                 ("row 2", "field 't_request'", "outside the service day")),
    "t_request-after-service": (_row2("q2,u2,1,{b},{c},72000"),
                                ("row 2", "field 't_request'", "outside the service day")),
    "t_request-negative": (_row2("q2,u2,1,{b},{c},-5"), ("row 2", "field 't_request'")),
    "passengers-zero": (_row2("q2,u2,0,{b},{c},30000"), ("row 2", "field 'passengers'")),
    "passengers-over-capacity": (_row2("q2,u2,7,{b},{c},30000"),
                                 ("row 2", "field 'passengers'", "capacity")),
    "passengers-fraction": (_row2("q2,u2,1.5,{b},{c},30000"), ("row 2", "field 'passengers'")),
    "passengers-word": (_row2("q2,u2,two,{b},{c},30000"), ("row 2", "field 'passengers'")),
    "passengers-negative": (_row2("q2,u2,-1,{b},{c},30000"), ("row 2", "field 'passengers'")),
    "pickup-unknown": (_row2("q2,u2,1,no-such-stop,{c},30000"),
                       ("row 2", "field 'pickup_stop'", "unknown stop")),
    "dropoff-unknown": (_row2("q2,u2,1,{b},999999999,30000"),
                        ("row 2", "field 'dropoff_stop'", "unknown stop")),
    "pickup-empty": (_row2("q2,u2,1,,{c},30000"), ("row 2", "field 'pickup_stop'")),
    "pickup-equals-dropoff": (_row2("q2,u2,1,{b},{b},30000"),
                              ("row 2", "field 'dropoff_stop'")),
    "duplicate-request-id": (_row2("q1,u2,1,{b},{c},30000"),
                             ("row 2", "field 'request_id'", "duplicate")),
    "request-id-empty": (_row2(",u2,1,{b},{c},30000"), ("row 2", "field 'request_id'")),
    "user-id-empty": (_row2("q2,,1,{b},{c},30000"), ("row 2", "field 'user_id'")),
    "too-many-cells": (_row2("q2,u2,1,{b},{c},30000,extra,cells"), ("cannot read table",)),
    "day-two-days": (lambda s: _day(*s, header=HEADER + ",day", rows=(
        f"q1,u1,1,{s[0]},{s[1]},25200,2022-08-30", f"q2,u2,1,{s[1]},{s[2]},30000,2022-08-31")),
        ("row 2", "field 'day'", "one service day")),
    "day-not-a-date": (lambda s: _day(*s, header=HEADER + ",day", rows=(
        f"q1,u1,1,{s[0]},{s[1]},25200,tomorrow",)), ("row 1", "field 'day'")),
    "kind-unknown": (lambda s: _day(*s, header=HEADER + ",kind", rows=(
        f"q1,u1,1,{s[0]},{s[1]},25200,airport",)), ("row 1", "field 'kind'")),
    "first-of-many-problems": (_row2("q1,,0,x,x,noon"), ("row 2", "more problems")),
}


def _run(refuse: Refuse, data_dir: Path, path: str, *,
         says: tuple[str, ...] | str, extra: tuple[str, ...] = ()) -> str:
    return refuse("run", "--quiet", "--data", data_dir, "--requests", path, "--out", "r",
                  *extra, says=says)


@pytest.mark.parametrize("case", list(CSV_CASES))
def test_bad_csv(refuse: Refuse, work: Path, data_dir: Path, stops: Stops, case: str) -> None:
    make, says = CSV_CASES[case]
    Path("day.csv").write_text(make(stops))
    _run(refuse, data_dir, "day.csv", says=("day.csv", *says))


def test_group_over_a_smaller_capacity(refuse: Refuse, work: Path, data_dir: Path,
                                       stops: Stops) -> None:
    """The capacity comes from the scenario: a group of 2 does not fit 1-seat shuttles."""
    Path("day.csv").write_text(_day(*stops))
    Path("scenario.toml").write_text("[dispatch]\ncapacity = 1\n")
    _run(refuse, data_dir, "day.csv", extra=("--config", "scenario.toml"),
         says=("row 2", "field 'passengers'", "outside 1..1"))


def test_time_outside_a_shorter_service(refuse: Refuse, work: Path, data_dir: Path,
                                        stops: Stops) -> None:
    Path("day.csv").write_text(_day(*stops))
    Path("scenario.toml").write_text("service_end_s = 28800.0\n")
    _run(refuse, data_dir, "day.csv", extra=("--config", "scenario.toml"),
         says=("row 2", "field 't_request'"))


@pytest.mark.parametrize(("name", "content", "says"), [
    pytest.param("day.csv", b"", "cannot read table", id="empty-csv"),
    pytest.param("day.csv", b"\n\n", "cannot read table", id="blank-lines"),
    pytest.param("day.csv", b"\xff\xfe\x00r\x00e\x00q\x00\n\x00\x81\x82", "not UTF-8",
                 id="undecodable-csv"),
    pytest.param("day.csv", b"\x89PNG\r\n\x1a\n" + bytes(range(256)), "not UTF-8",
                 id="binary-csv"),
    pytest.param("day.parquet", b"PAR1 this is not parquet PAR1", "cannot read table",
                 id="garbage-parquet"),
    pytest.param("day.parquet", b"", "cannot read table", id="empty-parquet"),
    pytest.param("day.parquet", HEADER.encode() + b"\n", "cannot read table",
                 id="csv-named-parquet"),
])
def test_unreadable_file(refuse: Refuse, work: Path, data_dir: Path, name: str,
                         content: bytes, says: str) -> None:
    Path(name).write_bytes(content)
    _run(refuse, data_dir, name, says=(name, says))


def test_parquet_missing_a_column(refuse: Refuse, work: Path, data_dir: Path,
                                  stops: Stops) -> None:
    a, b, _ = stops
    pd.DataFrame({"request_id": ["q1"], "user_id": ["u1"], "passengers": [1],
                  "pickup_stop": [a], "dropoff_stop": [b]}).to_parquet("day.parquet")
    _run(refuse, data_dir, "day.parquet", says=("day.parquet", "missing column 't_request'"))


def test_parquet_with_a_bad_cell(refuse: Refuse, work: Path, data_dir: Path,
                                 stops: Stops) -> None:
    a, b, c = stops
    pd.DataFrame({"request_id": ["q1", "q2"], "user_id": ["u1", "u2"], "passengers": [1, 9],
                  "pickup_stop": [a, b], "dropoff_stop": [b, c],
                  "t_request": [25200.0, 30000.0]}).to_parquet("day.parquet")
    _run(refuse, data_dir, "day.parquet", says=("row 2", "field 'passengers'"))


def test_parquet_header_only(refuse: Refuse, work: Path, data_dir: Path) -> None:
    pd.DataFrame({c: pd.Series([], dtype=str) for c in HEADER.split(",")}).to_parquet(
        "day.parquet")
    _run(refuse, data_dir, "day.parquet", says="only a header")


def test_requests_is_a_directory(refuse: Refuse, work: Path, data_dir: Path) -> None:
    Path("day.csv").mkdir()
    _run(refuse, data_dir, "day.csv", says=("day.csv", "is a directory"))


def test_requests_missing(refuse: Refuse, work: Path, data_dir: Path) -> None:
    _run(refuse, data_dir, "day.csv", says=("day.csv", "file not found"))


def test_plan_checks_the_request_file_first(refuse: Refuse, work: Path, data_dir: Path,
                                            stops: Stops) -> None:
    Path("day.csv").write_text(_row2("q2,u2,1,{b},{c},noon")(stops))
    refuse("plan", "--data", data_dir, "--requests", "day.csv", "--out", "p", "--executor",
           "serial", says=("row 2", "field 't_request'"))


def test_demand_history_with_a_bad_cell(refuse: Refuse, work: Path, data_dir: Path,
                                        stops: Stops) -> None:
    a, b, _ = stops
    Path("h.csv").write_text(_day(*stops, header=HEADER + ",day", rows=(
        f"q1,u1,1,{a},{b},25200,2022-08-30", f"q2,u2,1,{b},{a},later,2022-08-30")))
    refuse("demand", "belvedere", "--data", data_dir, "--history", "h.csv", "--out", "d.csv",
           says=("h.csv", "row 2", "field 't_request'"))
