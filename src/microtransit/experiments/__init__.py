"""Experiments: scenario grids, executors and a resumable result store.

>>> from microtransit.experiments import paper_grid, run_sweep, ProcessExecutor
>>> result = run_sweep(paper_grid(seeds=10), "sweeps/paper", executor=ProcessExecutor(2))
"""

from microtransit.experiments.executors import (
    EXECUTORS,
    DaskExecutor,
    Executor,
    ProcessExecutor,
    SerialExecutor,
    make_executor,
)
from microtransit.experiments.grids import (
    PAPER_FLEETS,
    RIDERSHIP_LEVELS,
    expand_seeds,
    grid_from_dict,
    grid_from_toml,
    is_stochastic,
    paper_grid,
)
from microtransit.experiments.store import (
    Outcome,
    ResultStore,
    RunFunction,
    comparable,
    run_key,
    scenario_hash,
)
from microtransit.experiments.sweep import (
    SweepProgress,
    SweepResult,
    run_sweep,
    simulate,
    simulator,
)

__all__ = [
    "EXECUTORS",
    "PAPER_FLEETS",
    "RIDERSHIP_LEVELS",
    "DaskExecutor",
    "Executor",
    "Outcome",
    "ProcessExecutor",
    "ResultStore",
    "RunFunction",
    "SerialExecutor",
    "SweepProgress",
    "SweepResult",
    "comparable",
    "expand_seeds",
    "grid_from_dict",
    "grid_from_toml",
    "is_stochastic",
    "make_executor",
    "paper_grid",
    "run_key",
    "run_sweep",
    "scenario_hash",
    "simulate",
    "simulator",
]
