"""Report: paper-style tables, figures, maps and one HTML report.

>>> from microtransit.report import build_report
>>> build_report("sweeps/paper").html        # sweeps/paper/report/report.html

The paper's published numbers these are compared with are in :mod:`microtransit.paper`.
"""

from microtransit.report.costs import cost_table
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
    "Finding",
    "Report",
    "build_report",
    "check_findings",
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
