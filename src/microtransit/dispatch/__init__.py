"""Dispatch: RTDARS column generation (HiGHS), the insertion baseline, and the protocol a
dispatcher of one's own implements (docs/dispatch.md, "Writing your own dispatcher").

The master problem, pricing and route evaluation are internals of
:mod:`microtransit.dispatch.master`, :mod:`~microtransit.dispatch.pricing` and
:mod:`~microtransit.dispatch.routes`; the LP/MIP backend interface (``LPSolver``) is public
so that another solver can be plugged in.
"""

from microtransit.dispatch.cg import ColumnGenerationDispatcher
from microtransit.dispatch.insertion import InsertionDispatcher
from microtransit.dispatch.master import HighsSolver, LPOutcome, LPSolver, MIPOutcome
from microtransit.dispatch.ortools_backend import SOLVERS, solver_factory
from microtransit.dispatch.registry import make_dispatcher, register_dispatcher
from microtransit.dispatch.types import (
    DayContext,
    Dispatcher,
    DispatchResult,
    DispatchStats,
    RequestTable,
    VehicleState,
    Visit,
)

__all__ = [
    "SOLVERS",
    "ColumnGenerationDispatcher",
    "DayContext",
    "DispatchResult",
    "DispatchStats",
    "Dispatcher",
    "HighsSolver",
    "InsertionDispatcher",
    "LPOutcome",
    "LPSolver",
    "MIPOutcome",
    "RequestTable",
    "VehicleState",
    "Visit",
    "make_dispatcher",
    "register_dispatcher",
    "solver_factory",
]
