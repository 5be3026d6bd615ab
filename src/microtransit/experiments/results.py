"""Which finished runs of a sweep are taken as results (docs/experiments.md, "The report").

A run directory under ``runs/`` holds what a run wrote, but nothing in it is taken on
trust: :func:`run_problem` is the one place that decides whether a run's figures count.
It checks the run's ``summary.json`` against the schema below (each field the report reads
present, of its type, finite and in range, consistent with the others and with the run's
scenario) and that its tables can be read. A run that fails is left out of every table and
figure, named with its reason (a warning, and the report's overview lists it); the others
are reported as usual.

The schema, per field of ``summary.json`` (docs/design.md §10):

- ``scenario``: a table :class:`~microtransit.config.Scenario` accepts (``config.toml``
  when the summary has none), whose hash is the one in the run's directory name (the
  store checks that: :meth:`~microtransit.experiments.ResultStore.run_scenario`);
- ``requests``, ``users``: integers, ``0 <= requests <= users``;
- the time KPIs (:data:`TIMES`): seconds, finite and >= 0 (null only for a day without
  requests), each mean and 95th percentile at most the largest;
- the distances (:data:`DISTANCES`): km, finite and >= 0, none above ``km_total``;
  ``km_per_vehicle`` one such number per shuttle of the scenario, summing to ``km_total``;
- ``ridesharing_rate``: a fraction from 0 to 1; ``wall_s`` (if there): seconds >= 0 or null;
- ``audit``: not ``"failed"`` (a run that failed its audit is written for inspection only).
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from microtransit.config import Scenario
from microtransit.errors import InputError

log = logging.getLogger("microtransit")

#: Time KPIs every summary has, in seconds.
TIMES = ("wait_mean_s", "wait_sd_s", "wait_p95_s", "wait_max_s", "travel_mean_s",
         "travel_sd_s", "travel_p95_s")
#: Time KPIs checked when present (the simulator writes them; a stand-in may not).
OPTIONAL_TIMES = ("travel_max_s", "direct_mean_s")
#: Distances every summary has, in km; the last three are parts of ``km_total``.
DISTANCES = ("km_total", "empty_km", "shared_km", "relocation_km")
#: A run's tables the report reads, with the columns it needs (None: the table is read
#: whole by the map).
TABLES: dict[str, tuple[str, ...] | None] = {"trips.parquet": ("t_request", "t_pickup"),
                                             "legs.parquet": None}


@dataclass(frozen=True)
class LeftOut:
    """A finished run not taken as a result, and why."""

    key: str
    reason: str


def warn_left_out(left_out: Sequence[LeftOut]) -> None:
    """One warning per run left out, naming it and why."""
    for lo in left_out:
        log.warning("run %s left out of the results: %s", lo.key, lo.reason)


def _number(value: Any) -> bool:
    return (not isinstance(value, bool) and isinstance(value, int | float)
            and math.isfinite(value))


def _show(value: Any) -> str:
    """``value`` as JSON writes it (``"fast"``, ``NaN``, ``null``, ``true``)."""
    return json.dumps(value, default=str)


def summary_problem(summary: Any, scenario: Scenario) -> str | None:
    """Why ``summary`` (a parsed summary.json) breaks the schema of the module docstring
    for a run of ``scenario``; None if it does not."""
    if not isinstance(summary, Mapping):
        return "summary.json is not a JSON object"
    needed = ("requests", "users", *TIMES, *DISTANCES, "km_per_vehicle", "ridesharing_rate")
    missing = [k for k in needed if k not in summary]
    if missing:
        return f"summary.json has no {', '.join(missing)}"
    problem = (_counts_problem(summary) or _times_problem(summary)
               or _distances_problem(summary, scenario.fleet))
    if problem is not None:
        return f"summary.json: {problem}"
    rate = summary["ridesharing_rate"]
    if not _number(rate) or not 0 <= rate <= 1:
        return f"summary.json: ridesharing_rate = {_show(rate)}, expected a fraction from 0 to 1"
    wall = summary.get("wall_s")
    if wall is not None and (not _number(wall) or wall < 0):
        return f"summary.json: wall_s = {_show(wall)}, expected seconds >= 0"
    return None


def _counts_problem(summary: Mapping[str, Any]) -> str | None:
    requests, users = summary["requests"], summary["users"]
    for name, v in (("requests", requests), ("users", users)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            return f"{name} = {_show(v)}, expected an integer >= 0"
    if users < requests:
        return f"users = {users} below requests = {requests} (every request has a rider)"
    return None


def _times_problem(summary: Mapping[str, Any]) -> str | None:
    requests = summary["requests"]
    for name in (*TIMES, *(k for k in OPTIONAL_TIMES if k in summary)):
        v = summary[name]
        if not (v is None and requests == 0) and (not _number(v) or v < 0):
            return f"{name} = {_show(v)}, expected seconds >= 0"
    for part in ("wait", "travel"):
        top = summary.get(f"{part}_max_s")
        if not requests or top is None or not _number(top):
            continue
        for stat in ("mean", "p95"):
            v = summary[f"{part}_{stat}_s"]
            if v > top * (1 + 1e-9) + 1e-9:
                return f"{part}_{stat}_s = {v} above {part}_max_s = {top}"
    return None


def _distances_problem(summary: Mapping[str, Any], fleet: int) -> str | None:
    for name in DISTANCES:
        v = summary[name]
        if not _number(v) or v < 0:
            return f"{name} = {_show(v)}, expected km >= 0"
    total = float(summary["km_total"])
    slack = 1e-6 * max(1.0, total)
    for name in DISTANCES[1:]:
        if summary[name] > total + slack:
            return f"{name} = {summary[name]} above km_total = {total}"
    km = summary["km_per_vehicle"]
    if not isinstance(km, list) or not all(_number(v) and v >= 0 for v in km):
        return "km_per_vehicle is not a list of km >= 0"
    if len(km) != fleet:
        return f"km_per_vehicle has {len(km)} shuttles, its scenario {fleet}"
    if abs(math.fsum(km) - total) > slack:
        return f"km_per_vehicle sums to {math.fsum(km):g}, not km_total = {total:g}"
    return None


def _first_violation(summary: Mapping[str, Any]) -> str:
    found = summary.get("audit_violations")
    if isinstance(found, list) and found:
        more = f", and {len(found) - 1} more" if len(found) > 1 else ""
        return f"{found[0]}{more}"
    return "no violation listed"


def run_problem(run_dir: Path, summary: Any, scenario: Mapping[str, Any]) -> str | None:
    """Why the finished run in ``run_dir`` (its parsed ``summary.json`` and its scenario
    table) cannot be taken as a result; None if it can.

    The one place that judges a run's content: every check of a run's figures belongs
    here. (That the scenario is the one the run's directory name was made from is the
    store's own check: :meth:`~microtransit.experiments.ResultStore.run_scenario`.)
    """
    try:
        sc = Scenario.from_dict(dict(scenario), file="scenario")
    except InputError as exc:
        return f"its scenario, field '{exc.field}': {exc.reason}" if exc.field else \
            f"its scenario: {exc.reason}"
    if isinstance(summary, Mapping) and summary.get("audit") == "failed":
        # written for inspection (docs/simulation.md "Outputs and the audit"), not a result
        return f"it failed its audit ({_first_violation(summary)})"
    problem = summary_problem(summary, sc)
    if problem is not None:
        return problem
    for name, columns in TABLES.items():
        path = run_dir / name
        if not path.is_file():
            continue
        try:
            table = pd.read_parquet(path, columns=list(columns) if columns else None)
        except Exception as exc:  # pyarrow raises many kinds for a damaged file
            return f"{name} unreadable ({type(exc).__name__})"
        if columns and not all(pd.api.types.is_numeric_dtype(table[c]) for c in columns):
            return f"{name}: {', '.join(columns)} are not all numbers"
    return None
