"""Audit a run directory as ``microtransit audit RUN`` does (docs/simulation.md "Outputs
and the audit"): load what the run recorded of itself and judge it with
:func:`microtransit.audit.audit_run`.

Its own module, not imported by :mod:`microtransit.audit`, because it loads the run's day
as :mod:`microtransit.sim.run` does, which itself imports the audit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from microtransit.audit import audit_run
from microtransit.config import Scenario
from microtransit.demand.response import scenario_response_times
from microtransit.errors import InputError
from microtransit.zone.model import Zone

#: Columns the audit reads, and the kind of values each must hold (a run's tables,
#: docs/simulation.md "Outputs and the audit").
_TABLE_COLUMNS: dict[str, dict[str, str]] = {
    "trips.parquet": {
        "request_id": "text", "user_id": "text", "passengers": "int", "pickup_stop": "text",
        "dropoff_stop": "text", "t_request": "number", "t_assigned": "number",
        "t_pickup": "number", "t_dropoff": "number", "vehicle_id": "int",
        "direct_time_s": "number"},
    "legs.parquet": {
        "vehicle_id": "int", "t_depart": "number", "t_arrive": "number", "from_stop": "text",
        "to_stop": "text", "from_lat": "number", "from_lon": "number", "to_lat": "number",
        "to_lon": "number", "distance_m": "number", "onboard_passengers": "int",
        "onboard_requests": "int", "kind": "text", "target_stop": "text"},
    "responses.parquet": {"vehicle_id": "int", "t": "number", "delay_s": "number"},
}


def audit_run_dir(path: str | Path, *, data_dir: str | Path | None = None) -> list[str]:
    """Audit a run directory written by ``microtransit run``: every violation (empty when
    the run is sound).

    The run is judged by what it recorded of itself: its ``config.toml`` scenario, the zone
    and the day of requests that scenario names (:func:`microtransit.sim.run_scenario`
    loads the same), its tables, and the idle-stop schedule in ``summary.json`` (checked
    against the recomputed one, never trusted).

    Raises
    ------
    InputError
        If ``path`` is not a run directory, or a file in it cannot be read as the tool
        writes it (one message naming the file, and the column or key).
    """
    # here, not at the top: importing microtransit.sim (which re-exports this function)
    # while this module is half-loaded would fail
    from microtransit.sim.run import scenario_demand
    from microtransit.zone import load_zone

    run = Path(path)
    if not run.is_dir():
        raise InputError("not a run directory (no such directory)" if not run.exists()
                         else "not a run directory (not a directory)", file=run)
    config = run / "config.toml"
    if not config.is_file():
        raise InputError("not a run directory (no config.toml)", file=run)
    scenario = Scenario.from_toml(config)
    tables = {name: _read_table(run / name, optional=name == "responses.parquet")
              for name in _TABLE_COLUMNS}
    idle_schedule = _claimed_schedule(run / "summary.json")
    zone = load_zone(scenario.zone, data_dir=data_dir)
    demand = scenario_demand(scenario, zone, data_dir=data_dir)
    _check_stop_ids(run, tables, zone)
    return audit_run(zone, tables["trips.parquet"], tables["legs.parquet"], scenario=scenario,
                     demand=demand, responses=tables["responses.parquet"],
                     response_times=scenario_response_times(scenario),
                     idle_schedule=idle_schedule)


def _read_table(path: Path, *, optional: bool = False) -> pd.DataFrame | None:
    """A run table with the columns the audit reads, of the kinds it needs."""
    columns = _TABLE_COLUMNS[path.name]
    if optional and not path.exists():
        return None  # written only when there is something in it
    if not path.is_file():
        raise InputError("not a run directory (no such file)" if not path.exists()
                         else "not a file", file=path)
    try:
        df = pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises many kinds for a damaged file
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"not a Parquet table: {first}", file=path) from None
    for name, kind in columns.items():
        if name not in df.columns:
            raise InputError("missing column", file=path, field=name)
        col = df[name]
        if kind == "text":
            if not all(isinstance(v, str) for v in col):
                raise InputError("expected text in every row", file=path, field=name)
        elif kind == "int":
            if not pd.api.types.is_integer_dtype(col):
                raise InputError(f"expected integers, got {col.dtype}", file=path, field=name)
        elif not pd.api.types.is_numeric_dtype(col) or pd.api.types.is_bool_dtype(col):
            raise InputError(f"expected numbers, got {col.dtype}", file=path, field=name)
    return df


def _check_stop_ids(run: Path, tables: dict[str, pd.DataFrame | None], zone: Zone) -> None:
    """Every stop a table names is a stop of the zone ("" = a position mid-road)."""
    known = set(zone.stop_id)
    for name, columns, blank in (("trips.parquet", ("pickup_stop", "dropoff_stop"), False),
                                 ("legs.parquet", ("from_stop", "to_stop"), True),
                                 ("legs.parquet", ("target_stop",), False)):
        df = tables[name]
        assert df is not None
        for col in columns:
            ok = df[col].isin(known)
            if blank:
                ok |= df[col] == ""
            bad = ~ok
            if bad.any():
                row = int(np.flatnonzero(bad.to_numpy())[0])
                raise InputError(f"{df[col].iloc[row]!r} is not a stop of zone {zone.name}",
                                 file=run / name, row=row + 1, field=col)


def _claimed_schedule(path: Path) -> list[tuple[float, list[int]]] | None:
    """The engine's idle-stop schedule recorded in ``summary.json``, if there is one."""
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"not a run summary: {str(exc).splitlines()[0]}", file=path) from None
    if not isinstance(data, dict) or "idle_schedule" not in data:
        return None
    raw = data["idle_schedule"]
    try:
        schedule = [(float(t), [int(s) for s in stops]) for t, stops in raw]
    except (TypeError, ValueError):
        raise InputError("expected a list of [time, [stop indices]]", file=path,
                         field="idle_schedule") from None
    if any(not np.isfinite(t) for t, _ in schedule):
        raise InputError("expected finite times", file=path, field="idle_schedule")
    return schedule
