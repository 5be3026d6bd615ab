"""Paper-style tables from a sweep's summaries (one row per run, see
:meth:`microtransit.experiments.ResultStore.load_summaries`).

Scenarios replicated over seeds (SFL I) are reported as the mean over seeds with a 95%
confidence interval of that mean (Student t, ``n - 1`` degrees of freedom); a scenario
with one seed has no interval.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as sps

from microtransit.config import SFLS
from microtransit.paper import HOURLY_COSTS, PAPER_EMPTY_KM, PAPER_FLEETS, PAPER_USERS
from microtransit.report.costs import cost_table

KEYS = ["zone", "fleet", "sfl", "ridership"]
METRICS = [
    "requests", "users", "wait_mean_s", "wait_sd_s", "wait_p95_s", "wait_max_s",
    "travel_mean_s", "travel_sd_s", "travel_p95_s", "km_total", "empty_km", "shared_km",
    "ridesharing_rate", "relocation_km", "km_max_vehicle",
]
# the scenario fields that define the paper's grid; any other field that varies in a
# sweep (rebalance mode, dispatcher, ...) makes a separate variant
GRID_FIELDS = {"key", "zone", "fleet", "sfl", "ridership", "seed"}


def add_variant(runs: pd.DataFrame) -> pd.DataFrame:
    """Add a ``variant`` column naming the non-grid scenario fields that vary in the sweep
    (e.g. ``rebalance.mode=parked-aware``); ``default`` when none varies.

    Reads each run's scenario from the ``scenario`` column (a dict).
    """
    runs = runs.copy()
    flat = [_flatten(s) for s in runs["scenario"]]
    names = sorted({k for f in flat for k in f} - GRID_FIELDS)
    varying = [k for k in names if len({repr(f.get(k)) for f in flat}) > 1]
    runs["variant"] = [
        ", ".join(f"{k}={f.get(k)}" for k in varying) if varying else "default" for f in flat
    ]
    return runs


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def primary_variant(runs: pd.DataFrame) -> str:
    """The variant with the most runs (``default`` on a tie)."""
    counts = runs["variant"].value_counts()
    best = counts[counts == counts.max()].index
    return "default" if "default" in best else str(sorted(best)[0])


def scenario_stats(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per zone x fleet x SFL x ridership: each metric's mean over seeds
    (``<metric>``), its 95% CI half-width (``<metric>_ci``), its standard deviation over
    seeds (``<metric>_seed_sd``, ddof=1; NaN for one seed), the seed count ``n``, and the
    pooled trip-level standard deviation of wait and travel time over all seeds
    (``wait_pooled_sd_s``, ``travel_pooled_sd_s``; per-run sds are taken as ddof=1)."""
    runs = runs.copy()
    if "km_per_vehicle" in runs:
        runs["km_max_vehicle"] = runs["km_per_vehicle"].map(
            lambda v: float(np.max(v)) if v is not None and len(v) else math.nan
        )
    metrics = [m for m in METRICS if m in runs]
    rows = []
    for key, g in runs.groupby(KEYS, sort=True):
        row = dict(zip(KEYS, key, strict=True))
        row["n"] = len(g)
        for m in metrics:
            vals = g[m].astype(float).to_numpy()
            row[m] = float(np.mean(vals))
            row[f"{m}_ci"] = ci95(vals)
            row[f"{m}_seed_sd"] = float(np.std(vals, ddof=1)) if len(vals) > 1 else math.nan
        for part in ("wait", "travel"):
            if {f"{part}_mean_s", f"{part}_sd_s", "requests"} <= set(g):
                row[f"{part}_pooled_sd_s"] = pooled_sd(
                    g["requests"].to_numpy(), g[f"{part}_mean_s"].to_numpy(),
                    g[f"{part}_sd_s"].to_numpy(),
                )
        rows.append(row)
    out = pd.DataFrame(rows)
    out["sfl"] = pd.Categorical(out["sfl"], categories=list(SFLS), ordered=True)
    return out.sort_values(KEYS).reset_index(drop=True)


def ci95(values: Sequence[float] | np.ndarray) -> float:
    """Half-width of the 95% confidence interval of the mean (NaN for fewer than 2)."""
    x = np.asarray(values, dtype=float)
    if len(x) < 2:
        return math.nan
    return float(sps.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))


