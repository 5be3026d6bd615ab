"""Demand: requests, synthetic histories, ridership scaling, driver response times.

The parts of the methods (calibrations, trip windows, the response-time fit, frame
validation) stay importable from their modules.
"""

from microtransit.demand.io import read_history, read_requests, write_requests
from microtransit.demand.load import load_demand
from microtransit.demand.model import Demand, Request
from microtransit.demand.nyc import nyc_requests, nyc_trip_files
from microtransit.demand.response import default_response_times, read_response_times
from microtransit.demand.scaling import scale_ridership
from microtransit.demand.synthetic import BASE_DAY, synthetic_history

__all__ = [
    "BASE_DAY",
    "Demand",
    "Request",
    "default_response_times",
    "load_demand",
    "nyc_requests",
    "nyc_trip_files",
    "read_history",
    "read_requests",
    "read_response_times",
    "scale_ridership",
    "synthetic_history",
    "write_requests",
]
