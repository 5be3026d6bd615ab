"""Per-trip, per-vehicle and scenario summaries from a run's tables (docs/design.md §10)."""

from __future__ import annotations

from decimal import ROUND_HALF_UP, Decimal
from fractions import Fraction
from typing import Any

import numpy as np
import pandas as pd

from microtransit.paper import DAILY_SERVICE_HOURS, HOURLY_COSTS


def cost_per_user(
    hourly: float, fleet: int, users: float, *, hours: float = DAILY_SERVICE_HOURS
) -> float:
    """A day's fleet cost divided by its users, in dollars: hourly cost x hours of service
    x fleet size / users (paper Section 4.8).

    Raises
    ------
    ValueError
        If ``users`` is not positive.
    """
    if not users > 0:
        raise ValueError("users must be positive")
    return hourly * hours * fleet / users


def cost_per_user_cents(
    hourly: int | str, fleet: int, users: int, *, hours: int = DAILY_SERVICE_HOURS
) -> Decimal:
    """:func:`cost_per_user` rounded to the cent, exactly (half a cent rounds up)."""
    if users <= 0:
        raise ValueError("users must be positive")
    exact = Fraction(Decimal(str(hourly))) * hours * fleet / users
    return (Decimal(exact.numerator) / Decimal(exact.denominator)).quantize(
        Decimal("0.01"), rounding=ROUND_HALF_UP
    )


def trip_metrics(trips: pd.DataFrame) -> pd.DataFrame:
    """Waiting, travel and detour per trip."""
    out = trips.copy()
    out["wait_s"] = out["t_pickup"] - out["t_request"]
    out["travel_s"] = out["t_dropoff"] - out["t_pickup"]
    out["detour_s"] = out["travel_s"] - out["direct_time_s"]
    return out


def vehicle_metrics(legs: pd.DataFrame, fleet: int) -> pd.DataFrame:
    """Km driven, empty km, shared km and relocation km per vehicle (all vehicles listed)."""
    km = legs["distance_m"] / 1000.0
    frame = pd.DataFrame({
        "vehicle_id": legs["vehicle_id"],
        "km": km,
        "empty_km": km.where(legs["onboard_passengers"] == 0, 0.0),
        "shared_km": km.where(legs["onboard_requests"] > 1, 0.0),
        "relocation_km": km.where(legs["kind"] == "relocate", 0.0),
    })
    per = frame.groupby("vehicle_id").sum()
    per = per.reindex(range(fleet), fill_value=0.0)
    per.index.name = "vehicle_id"
    return per.reset_index()


def _stats(values: np.ndarray) -> tuple[float, float, float, float]:
    if len(values) == 0:
        return (float("nan"),) * 4
    sd = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
    return float(np.mean(values)), sd, float(np.percentile(values, 95)), float(np.max(values))


def summarize(
    trips: pd.DataFrame,
    legs: pd.DataFrame,
    epochs: pd.DataFrame,
    *,
    fleet: int,
    service_hours: float = DAILY_SERVICE_HOURS,
) -> dict[str, Any]:
    """The scenario summary written to ``summary.json`` (timing fields excluded).

    Riders' KPIs (waits, travel times, cost per user) are over the served requests; the
    others are counted by status (docs/operating-rules.md "Outputs").
    """
    served = served_mask(trips)
    t = trip_metrics(trips[served])
    per_vehicle = vehicle_metrics(legs, fleet)
    wait = t["wait_s"].to_numpy(dtype=float)
    travel = t["travel_s"].to_numpy(dtype=float)
    km_total = float(per_vehicle["km"].sum())
    users = int(t["passengers"].sum())
    solve = epochs.loc[epochs["status"] != "empty", "solve_s"].to_numpy(dtype=float)
    w_mean, w_sd, w_p95, w_max = _stats(wait)
    tr_mean, tr_sd, tr_p95, tr_max = _stats(travel)
    shared_km = float(per_vehicle["shared_km"].sum())
    return {
        "requests": len(trips),
        "users": users,
        **status_counts(trips),
        **(quote_counts(trips, epochs) if "quoted_pickup" in trips.columns else {}),
        "wait_mean_s": w_mean,
        "wait_sd_s": w_sd,
        "wait_p95_s": w_p95,
        "wait_max_s": w_max,
        "travel_mean_s": tr_mean,
        "travel_sd_s": tr_sd,
        "travel_p95_s": tr_p95,
        "travel_max_s": tr_max,
        "direct_mean_s": float(t["direct_time_s"].mean()) if len(t) else float("nan"),
        "km_total": km_total,
        "km_per_vehicle": [float(x) for x in per_vehicle["km"]],
        "empty_km": float(per_vehicle["empty_km"].sum()),
        "shared_km": shared_km,
        "ridesharing_rate": shared_km / km_total if km_total > 0 else 0.0,
        "relocation_km": float(per_vehicle["relocation_km"].sum()),
        "cost_per_user": {
            str(c): cost_per_user(c, fleet=fleet, users=users, hours=service_hours)
            for c in HOURLY_COSTS
        } if users else {},
        "dispatch_s_mean": float(solve.mean()) if len(solve) else 0.0,
        "dispatch_s_p95": float(np.percentile(solve, 95)) if len(solve) else 0.0,
        "dispatch_s_max": float(solve.max()) if len(solve) else 0.0,
        "epochs": len(epochs),
        "dispatch_epochs": len(solve),
        "fallbacks": int((epochs["status"] == "fallback").sum()),
        "penalty_capped_epochs": int((epochs["penalty_capped"] > 0).sum()),
        "day_end_s": float(trips["t_dropoff"].max()) if len(trips) else float("nan"),
    }


