"""Demand: requests, synthetic histories, ridership scaling, driver response times."""

from microtransit._types import FloatArray, IntArray
from microtransit.demand.io import (
    read_history,
    read_requests,
    validate_frame,
    write_requests,
    write_table,
)
from microtransit.demand.load import load_demand
from microtransit.demand.model import Demand, Request
from microtransit.demand.nyc import NycStats, nyc_requests, nyc_trip_files
from microtransit.demand.response import (
    ResponseFit,
    default_response_fit,
    default_response_times,
    fit_truncated_lognormal,
    read_response_times,
)
from microtransit.demand.scaling import (
    DEFAULT_TOLERANCE_S,
    scale_ridership,
    trip_windows,
    windows_overlap,
)
from microtransit.demand.synthetic import (
    BASE_DAY,
    CALIBRATIONS,
    FIRST_DAY,
    Calibration,
    calibration_for,
    phase2_days,
    synthetic_history,
)

__all__ = [
    "BASE_DAY",
    "CALIBRATIONS",
    "DEFAULT_TOLERANCE_S",
    "FIRST_DAY",
    "Calibration",
    "Demand",
    "FloatArray",
    "IntArray",
    "NycStats",
    "Request",
    "ResponseFit",
    "calibration_for",
    "default_response_fit",
    "default_response_times",
    "fit_truncated_lognormal",
    "load_demand",
    "nyc_requests",
    "nyc_trip_files",
    "phase2_days",
    "read_history",
    "read_requests",
    "read_response_times",
    "scale_ridership",
    "synthetic_history",
    "trip_windows",
    "validate_frame",
    "windows_overlap",
    "write_requests",
    "write_table",
]
