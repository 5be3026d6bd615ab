"""Simulation: run a day (in memory or into a run directory) and audit it.

The audit itself is :mod:`microtransit.audit`; its entry points are re-exported here.

The epoch engine itself (``Engine``, ``simulate_day``) is importable from
:mod:`microtransit.sim.engine`.
"""

from microtransit.audit import assert_valid_run, audit_run
from microtransit.audit.run_dir import audit_run_dir
from microtransit.sim.run import RunResult, make_dispatcher, run_scenario, simulate, write_run

__all__ = [
    "RunResult",
    "assert_valid_run",
    "audit_run",
    "audit_run_dir",
    "make_dispatcher",
    "run_scenario",
    "simulate",
    "write_run",
]
