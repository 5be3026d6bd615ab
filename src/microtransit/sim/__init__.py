"""Simulation engine: epochs, vehicles, events and the audit of a run."""

from microtransit.sim.audit import assert_valid_run, audit_run
from microtransit.sim.engine import Engine, simulate_day
from microtransit.sim.run import RunResult, make_dispatcher, run_scenario, simulate, write_run

__all__ = [
    "Engine",
    "RunResult",
    "assert_valid_run",
    "audit_run",
    "make_dispatcher",
    "run_scenario",
    "simulate",
    "simulate_day",
    "write_run",
]