def pooled_sd(n: np.ndarray, means: np.ndarray, sds: np.ndarray) -> float:
    """Standard deviation of the union of groups given each group's size, mean and sd."""
    n = np.asarray(n, dtype=float)
    if n.sum() < 2:
        return math.nan
    grand = float(np.sum(n * means) / n.sum())
    ss = np.sum((n - 1) * np.nan_to_num(sds) ** 2) + np.sum(n * (means - grand) ** 2)
    return float(math.sqrt(ss / (n.sum() - 1)))


def _fleets(stats: pd.DataFrame, zone: str) -> list[int]:
    return sorted(int(f) for f in stats.loc[stats["zone"] == zone, "fleet"].unique())


def empty_km_table(stats: pd.DataFrame, zone: str, *, with_ci: bool = False) -> pd.DataFrame:
    """The paper's table 4 / 5: total empty km, rows SFL, columns (ridership, fleet).

    With ``with_ci``, cells are strings ``"mean ± ci"`` where a CI exists.
    """
    return _pivot(stats, zone, "empty_km", with_ci=with_ci, digits=1)


def paper_empty_km_table(zone: str) -> pd.DataFrame:
    """The paper's published empty km for ``zone`` in the layout of :func:`empty_km_table`."""
    fleets = PAPER_FLEETS[zone]
    data = PAPER_EMPTY_KM[zone]
    cols = pd.MultiIndex.from_tuples([(r, f) for r in (1, 2, 3) for f in fleets],
                                     names=["ridership", "fleet"])
    rows = [[data[s][r][i] for r in (1, 2, 3) for i in range(3)] for s in SFLS]
    return pd.DataFrame(rows, index=pd.Index(list(SFLS), name="sfl"), columns=cols)


def _pivot(stats: pd.DataFrame, zone: str, metric: str, *, with_ci: bool, digits: int,
           scale: float = 1.0) -> pd.DataFrame:
    z = stats[stats["zone"] == zone]
    fleets = _fleets(stats, zone)
    rids = sorted(int(r) for r in z["ridership"].unique())
    cols = pd.MultiIndex.from_tuples([(r, f) for r in rids for f in fleets],
                                     names=["ridership", "fleet"])
    sfls = [s for s in SFLS if s in set(z["sfl"].astype(str))]
    table = pd.DataFrame(index=pd.Index(sfls, name="sfl"), columns=cols,
                         dtype=object if with_ci else float)
    for _, row in z.iterrows():
        v = row[metric] * scale
        cell: str | float
        if with_ci:
            ci = row.get(f"{metric}_ci", math.nan) * scale
            cell = f"{v:.{digits}f}" + ("" if math.isnan(ci) else f" ± {ci:.{digits}f}")
        else:
            cell = round(float(v), digits)
        table.loc[str(row["sfl"]), (int(row["ridership"]), int(row["fleet"]))] = cell
    return table


def waits_table(stats: pd.DataFrame) -> pd.DataFrame:
    """Waiting time per zone x fleet x SFL x ridership, in minutes: mean, sd and 95th
    percentile (each the mean over seeds), the mean's 95% CI over seeds, and seeds ``n``."""
    out = stats[[*KEYS, "n"]].copy()
    requests = stats["requests"]
    # a count when every seed's day has the same number of requests (SFL II-IV, the base day)
    whole = bool(np.all(np.isclose(requests, np.round(requests))))
    out["requests"] = np.round(requests).astype("Int64") if whole else requests
    out["wait_mean_min"] = stats["wait_mean_s"] / 60
    out["wait_mean_ci_min"] = stats["wait_mean_s_ci"] / 60
    out["wait_sd_min"] = stats["wait_sd_s"] / 60
    out["wait_p95_min"] = stats["wait_p95_s"] / 60
    out["travel_mean_min"] = stats["travel_mean_s"] / 60
    return out.round(2)


def users_by_ridership(stats: pd.DataFrame, zone: str) -> dict[int, float]:
    """Users per ridership level in the sweep (mean over runs: equal across SFLs and fleets
    when the demand does not depend on them)."""
    z = stats[stats["zone"] == zone]
    return {int(r): float(g["users"].mean()) for r, g in z.groupby("ridership")}


def sweep_cost_table(stats: pd.DataFrame, zone: str,
                     hourly: Sequence[int] = HOURLY_COSTS) -> pd.DataFrame:
    """Cost per user over hourly costs for the sweep's own user counts."""
    return cost_table(users_by_ridership(stats, zone), _fleets(stats, zone), hourly=hourly)


