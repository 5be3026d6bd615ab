"""Metrics: event log to per-trip, per-vehicle and summary tables (docs/design.md §10)."""

from microtransit.metrics.summary import (
    HOURLY_COSTS,
    cost_per_user,
    summarize,
    trip_metrics,
    vehicle_metrics,
)

__all__ = ["HOURLY_COSTS", "cost_per_user", "summarize", "trip_metrics", "vehicle_metrics"]
