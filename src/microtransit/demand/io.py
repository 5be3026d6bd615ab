"""Request files (CSV or Parquet): validated reading, atomic deterministic writing.

Schema (docs/design.md §3): ``request_id, user_id, passengers, pickup_stop, dropoff_stop,
t_request`` (seconds since midnight), and optionally ``day`` (ISO date), ``kind``
(``station`` | ``direct`` | empty), ``source_day`` (the history day a scaled request
came from), ``wheelchair`` (true/false: the request needs a wheelchair place) and the
operating-rule columns ``t_booked``, ``t_cancel`` (seconds since midnight) and ``no_show``
(true/false; docs/operating-rules.md). Validation checks every row before anything is built
and raises one :class:`~microtransit.errors.InputError` for the first bad row (1-based over
data rows), naming the file, the row and the field.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from microtransit._types import IntArray
from microtransit.base._atomic import atomic_write
from microtransit.config import CAPACITY, SERVICE_HOURS
from microtransit.demand.model import (
    OPTIONAL_COLUMNS,
    REQUEST_KINDS,
    REQUIRED_COLUMNS,
    Demand,
)
from microtransit.errors import InputError

if TYPE_CHECKING:
    from microtransit.zone.model import Zone

DEFAULT_SERVICE = SERVICE_HOURS  # 06:00-19:00 (microtransit.config)
#: What a request must fit: every vehicle's seats, or the fleet's (seats, wheelchair places)
Places = int | Sequence[tuple[int, int]]


class _CellError(Exception):
    """A cell that does not parse; carries the reason."""


def _missing(v: Any) -> bool:
    if v is None:
        return True
    if isinstance(v, str):
        return v.strip() == ""
    try:
        return bool(pd.isna(v))
    except (TypeError, ValueError):
        return False


def _as_text(v: Any) -> str:
    if isinstance(v, str):
        return v.strip()
    if isinstance(v, bool | np.bool_):
        raise _CellError("expected text or an integer id, got a boolean")
    if isinstance(v, int | np.integer):
        return str(int(v))
    raise _CellError(f"expected text or an integer id, got {type(v).__name__} {v!r}")


def _as_int(v: Any) -> int:
    if isinstance(v, bool | np.bool_):
        raise _CellError("expected an integer, got a boolean")
    if isinstance(v, int | np.integer):
        return int(v)
    if isinstance(v, str):
        s = v.strip()
        try:
            return int(s)
        except ValueError:
            try:
                f = float(s)
            except ValueError:
                raise _CellError(f"expected an integer, got {s!r}") from None
            v = f
    if isinstance(v, float | np.floating) and math.isfinite(v) and float(v).is_integer():
        return int(v)
    raise _CellError(f"expected an integer, got {v!r}")


def _as_float(v: Any) -> float:
    if isinstance(v, bool | np.bool_):
        raise _CellError("expected a number of seconds, got a boolean")
    if isinstance(v, str):
        try:
            f = float(v.strip())
        except ValueError:
            raise _CellError(f"expected a number of seconds, got {v.strip()!r}") from None
    elif isinstance(v, int | float | np.integer | np.floating):
        f = float(v)
    else:
        raise _CellError(f"expected a number of seconds, got {type(v).__name__}")
    if not math.isfinite(f):
        raise _CellError(f"expected a finite number of seconds, got {f}")
    return f


def _as_day(v: Any) -> str:
    s = _as_text(v) if not isinstance(v, dt.date | pd.Timestamp) else v.isoformat()[:10]
    try:
        dt.date.fromisoformat(s)
    except ValueError:
        raise _CellError(f"expected an ISO date YYYY-MM-DD, got {s!r}") from None
    return s


def _as_kind(v: Any) -> str:
    s = _as_text(v)
    if s not in REQUEST_KINDS:
        raise _CellError(f"kind must be 'station', 'direct' or empty, got {s!r}")
    return s


def _as_bool(v: Any) -> bool:
    """true/false (also 1/0, yes/no), as a CSV or a Parquet boolean column holds it."""
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if isinstance(v, int | np.integer) and int(v) in (0, 1):
        return bool(v)
    text = str(v).strip().lower()
    if text in ("true", "1", "yes"):
        return True
    if text in ("false", "0", "no", ""):
        return False
    raise _CellError(f"expected true or false, got {v!r}")


_PARSERS: dict[str, Callable[[Any], Any]] = {
    "request_id": _as_text, "user_id": _as_text, "passengers": _as_int,
    "pickup_stop": _as_text, "dropoff_stop": _as_text, "t_request": _as_float,
    "day": _as_day, "kind": _as_kind, "source_day": _as_day, "wheelchair": _as_bool,
    "t_booked": _as_float, "t_cancel": _as_float, "no_show": _as_bool,
}
# an empty cell of an optional column: its "not given" value (a rule column: not
# prebooked, never cancelled, shows up)
_OPTIONAL_EMPTY: dict[str, Any] = {"day": "", "kind": "", "source_day": "", "wheelchair": False,
                                   "t_booked": math.nan, "t_cancel": math.nan,
                                   "no_show": False}


def validate_frame(
    df: pd.DataFrame,
    zone: Zone,
    *,
    file: str | Path | None = None,
    capacity: Places = CAPACITY,
    service: tuple[float, float] = DEFAULT_SERVICE,
    require_day: bool = False,
) -> dict[str, Any]:
    """Check a request table row by row; return its parsed columns.

    ``capacity``: the seats of every vehicle, or the fleet's vehicle kinds as ``(seats,
    wheelchair places)`` pairs (fleet groups: a row must fit one kind whole).

    Returns a dict of lists/arrays keyed by column, with ``pickup`` and ``dropoff`` as
    zone stop indices. Rows are reported 1-based over data rows.

    Raises
    ------
    InputError
        For a missing column, or for the first row with a missing, mistyped or invalid
        field (unknown stop, group outside 1..capacity, pickup equal to drop-off, time
        outside the service day, duplicate request id).
    """
    required = (*REQUIRED_COLUMNS, "day") if require_day else REQUIRED_COLUMNS
    for col in required:
        if col not in df.columns:
            raise InputError(f"missing column '{col}'", file=file, field=col)
    problems: list[tuple[int, int, str, str]] = []  # (row, column order, field, message)
    columns = [c for c in (*REQUIRED_COLUMNS, *OPTIONAL_COLUMNS) if c in df.columns]
    parsed = _parse_cells(df, columns, problems, require_day=require_day)
    pick, drop = _check_rows(parsed, columns, zone, problems, capacity=capacity,
                             service=service)
    if problems:
        row, _, col, msg = min(problems)
        extra = f" ({len(problems) - 1} more problems)" if len(problems) > 1 else ""
        raise InputError(msg + extra, file=file, row=row, field=col)
    parsed["pickup"] = list(pick)
    parsed["dropoff"] = list(drop)
    for col in OPTIONAL_COLUMNS:
        parsed.setdefault(col, [_OPTIONAL_EMPTY[col]] * len(df))
    return parsed


def _parse_cells(df: pd.DataFrame, columns: list[str], problems: list[tuple[int, int, str, str]],
                 *, require_day: bool) -> dict[str, list[Any]]:
    """Each cell parsed by its column's parser (None where it fails, noted in ``problems``)."""
    parsed: dict[str, list[Any]] = {}
    for order, col in enumerate(columns):
        parse = _PARSERS[col]
        out: list[Any] = []
        for i, v in enumerate(df[col].tolist()):
            if _missing(v):
                if col in _OPTIONAL_EMPTY and not (col == "day" and require_day):
                    out.append(_OPTIONAL_EMPTY[col])
                    continue
                problems.append((i + 1, order, col, "missing value"))
                out.append(None)
                continue
            try:
                out.append(parse(v))
            except _CellError as exc:
                problems.append((i + 1, order, col, str(exc)))
                out.append(None)
        parsed[col] = out
    return parsed


