"""Dispatch: route evaluation, RTDARS column generation (HiGHS), insertion baseline."""

from microtransit.dispatch.cg import ColumnGenerationDispatcher
from microtransit.dispatch.insertion import InsertionDispatcher
from microtransit.dispatch.master import (
    Column,
    HighsSolver,
    LPOutcome,
    LPSolver,
    MasterProblem,
    MIPOutcome,
    penalty,
)
from microtransit.dispatch.ortools_backend import SOLVERS, OrToolsSolver, solver_factory
from microtransit.dispatch.pricing import PricingOptions
from microtransit.dispatch.routes import RouteContext, RouteEval, evaluate_route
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
    "Column",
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
    "MasterProblem",
    "OrToolsSolver",
    "PricingOptions",
    "RequestTable",
    "RouteContext",
    "RouteEval",
    "VehicleState",
    "Visit",
    "evaluate_route",
    "penalty",
    "solver_factory",
]
