"""Metrics: event log to per-trip, per-vehicle and summary tables."""
