from __future__ import annotations

import pytest

from microtransit.config import DispatchParams

from .helpers import grid_times


@pytest.fixture(scope="session")
def times3():
    return grid_times(3, 3)


@pytest.fixture(scope="session")
def params():
    return DispatchParams()