#: promised pickups are checked with this slack against float round-off
PROMISE_TOL_S = 1e-6
#: ride limits: round-off and the dispatchers' 1e-6 s slack per re-plan (as the audit)
RIDE_LIMIT_TOL_S = 1e-3


def served_mask(trips: pd.DataFrame) -> np.ndarray:
    """Which trips were ridden to their drop-off (``status == "served"``; every trip of a
    table without a status column)."""
    if "status" not in trips.columns:
        return np.ones(len(trips), dtype=bool)
    return np.asarray(trips["status"] == "served", dtype=bool)


def status_counts(trips: pd.DataFrame) -> dict[str, Any]:
    """Requests served, rejected, cancelled and no-show, and their shares of all requests."""
    out: dict[str, Any] = {}
    n = len(trips)
    status = trips["status"] if "status" in trips.columns else pd.Series(["served"] * n)
    for name, key in (("served", "served"), ("rejected", "rejected"),
                      ("cancelled", "cancelled"), ("no_show", "no_show")):
        count = int((status == name).sum())
        out[f"requests_{key}"] = count
        out[f"{key}_rate"] = count / n if n else 0.0
    # served later than promised: only by delays the planner could not know (a driver's
    # response, a no-show's wait; docs/operating-rules.md)
    late = 0
    if "promised_pickup_by" in trips.columns:
        by = trips["promised_pickup_by"].to_numpy(dtype=float)
        with np.errstate(invalid="ignore"):
            late = int((trips["t_pickup"].to_numpy(dtype=float) > by + PROMISE_TOL_S).sum())
    out["promises_late"] = late
    return out


def rides_over_limit(trips: pd.DataFrame, *, ride_factor: float, ride_slack_s: float) -> int:
    """Served rides longer than their limit ``max(ride_factor * direct, direct +
    ride_slack_s)``: only a no-show's wait with the rider on board, which no plan foresees,
    makes one (docs/operating-rules.md "Cancellations and no-shows")."""
    direct = trips["direct_time_s"].to_numpy(dtype=float)
    ride = trips["t_dropoff"].to_numpy(dtype=float) - trips["t_pickup"].to_numpy(dtype=float)
    limit = np.maximum(ride_factor * direct, direct + ride_slack_s)
    with np.errstate(invalid="ignore"):
        return int((ride > limit + RIDE_LIMIT_TOL_S).sum())


def quote_counts(trips: pd.DataFrame, epochs: pd.DataFrame) -> dict[str, Any]:
    """With quotes (docs/operating-rules.md "Promises and rejection"): requests quoted; of
    the served ones, how many were picked up at another time than quoted (a later plan
    moved the pickup within its window) and by how much on average (seconds, signed); and
    the epochs whose dispatcher left a quoted request unserved, so the quote's own plans
    were kept (``fallback_reason`` "quote kept: ...")."""
    q = trips["quoted_pickup"].to_numpy(dtype=float)
    picked = trips["t_pickup"].to_numpy(dtype=float)
    both = np.isfinite(q) & np.isfinite(picked)
    shift = picked[both] - q[both]
    moved = np.abs(shift) > PROMISE_TOL_S
    return {
        "requests_quoted": int(np.isfinite(q).sum()),
        "pickups_moved_from_quote": int(moved.sum()),
        "pickup_shift_from_quote_mean_s": float(shift.mean()) if len(shift) else 0.0,
        "quote_kept_epochs": int(epochs["fallback_reason"].astype(str)
                                 .str.startswith("quote kept").sum()),
    }
