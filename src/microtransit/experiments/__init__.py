"""Experiments: scenario grids, executors, a resumable result store and fleet planning.

>>> from microtransit.experiments import paper_grid, run_sweep, ProcessExecutor
>>> result = run_sweep(paper_grid(seeds=10), "sweeps/paper", executor=ProcessExecutor(2))

The paper's fleet sizes and ridership levels are in :mod:`microtransit.paper`; helpers
beyond these names (run keys, scenario hashes, the default run function) stay importable
from their modules.
"""

from microtransit.experiments.executors import (
    DaskExecutor,
    Executor,
    ProcessExecutor,
    SerialExecutor,
    make_executor,
)
from microtransit.experiments.fleet_sizing import Plan, Target, plan_fleets
from microtransit.experiments.grids import (
    expand_seeds,
    grid_from_dict,
    grid_from_toml,
    paper_grid,
)
from microtransit.experiments.store import Outcome, ResultStore, RunFunction
from microtransit.experiments.sweep import SweepProgress, SweepResult, run_sweep

__all__ = [
    "DaskExecutor",
    "Executor",
    "Outcome",
    "Plan",
    "ProcessExecutor",
    "ResultStore",
    "RunFunction",
    "SerialExecutor",
    "SweepProgress",
    "SweepResult",
    "Target",
    "expand_seeds",
    "grid_from_dict",
    "grid_from_toml",
    "make_executor",
    "paper_grid",
    "plan_fleets",
    "run_sweep",
]
