"""What every audit rule reads: the run's tables, what was simulated, and what is derived
from them once (each vehicle's legs in time order and the stands between them, the paths
recomputed from the raw graph)."""

from __future__ import annotations

import collections
import functools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property
from itertools import pairwise
from typing import Any

import numpy as np
import pandas as pd

from microtransit._types import FloatArray
from microtransit.audit.roads import Roads
from microtransit.audit.tolerances import TOL
from microtransit.config import Scenario
from microtransit.demand.model import Demand
from microtransit.zone.model import Zone


@dataclass(frozen=True)
class Stand:
    """One time a vehicle stood at a stop."""

    stop: str
    a: float  # arrival (-inf: the start of the day)
    b: float  # departure (inf: the end of the day)


def records(df: pd.DataFrame) -> list[Any]:
    """``list(df.itertuples(index=False))``: the rows as named tuples of Python values,
    built from each column's ``tolist()`` (a tenth of the time: pandas iterates a string
    column value by value). tests/sim/test_audit_records.py checks they are the same."""
    if len(df.columns) == 0 or not df.columns.is_unique:  # (no run table is either)
        return list(df.itertuples(index=False))
    row = _row_type(tuple(df.columns))
    return list(map(row._make, zip(*(df[c].tolist() for c in df.columns), strict=True)))


@functools.lru_cache(maxsize=64)
def _row_type(columns: tuple[Any, ...]) -> Any:
    # as pandas names them: invalid or repeated names become _0, _1, ...
    return collections.namedtuple("Pandas", columns, rename=True)


def stands_of(g: pd.DataFrame) -> list[Stand]:
    """Each time the vehicle stood at a stop: before its first leg, between legs, after."""
    return stands_of_rows(records(g))


def stands_of_rows(rows: Sequence[Any]) -> list[Stand]:
    """:func:`stands_of` from the vehicle's legs in time order as :func:`records`."""
    out = []
    if rows and rows[0].from_stop != "":
        out.append(Stand(rows[0].from_stop, -np.inf, float(rows[0].t_depart)))
    for a, b in pairwise(rows):
        if a.to_stop != "":
            out.append(Stand(a.to_stop, float(a.t_arrive), float(b.t_depart)))
    if rows and rows[-1].to_stop != "":
        out.append(Stand(rows[-1].to_stop, float(rows[-1].t_arrive), np.inf))
    return out


def times_as_demanded(trips: pd.DataFrame, demand: Demand, column: str) -> list[str]:
    """A violation for each trips row whose time ``column`` (NaN: none) is not the one the
    day's requests give it (requests the demand does not know: check_demand's)."""
    want_of = dict(zip(demand.request_id, getattr(demand, column).tolist(), strict=True))
    out = []
    for rid, got in zip(trips["request_id"].astype(str), trips[column].astype(float),
                        strict=True):
        want = want_of.get(rid)
        if want is not None and (np.isfinite(want) != np.isfinite(got) or (
                np.isfinite(got) and abs(got - want) > TOL)):
            out.append(f"request {rid}: trips say {column} {got}, the demand {want}")
    return out


@dataclass
class AuditContext:
    """A run under audit: its tables, what was simulated, and views derived once.

    Attributes
    ----------
    zone, scenario, demand
        What was simulated.
    trips, legs, responses
        The run's tables (docs/simulation.md "Outputs and the audit").
    response_times
        The set ``D`` of SFL I (empty when the scenario has no response delay).
    idle_schedule
        The engine's claimed ``(t, idle stops)`` schedule, or None.
    """

    zone: Zone
    scenario: Scenario
    demand: Demand
    trips: pd.DataFrame
    legs: pd.DataFrame
    responses: pd.DataFrame
    response_times: FloatArray
    idle_schedule: Sequence[tuple[float, Sequence[int]]] | None = None

    @property
    def dwell_s(self) -> float:
        return self.scenario.dispatch.dwell_s

    @property
    def max_stand_s(self) -> float:
        # a dwell, the epoch until the next decision, a driver's response, one more epoch
        d_max = float(self.response_times.max()) if len(self.response_times) else 0.0
        return self.dwell_s + 2 * self.scenario.dispatch.epoch_s + d_max

    @cached_property
    def roads(self) -> Roads:
        """Fastest paths recomputed from the zone's raw data (shared by the rules, cached)."""
        return Roads(self.zone)

    @cached_property
    def by_vehicle(self) -> dict[int, pd.DataFrame]:
        """Each vehicle's legs in time order."""
        return {int(v): g.sort_values(["t_depart", "t_arrive"], kind="stable")
                for v, g in self.legs.groupby("vehicle_id")}

    @cached_property
    def leg_rows(self) -> dict[int, list[Any]]:
        """Each vehicle's legs in time order as :func:`records` (read once for every rule;
        the rules only read them)."""
        return {vid: records(g) for vid, g in self.by_vehicle.items()}

    @cached_property
    def trips_by_vehicle(self) -> list[tuple[int, pd.DataFrame]]:
        """``trips.groupby("vehicle_id")`` as (vehicle, its trips), in vehicle order, split
        once for every rule (the rules only read them)."""
        return [(int(v), g) for v, g in self.trips.groupby("vehicle_id")]

    @cached_property
    def trip_rows(self) -> list[Any]:
        """The trips as :func:`records` (read once for every rule; the rules only read
        them)."""
        return records(self.trips)

    @cached_property
    def stands(self) -> dict[int, list[Stand]]:
        """Each vehicle's stands at stops (:func:`stands_of`)."""
        return {vid: stands_of_rows(rows) for vid, rows in self.leg_rows.items()}

    @property
    def day_end(self) -> float:
        """The last arrival of the day (the service start when nothing moved)."""
        legs = self.legs
        return float(legs["t_arrive"].max()) if len(legs) else self.scenario.service_window[0]


def union_spans(spans: Iterable[tuple[float, float]]) -> list[tuple[float, float]]:
    """The time intervals ``spans`` merged where they overlap, in time order."""
    out: list[tuple[float, float]] = []
    for a, b in sorted(spans):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out
