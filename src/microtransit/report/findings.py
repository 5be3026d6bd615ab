"""The paper's findings (docs/design.md §11, paper Section 4) checked against a sweep.

Each finding is either a *direction* ("waits fall with fleet size"), checked on every
comparable cell of the grid and reproduced when it holds in all of them (``mostly`` when
in more than half), or a *level* ("mean wait 7-10 min"), reported beside our number:
``close`` when within 25% of the paper's value (or inside its range), else ``differs``.
Our demand and road networks are stand-ins for the pilot's, so levels are expected to
differ; the directions are what the sweep can confirm.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from microtransit.paper import (
    BALANCE_CV,
    MAX_KM_PER_SHUTTLE,
    MEAN_WAIT_RANGE_MIN,
    WAIT_P95_MIN,
)

REPRODUCED = "reproduced"
MOSTLY = "mostly"
NOT_REPRODUCED = "not reproduced"
CLOSE = "close"
DIFFERS = "differs"
NOT_CHECKED = "not checked"
LEVEL_TOLERANCE = 0.25


@dataclass(frozen=True)
class Finding:
    """One published result beside ours."""

    topic: str
    paper: str  # the paper's statement
    ours: str  # our number(s)
    verdict: str  # reproduced | mostly | not reproduced | close | differs | not checked
    kind: str  # "direction" or "level"


def _direction(topic: str, paper: str, held: int, total: int, failing: list[str],
               what: str) -> Finding:
    """A direction finding: reproduced when it holds in every group; the groups where it
    does not are named, so a reader can look them up in the tables."""
    if total == 0:
        return Finding(topic, paper, "no comparable runs", NOT_CHECKED, "direction")
    if held == total:
        verdict = REPRODUCED
    elif held > total / 2:
        verdict = MOSTLY
    else:
        verdict = NOT_REPRODUCED
    ours = f"holds in {held} of {total} {what}"
    if failing and held:
        shown = "; ".join(failing[:MAX_NAMED])
        more = f" and {len(failing) - MAX_NAMED} more" if len(failing) > MAX_NAMED else ""
        ours += f"; not in {shown}{more}"
    return Finding(topic, paper, ours, verdict, "direction")


#: Groups named where a direction finding fails (the rest counted).
MAX_NAMED = 6


def _label(by: list[str], key: Any) -> str:
    """A group as a reader finds it in the tables: "belvedere, SFL II, 3x, 4 shuttles"."""
    keys = key if isinstance(key, tuple) else (key,)
    parts = []
    for col, k in zip(by, keys, strict=True):
        parts.append({"sfl": f"SFL {k}", "ridership": f"{k}x",
                      "fleet": f"{k} shuttles"}.get(col, str(k)))
    return " ".join(parts)


def _level(topic: str, paper: str, ours: float | None, target: float | tuple[float, float],
           unit: str, digits: int = 1) -> Finding:
    if ours is None or math.isnan(ours):
        return Finding(topic, paper, "no comparable runs", NOT_CHECKED, "level")
    if isinstance(target, tuple):
        lo, hi = target
        ok = lo * (1 - LEVEL_TOLERANCE) <= ours <= hi * (1 + LEVEL_TOLERANCE)
    else:
        ok = abs(ours - target) <= LEVEL_TOLERANCE * target
    return Finding(topic, paper, f"{ours:.{digits}f} {unit}", CLOSE if ok else DIFFERS, "level")


def _range_level(topic: str, paper: str, values: pd.Series, target: tuple[float, float],
                 unit: str) -> Finding:
    if values.empty:
        return Finding(topic, paper, "no comparable runs", NOT_CHECKED, "level")
    lo, hi = float(values.min()), float(values.max())
    ok = lo >= target[0] * (1 - LEVEL_TOLERANCE) and hi <= target[1] * (1 + LEVEL_TOLERANCE)
    return Finding(topic, paper, f"{lo:.1f}-{hi:.1f} {unit}", CLOSE if ok else DIFFERS, "level")


def count_monotone(stats: pd.DataFrame, by: list[str], along: str, metric: str, *,
                   decreasing: bool) -> tuple[int, int, list[str]]:
    """In how many groups ``by`` is ``metric`` strictly monotone along ``along`` (groups
    with fewer than two values along it are not counted): held, counted, the failing."""
    held = total = 0
    failing: list[str] = []
    for key, g in stats.groupby(by, observed=True):
        vals = g.sort_values(along)[metric].to_numpy(dtype=float)
        if len(vals) < 2 or np.isnan(vals).any():
            continue
        total += 1
        d = np.diff(vals)
        ok = bool(np.all(d < 0) if decreasing else np.all(d > 0))
        held += ok
        if not ok:
            failing.append(_label(by, key))
    return held, total, failing


def count_pairs(stats: pd.DataFrame, by: list[str], better: Callable[[Mapping[str, float]], bool],
                metric: str, needs: tuple[str, ...]) -> tuple[int, int, list[str]]:
    """In how many groups ``by`` does ``better({sfl: metric})`` hold (groups having every
    SFL in ``needs``): held, counted, the failing."""
    held = total = 0
    failing: list[str] = []
    for key, g in stats.groupby(by, observed=True):
        vals = {str(s): float(v) for s, v in zip(g["sfl"], g[metric], strict=True)}
        if not all(s in vals for s in needs):
            continue
        total += 1
        ok = bool(better(vals))
        held += ok
        if not ok:
            failing.append(_label(by, key))
    return held, total, failing


def check_findings(
    stats: pd.DataFrame,
    km: pd.DataFrame,
    *,
    pooled_p95_min: Mapping[tuple[str, int], float] | None = None,
) -> list[Finding]:
    """Every finding of docs/design.md §11 (and the paper's Section 4 discussion) against a sweep.

    Parameters
    ----------
    stats
        :func:`~microtransit.report.tables.scenario_stats` of the sweep.
    km
        :func:`~microtransit.report.tables.km_per_vehicle` of the sweep.
    pooled_p95_min
        ``(zone, ridership) -> 95th percentile wait in minutes`` over all trips of all
        SFLs and fleets (from the runs' trips tables); when missing, the mean of the
        runs' own 95th percentiles is used instead.
    """
    s = stats.copy()
    s["sfl"] = s["sfl"].astype(str)
    s["wait_min"] = s["wait_mean_s"] / 60
    s["km_per_vehicle_mean"] = s["km_total"] / s["fleet"]
    base = s[s["ridership"] == 1]
    out: list[Finding] = []
    names = {"belvedere": "Belvedere", "west-atlanta": "West Atlanta"}
    for zone, name in names.items():
        rng = MEAN_WAIT_RANGE_MIN[zone]
        hum = base[(base["zone"] == zone) & base["sfl"].isin(["I", "II"])]
        out.append(_range_level(
            f"{name}: mean wait, SFL I/II, base ridership",
            f"average waits of {rng[0]:g}-{rng[1]:g} min", hum["wait_min"], rng, "min"))
        for rid, target in WAIT_P95_MIN[zone].items():
            z = s[(s["zone"] == zone) & (s["ridership"] == rid)]
            if pooled_p95_min and (zone, rid) in pooled_p95_min:
                ours: float | None = pooled_p95_min[(zone, rid)]
            else:
                ours = float(z["wait_p95_s"].mean() / 60) if len(z) else None
            label = "base" if rid == 1 else "3x"
            out.append(_level(
                f"{name}: 95th percentile wait, all SFLs and fleets, {label} ridership",
                f"{target} min", ours, target, "min", 2))

    out.append(_direction(
        "Waits fall with fleet size", "increasing the fleet size consistently reduces "
        "average waiting times in both zones",
        *count_monotone(s, ["zone", "sfl", "ridership"], "fleet", "wait_min", decreasing=True),
        "zone x SFL x ridership series"))
    cells = ["zone", "fleet"]
    out.append(_direction(
        "SFL II waits below SFL I", "eliminating driver response delays (SFL II) yields "
        "slightly lower waiting times than SFL I (base ridership)",
        *count_pairs(base, cells, lambda v: v["II"] < v["I"], "wait_min", ("I", "II")),
        "zone x fleet cells"))
    out.append(_direction(
        "SFL III waits below SFL II", "average waiting times decrease from SFL II to III",
        *count_pairs(base, cells, lambda v: v["III"] < v["II"], "wait_min", ("II", "III")),
        "zone x fleet cells"))
    out.append(_direction(
        "SFL IV waits below SFL III", "the benefits are further evidenced in SFL IV",
        *count_pairs(base, cells, lambda v: v["IV"] < v["III"], "wait_min", ("III", "IV")),
        "zone x fleet cells"))
    out.append(_direction(
        "Travel times roughly equal across SFLs", "travel times remain largely unchanged "
        "across all SFLs (here: highest mean within 15% of the lowest, base ridership)",
        *count_pairs(base, cells, lambda v: max(v.values()) <= 1.15 * min(v.values()),
                     "travel_mean_s", ("I", "II", "III", "IV")),
        "zone x fleet cells"))
    smallest = s[s["fleet"] == s.groupby("zone")["fleet"].transform("min")]
    out.append(_direction(
        "3x ridership saturates small fleets", "at lower fleet sizes, 3x ridership leads to "
        "pronounced increases in waiting times",
        *count_monotone(smallest, ["zone", "sfl"], "ridership", "wait_min", decreasing=False),
        "zone x SFL series at the smallest fleet"))
    out.append(_direction(
        "Km per shuttle falls with fleet size", "increasing the fleet size generally reduces "
        "the distance traveled by shuttles",
        *count_monotone(s, ["zone", "sfl", "ridership"], "fleet", "km_per_vehicle_mean",
                        decreasing=True), "zone x SFL x ridership series"))
    out.append(_direction(
        "Total distance grows with ridership", "the total distance traveled increases as "
        "ridership levels increase",
        *count_monotone(s, ["zone", "sfl", "fleet"], "ridership", "km_total", decreasing=False),
        "zone x SFL x fleet series"))
    all_cells = ["zone", "fleet", "ridership"]
    out.append(_direction(
        "SFL III drives fewer km than SFL I and II", "shuttles of SFL III travel fewer "
        "kilometers on average compared to shuttles of SFLs I and II",
        *count_pairs(s, all_cells, lambda v: v["III"] < min(v["I"], v["II"]), "km_total",
                     ("I", "II", "III")), "zone x fleet x ridership cells"))
    out.append(_direction(
        "SFL IV drives the fewest km", "SFL IV scenarios yield the shortest distance traveled",
        *count_pairs(s, all_cells, lambda v: v["IV"] <= min(v["I"], v["II"], v["III"]),
                     "km_total", ("I", "II", "III", "IV")), "zone x fleet x ridership cells"))
    out.append(_direction(
        "SFL III/IV drive fewer empty km than I/II (tables 4, 5)", "SFLs III and IV "
        "demonstrate consistent reductions in empty kilometers over SFLs I and II",
        *count_pairs(s, all_cells, lambda v: max(v["III"], v["IV"]) < min(v["I"], v["II"]),
                     "empty_km", ("I", "II", "III", "IV")), "zone x fleet x ridership cells"))
    out.append(_direction(
        "Empty km grow with ridership", "total empty kilometers increase for all SFLs with "
        "increasing ridership",
        *count_monotone(s, ["zone", "sfl", "fleet"], "ridership", "empty_km", decreasing=False),
        "zone x SFL x fleet series"))
    cap = f"{MAX_KM_PER_SHUTTLE:g}"
    if km.empty:
        out.append(Finding(f"No shuttle over about {cap} km a day", "shuttles traveled no "
                           f"more than approximately {cap} kilometers", "no runs", NOT_CHECKED,
                           "level"))
    else:
        top = float(km["km"].max())
        out.append(Finding(
            f"No shuttle over about {cap} km a day", "shuttles traveled no more than "
            f"approximately {cap} kilometers throughout the entire simulation day",
            f"maximum {top:.1f} km",
            REPRODUCED if top <= MAX_KM_PER_SHUTTLE * 1.05 else NOT_REPRODUCED, "direction"))
        out.append(balance_finding(km))
    out.append(_direction(
        "Ridesharing falls with fleet size", "ridesharing rates decrease with larger fleet "
        "sizes",
        *count_monotone(s, ["zone", "sfl", "ridership"], "fleet", "ridesharing_rate",
                        decreasing=True), "zone x SFL x ridership series"))
    out.append(_direction(
        "Ridesharing grows with demand at small fleets", "at lower fleet sizes, ridesharing "
        "rates generally increase with higher demand",
        *count_monotone(smallest, ["zone", "sfl"], "ridership", "ridesharing_rate",
                        decreasing=False), "zone x SFL series at the smallest fleet"))
    rate = float(s["ridesharing_rate"].mean()) if len(s) else math.nan
    out.append(Finding(
        "Ridesharing is low overall", "overall, ridesharing levels were relatively low",
        f"mean rate {100 * rate:.1f}% of km", REPRODUCED if rate < 0.25 else NOT_REPRODUCED,
        "direction") if not math.isnan(rate) else
        Finding("Ridesharing is low overall", "", "no runs", NOT_CHECKED, "direction"))
    users = s.groupby(["zone", "ridership"])["users"].mean().reset_index()
    users["sfl"] = "-"
    out.append(_direction(
        "Cost per user falls with ridership", "the cost per user decreases substantially as "
        "ridership increases (more users per day for the same fleet)",
        *count_monotone(users, ["zone"], "ridership", "users", decreasing=False), "zones"))
    return out


def balance_finding(km: pd.DataFrame) -> Finding:
    """Balanced fleets, judged per zone and fleet: the median over that group's runs of the
    coefficient of variation of km per shuttle must be below :data:`BALANCE_CV`."""
    cv = km.groupby(["zone", "fleet", "sfl", "ridership", "seed"])["km"].agg(
        lambda x: x.std(ddof=0) / x.mean() if x.mean() > 0 else 0.0)
    by_group = cv.groupby(level=["zone", "fleet"]).median()
    held = int((by_group < BALANCE_CV).sum())
    parts = []
    for zone in by_group.index.get_level_values("zone").unique():
        g = by_group.loc[zone]
        parts.append(f"{zone} " + ", ".join(f"{f}: {v:.2f}" for f, v in g.items()))
    ours = (f"median CV by zone and fleet: {'; '.join(parts)} "
            f"(worst run {cv.max():.2f}); {held} of {len(by_group)} groups below "
            f"{BALANCE_CV:g}")
    found = _direction("Balanced use of the fleet", "under any scenario, all shuttles "
                       "exhibit relatively similar travel distances (here: in every zone and "
                       f"fleet, median coefficient of variation below {BALANCE_CV:g})",
                       held, len(by_group),
                       [f"{z} {f} shuttles" for (z, f), v in by_group.items()
                        if not v < BALANCE_CV], "zone x fleet groups")
    return Finding(found.topic, found.paper, ours, found.verdict, found.kind)