def _check_rows(parsed: dict[str, list[Any]], columns: list[str], zone: Zone,
                problems: list[tuple[int, int, str, str]], *, capacity: Places,
                service: tuple[float, float]) -> tuple[IntArray, IntArray]:
    """The rules across a row's cells and across rows; the pickup and drop-off stop indices
    (-1 where unknown)."""
    n = len(parsed["request_id"])
    index = zone.stop_index
    pick = np.full(n, -1, dtype=np.int64)
    drop = np.full(n, -1, dtype=np.int64)
    seen: dict[Any, int] = {}
    start, end = service
    pos = {c: k for k, c in enumerate(columns)}
    for i in range(n):
        rid = parsed["request_id"][i]
        if rid is not None and rid in seen:
            problems.append((i + 1, pos["request_id"], "request_id",
                             f"duplicate request id {rid!r} (first at row {seen[rid]})"))
        elif rid is not None:
            seen[rid] = i + 1
        for col, arr in (("pickup_stop", pick), ("dropoff_stop", drop)):
            sid = parsed[col][i]
            if sid is None:
                continue
            if sid not in index:
                problems.append((i + 1, pos[col], col, f"unknown stop id {sid!r} in zone "
                                 f"{zone.name!r}"))
            else:
                arr[i] = index[sid]
        if pick[i] >= 0 and pick[i] == drop[i]:
            problems.append((i + 1, pos["dropoff_stop"], "dropoff_stop",
                             "drop-off stop equals pickup stop"))
        p = parsed["passengers"][i]
        if isinstance(capacity, int):
            if p is not None and not 1 <= p <= capacity:
                problems.append((i + 1, pos["passengers"], "passengers",
                                 f"group of {p} outside 1..{capacity} (vehicle capacity)"))
        elif p is not None:
            _check_places(i, p, parsed.get("wheelchair"), capacity, pos, problems)
        t = parsed["t_request"][i]
        if t is not None and not start <= t <= end:
            problems.append((i + 1, pos["t_request"], "t_request",
                             f"request time {t:g} s outside the service day "
                             f"[{start:g}, {end:g}] s"))
        problems += [(i + 1, pos[col], col, msg) for col, msg in _rule_problems(parsed, i)]
    return pick, drop