def paper_cost_table(zone: str, hourly: Sequence[int] = HOURLY_COSTS) -> pd.DataFrame:
    """Cost per user from the paper's user counts (the corrected tables 6-9)."""
    return cost_table(PAPER_USERS[zone], PAPER_FLEETS[zone], hourly=hourly)


def km_per_vehicle(runs: pd.DataFrame) -> pd.DataFrame:
    """Long table: one row per run and vehicle (zone, fleet, sfl, ridership, seed,
    vehicle, km)."""
    rows = []
    for _, r in runs.iterrows():
        for v, km in enumerate(r["km_per_vehicle"]):
            rows.append((r["zone"], int(r["fleet"]), str(r["sfl"]), int(r["ridership"]),
                         int(r["seed"]), v, float(km)))
    return pd.DataFrame(rows, columns=["zone", "fleet", "sfl", "ridership", "seed",
                                       "vehicle", "km"])


# ----- operating rules (docs/operating-rules.md "Outputs") ------------------------------
STATUSES = ("served", "rejected", "cancelled", "no_show")


def status_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Per zone x fleet x SFL x ridership, the share of requests served, rejected,
    cancelled and no-show (each the mean over seeds, in %) and the promises kept late
    (mean count); empty when every request of every run was served (the paper's rules)."""
    rates = [f"{s}_rate" for s in STATUSES]
    if not set(rates) <= set(runs) or not (runs[rates[1:]].fillna(0.0) > 0).to_numpy().any():
        return pd.DataFrame()
    cols = rates + (["promises_late"] if "promises_late" in runs else [])
    g = runs[[*KEYS, *cols]].fillna({c: 0.0 for c in cols}).groupby(KEYS, sort=True,
                                                                       observed=True)
    out = g[cols].mean()
    out[rates] *= 100.0
    out.columns = [f"{s}_pct" for s in STATUSES] + (
        ["promises_late"] if "promises_late" in cols else [])
    out.insert(0, "n", g.size())
    return out.round(2)


def _per_key(runs: pd.DataFrame, column: str, name: str,
             fields: Sequence[tuple[str, str, float]]) -> pd.DataFrame:
    """Rows per zone x fleet x SFL x ridership x ``name`` (each key of the runs' ``column``
    dicts), each field ``(summary key, table column, scale)`` the mean over seeds."""
    if column not in runs:
        return pd.DataFrame()
    rows = []
    for key, g in runs.groupby(KEYS, sort=True):
        per: dict[str, list[dict[str, Any]]] = {}
        for d in g[column]:
            if isinstance(d, dict):
                for k, v in d.items():
                    per.setdefault(str(k), []).append(v)
        for k in sorted(per):
            row: dict[str, Any] = dict(zip(KEYS, key, strict=True))
            row[name] = k
            row["n"] = len(per[k])
            for src, col, scale in fields:
                # a NaN (no rider of the kind) is null in summary.json
                vals = np.array([math.nan if v.get(src) is None else float(v[src])
                                 for v in per[k]])
                row[col] = float(np.nanmean(vals)) * scale if np.isfinite(vals).any() \
                    else math.nan
            rows.append(row)
    if not rows:
        return pd.DataFrame()
    return pd.DataFrame(rows).set_index([*KEYS, name]).round(2)


def vehicle_type_table(runs: pd.DataFrame) -> pd.DataFrame:
    """KPIs per vehicle type (the summaries' ``by_vehicle_type``: vehicles, km, hours in
    service, breaks taken, trips, users, mean wait in minutes), means over seeds; empty
    for runs without ``[[fleet]]`` groups."""
    return _per_key(runs, "by_vehicle_type", "type", [
        ("vehicles", "vehicles", 1.0), ("km", "km", 1.0),
        ("hours_in_service", "hours_in_service", 1.0), ("breaks_taken", "breaks_taken", 1.0),
        ("trips", "trips", 1.0), ("users", "users", 1.0),
        ("wait_mean_s", "wait_mean_min", 1 / 60)])


def request_group_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Waits per group of requests (the summaries' ``by_request_group``: wheelchair riders
    and the others: trips, served, mean and 95th-percentile wait in minutes), means over
    seeds; empty for runs without wheelchair riders or fleet groups."""
    return _per_key(runs, "by_request_group", "group", [
        ("trips", "trips", 1.0), ("served", "served", 1.0),
        ("wait_mean_s", "wait_mean_min", 1 / 60), ("wait_p95_s", "wait_p95_min", 1 / 60)])
