"""Metrics: event log to per-trip, per-vehicle and summary tables (docs/design.md §10)."""

from microtransit.metrics.summary import (
    cost_per_user,
    cost_per_user_cents,
    summarize,
    trip_metrics,
    vehicle_metrics,
)

__all__ = ["cost_per_user", "cost_per_user_cents", "summarize", "trip_metrics", "vehicle_metrics"]
