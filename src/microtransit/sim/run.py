"""Run a scenario end to end: zone + demand + scenario -> audited tables -> run directory."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from microtransit._types import FloatArray
from microtransit._version import VERSION
from microtransit.audit import audit_message, audit_run
from microtransit.base.outputs import check_output_dir, output_dir
from microtransit.config import Scenario
from microtransit.control import Rebalancer
from microtransit.control.registry import make_rebalancer
from microtransit.demand.model import Demand
from microtransit.demand.response import scenario_response_times
from microtransit.dispatch.registry import make_dispatcher
from microtransit.dispatch.types import Dispatcher
from microtransit.errors import AuditError
from microtransit.metrics import summarize
from microtransit.metrics.summary import rides_over_limit
from microtransit.sim.engine import simulate_day
from microtransit.zone import Zone


@dataclass
class RunResult:
    """A simulated day: its tables, its summary and the scenario that produced it."""

    scenario: Scenario
    trips: pd.DataFrame
    legs: pd.DataFrame
    epochs: pd.DataFrame
    summary: dict[str, Any]
    responses: pd.DataFrame = field(default_factory=pd.DataFrame)
    # one row per vehicle (fleet groups only; docs/operating-rules.md "Outputs")
    vehicles: pd.DataFrame = field(default_factory=pd.DataFrame)

    def write(self, out_dir: str | Path, *, force: bool = False) -> Path:
        """Write the run directory atomically (a temporary sibling renamed when complete)."""
        return write_run(self, out_dir, force=force)


def vehicles_frame(records: list[dict[str, Any]], legs: pd.DataFrame) -> pd.DataFrame:
    """The ``vehicles`` table: the engine's records with each vehicle's km (empty without
    fleet groups)."""
    if not records:
        return pd.DataFrame()
    out = pd.DataFrame(records)
    km = legs.groupby("vehicle_id")["distance_m"].sum() / 1000.0 if len(legs) else pd.Series()
    out.insert(out.columns.get_loc("hours_in_service"), "km",
               [float(km.get(v, 0.0)) for v in out["vehicle_id"]])
    return out


def group_kpis(trips: pd.DataFrame, vehicles: pd.DataFrame) -> dict[str, Any]:
    """KPIs per vehicle type (vehicles, km, hours, trips and riders carried, mean wait) and
    per group of requests (wheelchair or not: trips, served, mean and 95th-percentile
    wait), for the summary (docs/operating-rules.md "Outputs")."""
    served = trips[np.isfinite(trips["t_dropoff"].to_numpy(dtype=float))]
    wait = served["t_pickup"] - served["t_request"]
    out: dict[str, Any] = {}
    if len(vehicles):
        vtype = dict(zip(vehicles["vehicle_id"], vehicles["type"], strict=True))
        by_type: dict[str, Any] = {}
        for t, vs in vehicles.groupby("type", sort=True):
            mine = served["vehicle_id"].map(vtype) == t
            by_type[str(t)] = {
                "vehicles": len(vs), "km": float(vs["km"].sum()),
                "hours_in_service": float(vs["hours_in_service"].sum()),
                "breaks_taken": int(vs["breaks"].map(len).sum()),
                "trips": int(mine.sum()), "users": int(served.loc[mine, "passengers"].sum()),
                "wait_mean_s": float(wait[mine].mean()) if mine.any() else float("nan"),
            }
        out["by_vehicle_type"] = by_type
    wc = (trips["wheelchair"].to_numpy(dtype=bool) if "wheelchair" in trips
          else np.zeros(len(trips), dtype=bool))
    groups: dict[str, Any] = {}
    for name, mask in (("wheelchair", wc), ("other", ~wc)):
        rows = trips[mask]
        ok = np.isfinite(rows["t_dropoff"].to_numpy(dtype=float))
        w = (rows["t_pickup"] - rows["t_request"]).to_numpy(dtype=float)[ok]
        groups[name] = {"trips": int(mask.sum()), "served": int(ok.sum()),
                        "wait_mean_s": float(w.mean()) if len(w) else float("nan"),
                        "wait_p95_s": float(np.percentile(w, 95)) if len(w) else float("nan")}
    out["by_request_group"] = groups
    return out


def simulate(
    zone: Zone,
    demand: Demand,
    scenario: Scenario,
    *,
    dispatcher: Dispatcher | None = None,
    rebalancer: Rebalancer | None = None,
    response_times: FloatArray | None = None,
    progress: Callable[[float], None] | None = None,
    audit: bool = True,
) -> RunResult:
    """Simulate one service day and return its audited tables and summary.

    Parameters
    ----------
    zone, demand, scenario
        The problem: where, who asks for what when, and how the fleet works.
    dispatcher, rebalancer, response_times
        Override the components the scenario names (``dispatcher``, ``rebalancer``: by
        default built by :func:`~microtransit.dispatch.registry.make_dispatcher` and
        :func:`~microtransit.control.registry.make_rebalancer`) and its response times.
    progress
        Called with the epoch start time after every epoch.
    audit
        Check the output tables (:mod:`microtransit.audit`). A violation raises
        :class:`~microtransit.errors.AuditError`, whose ``result`` is the run with
        ``summary["audit"] = "failed"`` and the violations in ``summary["audit_violations"]``
        (so that it can still be written and inspected).
    """
    dispatcher = dispatcher or make_dispatcher(scenario)
    rebalancer = rebalancer or make_rebalancer(scenario)
    if response_times is None:
        response_times = scenario_response_times(scenario)
    day = simulate_day(zone, demand, scenario, dispatcher=dispatcher, rebalancer=rebalancer,
                       response_times=response_times, progress=progress)
    trips = day.log.trips_frame(day.requests, demand.request_id, demand.user_id)
    if day.requests.wheelchair is not None:  # the column only where some request needs it
        trips["wheelchair"] = np.asarray(day.requests.wheelchair, dtype=bool)
    legs = day.log.legs_frame()
    responses = pd.DataFrame(day.responses, columns=["vehicle_id", "t", "delay_s"])
    return finish_run(zone, demand, scenario, trips, legs,
                      day.log.epochs_frame(), responses, day.idle_schedule, wall_s=day.wall_s,
                      response_times=response_times, audit=audit,
                      vehicles=vehicles_frame(day.vehicles, legs))


def finish_run(
    zone: Zone,
    demand: Demand,
    scenario: Scenario,
    trips: pd.DataFrame,
    legs: pd.DataFrame,
    epochs: pd.DataFrame,
    responses: pd.DataFrame,
    idle_schedule: list[tuple[float, tuple[int, ...]]],
    *,
    wall_s: float,
    response_times: FloatArray | None,
    audit: bool = True,
    vehicles: pd.DataFrame | None = None,
) -> RunResult:
    """A day's tables, audited and summarized, as a :class:`RunResult` (what
    :func:`simulate` returns; the service's replay builds one from what the service did).
    Raises :class:`~microtransit.errors.AuditError` as :func:`simulate` does. ``vehicles``:
    the vehicles table (fleet groups only)."""
    vehicles = pd.DataFrame() if vehicles is None else vehicles
    responses = responses.astype(
        {"vehicle_id": "int64", "t": "float64", "delay_s": "float64"})
    problems: list[str] = []
    if audit:
        # the audit recomputes what it judges (paths, SFL IV idle stops); the engine's
        # idle-stop schedule is only checked against its own recomputation
        problems = audit_run(zone, trips, legs, scenario=scenario, demand=demand,
                             responses=responses, response_times=response_times,
                             idle_schedule=idle_schedule)
    start, end = scenario.service_window
    hours = (end - start) / 3600.0
    summary: dict[str, Any] = {"scenario": scenario.to_dict()}
    summary.update(summarize(trips, legs, epochs, fleet=scenario.fleet, service_hours=hours))
    p = scenario.dispatch
    summary.update({
        "rides_over_limit": rides_over_limit(trips, ride_factor=p.ride_factor,
                                             ride_slack_s=p.ride_slack_s),
        "reassigned": int(epochs["reassigned"].sum()) if len(epochs) else 0,
        "response_delays": len(responses),
        "response_delay_mean_s": float(responses["delay_s"].mean()) if len(responses) else 0.0,
        "idle_schedule": [[t, list(stops)] for t, stops in idle_schedule],
        "audit": ("failed" if problems else "passed") if audit else "skipped",
        "microtransit_version": VERSION,
        "wall_s": wall_s,
    })
    if len(vehicles) or "wheelchair" in trips:
        summary.update(group_kpis(trips, vehicles))
    if problems:
        summary["audit_violations"] = problems
    result = RunResult(scenario, trips, legs, epochs, summary, responses, vehicles)
    if problems:
        raise AuditError(audit_message(problems), violations=problems, result=result)
    return result


def run_scenario(
    scenario: Scenario,
    *,
    data_dir: str | Path | None = None,
    out_dir: str | Path | None = None,
    progress: Callable[[float], None] | None = None,
    force: bool = False,
    zone: Zone | None = None,
    demand: Demand | None = None,
) -> RunResult:
    """Load the scenario's zone and day of requests, simulate, and optionally write the run.

    ``out_dir`` is checked before the simulation starts (see :func:`write_run`). A run that
    fails its audit is still written there, marked failed (``summary.json`` ``"audit":
    "failed"`` with the violations, and the marker's ``audit`` field), so that it can be
    inspected; then the :class:`~microtransit.errors.AuditError` is raised.

    ``zone`` and ``demand``, when given, must be what :func:`~microtransit.zone.load_zone`
    and :func:`scenario_demand` return for this scenario (a sweep's worker loads them once
    for many runs, :mod:`microtransit.experiments.sweep`); they are not loaded again.
    """
    from microtransit.zone import load_zone

    if out_dir is not None:
        check_output_dir(out_dir, "run", force=force, flag="out_dir")

    if zone is None:
        zone = load_zone(scenario.zone, data_dir=data_dir)
    if demand is None:
        demand = scenario_demand(scenario, zone, data_dir=data_dir)
    try:
        result = simulate(zone, demand, scenario, progress=progress)
    except AuditError as exc:
        if out_dir is None or not isinstance(exc.result, RunResult):
            raise
        write_run(exc.result, out_dir, force=force, flag="out_dir")
        raise AuditError(f"{exc}\nthe failed run is written to {out_dir} for inspection "
                         "(summary.json: \"audit\": \"failed\")",
                         violations=exc.violations, result=exc.result) from None
    if out_dir is not None:
        write_run(result, out_dir, force=force, flag="out_dir")
    return result


def scenario_demand(scenario: Scenario, zone: Zone, *,
                    data_dir: str | Path | None = None,
                    history: pd.DataFrame | None = None) -> Demand:
    """The scenario's day of requests: its request file, else the zone's day at its
    ridership, sampled with :attr:`Scenario.demand_seed_used` (docs/simulation.md
    "Seeds"). ``history``: the zone's synthetic history as
    :func:`~microtransit.demand.synthetic.synthetic_history` draws it with that seed, when
    the caller has it already (a sweep's worker draws it once for every ridership level);
    not for nyc-midtown, whose days are taxi mornings."""
    from microtransit.demand import load_demand, read_requests

    if scenario.requests_file:
        # fleet groups: each row must fit one vehicle kind, seats and wheelchair places
        kinds = [(g.seats, g.wheelchair_places) for g in scenario.fleet_groups if g.count]
        return read_requests(scenario.requests_file, zone,
                             capacity=kinds or scenario.dispatch.capacity,
                             service=scenario.service_window)
    return load_demand(zone, ridership=scenario.ridership, day=scenario.day,
                       data_dir=data_dir, seed=scenario.demand_seed_used, history=history)


def json_safe(value: Any) -> Any:
    """``value`` with non-finite floats as None, for JSON (nested dicts and lists)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


def write_run(result: RunResult, out_dir: str | Path, *, force: bool = False,
              flag: str = "--out") -> Path:
    """Write trips/legs/epochs parquet, summary.json and config.toml, all or nothing.

    ``out_dir`` must be new, empty, or (with ``force``) an earlier run directory holding
    only the tool's files (:mod:`microtransit.base.outputs`); anything else is refused.
    """
    # the marker says whether the run passed its audit (a failed run is kept for inspection)
    with output_dir(out_dir, "run", force=force, flag=flag,
                    audit=str(result.summary.get("audit", "skipped"))) as tmp:
        result.trips.to_parquet(tmp / "trips.parquet", index=False)
        result.legs.to_parquet(tmp / "legs.parquet", index=False)
        result.epochs.to_parquet(tmp / "epochs.parquet", index=False)
        if len(result.responses):
            result.responses.to_parquet(tmp / "responses.parquet", index=False)
        if len(result.vehicles):
            result.vehicles.to_parquet(tmp / "vehicles.parquet", index=False)
        (tmp / "summary.json").write_text(
            json.dumps(json_safe(result.summary), indent=2, sort_keys=True) + "\n")
        (tmp / "config.toml").write_text(rerunnable(result.scenario).to_toml())
    return Path(out_dir)


def rerunnable(scenario: Scenario) -> Scenario:
    """``scenario`` with its file paths (a zone spec, a request file) made absolute, so a
    run's ``config.toml`` reruns from any directory (``run --config RUN/config.toml``)."""
    from microtransit.zone.custom import is_spec_path

    changes: dict[str, str] = {}
    if is_spec_path(scenario.zone):
        changes["zone"] = str(Path(scenario.zone).expanduser().resolve())
    if scenario.requests_file:
        changes["requests_file"] = str(Path(scenario.requests_file).expanduser().resolve())
    return scenario.replace(**changes) if changes else scenario
