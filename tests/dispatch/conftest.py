from __future__ import annotations

import pytest

from microtransit.config import DispatchParams
from microtransit.dispatch import HighsSolver
from microtransit.dispatch.ortools_backend import OrToolsSolver

from .helpers import grid_times

#: the LP/MIP backends the ``factory`` fixture runs a test on (OR-Tools skipped if absent)
BACKENDS = ["highs", "ortools", "ortools-cbc"]


@pytest.fixture(scope="session")
def times3():
    return grid_times(3, 3)


@pytest.fixture(scope="session")
def params():
    return DispatchParams()


@pytest.fixture(params=BACKENDS)
def factory(request):
    name = request.param
    if name == "highs":
        return HighsSolver
    pytest.importorskip("ortools.linear_solver.pywraplp")
    if name == "ortools-cbc":
        return lambda: OrToolsSolver(mip_solver="CBC")
    return OrToolsSolver
