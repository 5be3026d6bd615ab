"""microtransit: simulate and optimize on-demand shuttle fleets (microtransit).

Implements the Integrated Real-Time Dispatch and Control (IRDC) framework: RTDARS
column-generation dispatch, its autonomous variant RTDARS-SAV, human driver response
delays and MPC rebalancing of idle shuttles to designated idle stops.

The front door (README, "Python")::

    import microtransit as mt

    zone = mt.load_zone("belvedere")
    demand = mt.load_demand(zone, ridership=1)
    result = mt.simulate(zone, demand, mt.Scenario(zone="belvedere", fleet=4, sfl="III"))

Every name in ``__all__`` is loaded on first use (PEP 562), so ``import microtransit``
stays fast and pulls in neither the solvers nor matplotlib. The subpackages (``zone``,
``demand``, ``dispatch``, ``control``, ``sim``, ``audit``, ``metrics``, ``experiments``,
``report``) hold the rest; the paper's published numbers are in :mod:`microtransit.paper`.
"""

from __future__ import annotations

import importlib
import logging
from typing import TYPE_CHECKING, Any

from microtransit._version import VERSION
from microtransit.errors import InputError, MicrotransitError

__version__ = VERSION

logging.getLogger("microtransit").addHandler(logging.NullHandler())

# name -> the module that defines it (imported on first access)
_LAZY: dict[str, str] = {
    "Scenario": "microtransit.config",
    "DispatchParams": "microtransit.config",
    "RebalanceParams": "microtransit.config",
    "DriverParams": "microtransit.config",
    "load_zone": "microtransit.zone.cache",
    "load_demand": "microtransit.demand.load",
    "read_requests": "microtransit.demand.io",
    "simulate": "microtransit.sim.run",
    "run_scenario": "microtransit.sim.run",
    "RunResult": "microtransit.sim.run",
    "run_sweep": "microtransit.experiments.sweep",
    "paper_grid": "microtransit.experiments.grids",
    "grid_from_toml": "microtransit.experiments.grids",
    "plan_fleets": "microtransit.experiments.fleet_sizing",
    "build_report": "microtransit.report.html",
}

__all__ = [
    "DispatchParams",
    "DriverParams",
    "InputError",
    "MicrotransitError",
    "RebalanceParams",
    "RunResult",
    "Scenario",
    "__version__",
    "build_report",
    "grid_from_toml",
    "load_demand",
    "load_zone",
    "paper_grid",
    "plan_fleets",
    "read_requests",
    "run_scenario",
    "run_sweep",
    "simulate",
]

if TYPE_CHECKING:
    from microtransit.config import DispatchParams, DriverParams, RebalanceParams, Scenario
    from microtransit.demand.io import read_requests
    from microtransit.demand.load import load_demand
    from microtransit.experiments.fleet_sizing import plan_fleets
    from microtransit.experiments.grids import grid_from_toml, paper_grid
    from microtransit.experiments.sweep import run_sweep
    from microtransit.report.html import build_report
    from microtransit.sim.run import RunResult, run_scenario, simulate
    from microtransit.zone.cache import load_zone


# the subpackages and modules users reach as ``mt.zone`` etc. (imported on first access)
_SUBMODULES = ("zone", "demand", "dispatch", "control", "sim", "audit", "metrics", "experiments",
               "report", "paper", "config", "errors", "base")


def __getattr__(name: str) -> Any:
    if name in _SUBMODULES:
        return importlib.import_module(f"microtransit.{name}")  # binds the attribute too
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'microtransit' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__) | set(_SUBMODULES))
