"""Report: paper-style tables, figures, maps and one HTML report.

>>> from microtransit.report import build_report
>>> build_report("sweeps/paper").html        # sweeps/paper/report/report.html
"""

from microtransit.report.costs import (
    HOURLY_COSTS,
    PAPER_USERS,
    cost_per_user,
    cost_per_user_cents,
    cost_table,
)
from microtransit.report.findings import Finding, check_findings
from microtransit.report.html import Report, build_report
from microtransit.report.maps import tracks_map, write_tracks_map
from microtransit.report.tables import (
    empty_km_table,
    km_per_vehicle,
    paper_empty_km_table,
    scenario_stats,
    sweep_cost_table,
    waits_table,
)

__all__ = [
    "HOURLY_COSTS",
    "PAPER_USERS",
    "Finding",
    "Report",
    "build_report",
    "check_findings",
    "cost_per_user",
    "cost_per_user_cents",
    "cost_table",
    "empty_km_table",
    "km_per_vehicle",
    "paper_empty_km_table",
    "scenario_stats",
    "sweep_cost_table",
    "tracks_map",
    "waits_table",
    "write_tracks_map",
]