def _check_places(i: int, p: int, wheelchair: list[Any] | None,
                  kinds: Sequence[tuple[int, int]], pos: dict[str, int],
                  problems: list[tuple[int, int, str, str]]) -> None:
    """Row ``i``'s group of ``p`` (needing a wheelchair place or not) against the fleet's
    vehicle kinds ``(seats, wheelchair places)``: some kind must carry it whole."""
    w = 1 if wheelchair is not None and wheelchair[i] else 0
    if p < 1:
        problems.append((i + 1, pos["passengers"], "passengers", f"group of {p} below 1"))
    elif not any(seats >= p - w and wc >= w for seats, wc in kinds):
        what = f"a wheelchair place and {p - 1} seat(s)" if w else f"{p} seat(s)"
        have = ", ".join(f"{s} seats + {wc} wheelchair" for s, wc in sorted(set(kinds)))
        col = "wheelchair" if w else "passengers"
        problems.append((i + 1, pos[col], col, f"needs {what}, which no vehicle of the fleet "
                         f"has ({have})"))


def _rule_problems(parsed: dict[str, list[Any]], i: int) -> list[tuple[str, str]]:
    """What is wrong with row ``i``'s operating-rule cells (docs/operating-rules.md):
    ``(column, message)`` pairs."""
    out: list[tuple[str, str]] = []
    t = parsed["t_request"][i]
    booked = parsed.get("t_booked", [math.nan] * (i + 1))[i]
    cancel = parsed.get("t_cancel", [math.nan] * (i + 1))[i]
    for col, v in (("t_booked", booked), ("t_cancel", cancel)):
        if v is not None and v < 0:
            out.append((col, f"{col} {v:g} s is negative (seconds since midnight)"))
    if booked is not None and t is not None and booked > t:
        out.append(("t_booked", f"booked at {booked:g} s, after its request time {t:g} s "
                    "(t_booked is at most t_request)"))
    prebooked = booked is not None and math.isfinite(booked)
    known, what = (booked, "booked") if prebooked else (t, "requested")
    if cancel is not None and known is not None and cancel < known:
        out.append(("t_cancel", f"cancelled at {cancel:g} s, before it was {what} at "
                    f"{known:g} s"))
    return out


def demand_from_frame(
    df: pd.DataFrame,
    zone: Zone,
    *,
    file: str | Path | None = None,
    capacity: Places = CAPACITY,
    service: tuple[float, float] = DEFAULT_SERVICE,
) -> Demand:
    """Validate one day's request table and build its :class:`Demand`."""
    p = validate_frame(df, zone, file=file, capacity=capacity, service=service)
    days = p["day"]
    first = next((d for d in days if d), "")
    for i, d in enumerate(days):
        if d and d != first:
            raise InputError(f"a request file holds one service day; found {first} and {d} "
                             "(read a history with read_history)", file=file, row=i + 1,
                             field="day")
    return Demand(zone.name, tuple(p["request_id"]), tuple(p["user_id"]),
                  np.asarray(p["passengers"], dtype=np.int64),
                  np.asarray(p["pickup"], dtype=np.int64),
                  np.asarray(p["dropoff"], dtype=np.int64),
                  np.asarray(p["t_request"], dtype=np.float64), tuple(p["kind"]),
                  first or None, tuple(p["source_day"]),
                  np.asarray(p["wheelchair"], dtype=bool),
                  np.asarray(p["t_booked"], dtype=np.float64),
                  np.asarray(p["t_cancel"], dtype=np.float64),
                  np.asarray(p["no_show"], dtype=bool))


def _read_table(path: str | Path) -> pd.DataFrame:
    path = Path(path)
    if path.is_dir():
        raise InputError("is a directory, not a request file", file=path)
    if not path.is_file():
        raise InputError("file not found", file=path)
    suffix = path.suffix.lower()
    try:
        if suffix in (".parquet", ".pq"):
            import pyarrow.parquet as pq

            return pq.read_table(path).to_pandas()
        # Everything as text: the validator parses each cell and names the bad one.
        return pd.read_csv(path, dtype=str, keep_default_na=False, na_filter=False)
    except InputError:
        raise
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text (byte {exc.start})", file=path) from None
    except Exception as exc:  # a malformed file: one clear line, not a traceback
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"cannot read table: {first}", file=path) from None


def read_requests(
    path: str | Path,
    zone: Zone,
    *,
    capacity: Places = CAPACITY,
    service: tuple[float, float] = DEFAULT_SERVICE,
) -> Demand:
    """Read and validate one day's request file (CSV, or Parquet by suffix).

    Raises
    ------
    InputError
        Naming the file, the first bad row and its field; nothing is returned half-way.
    """
    df = _read_table(path)
    if len(df) == 0:  # a header alone: a day with nothing to simulate is a mistake
        raise InputError("no request in the file (only a header)", file=path)
    return demand_from_frame(df, zone, file=str(path), capacity=capacity, service=service)


def history_from_frame(
    df: pd.DataFrame,
    zone: Zone,
    *,
    file: str | Path | None = None,
    capacity: Places = CAPACITY,
    service: tuple[float, float] = DEFAULT_SERVICE,
) -> pd.DataFrame:
    """Validate a multi-day history (the request schema plus a ``day`` column).

    Request ids must be unique over the whole history. Returns a normalized frame sorted by
    ``(day, t_request, request_id)``.
    """
    p = validate_frame(df, zone, file=file, capacity=capacity, service=service,
                       require_day=True)
    out = pd.DataFrame({
        "request_id": p["request_id"], "user_id": p["user_id"],
        "passengers": np.asarray(p["passengers"], dtype=np.int64),
        "pickup_stop": p["pickup_stop"], "dropoff_stop": p["dropoff_stop"],
        "t_request": np.asarray(p["t_request"], dtype=np.float64),
        "day": p["day"], "kind": p["kind"],
    })
    return out.sort_values(["day", "t_request", "request_id"], kind="stable",
                           ignore_index=True)


def read_history(
    path: str | Path,
    zone: Zone,
    *,
    capacity: Places = CAPACITY,
    service: tuple[float, float] = DEFAULT_SERVICE,
) -> pd.DataFrame:
    """Read and validate a trip history (CSV or Parquet) for :func:`scale_ridership`."""
    return history_from_frame(_read_table(path), zone, file=str(path), capacity=capacity,
                              service=service)


def write_table(df: pd.DataFrame, path: str | Path) -> Path:
    """Write a request or history table atomically; same table => same bytes."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".parquet", ".pq"):
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(df, preserve_index=False)
        # No pandas metadata: the bytes then depend on the data only.
        table = table.replace_schema_metadata(None)
        atomic_write(path, lambda tmp: pq.write_table(table, tmp))
    elif suffix == ".csv":
        atomic_write(path, lambda tmp: df.to_csv(tmp, index=False, lineterminator="\n"))
    else:
        raise InputError("unknown request file type (use .csv or .parquet)", file=path)
    return path


def write_requests(demand: Demand, zone: Zone, path: str | Path) -> Path:
    """Write ``demand`` in the file schema (CSV or Parquet by suffix), atomically.

    The same demand always gives byte-identical files.
    """
    return write_table(demand.to_frame(zone), path)
