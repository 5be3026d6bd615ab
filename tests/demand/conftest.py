"""Tiny zones and tables for the demand tests."""

from __future__ import annotations

import dataclasses

import pandas as pd
import pytest

from microtransit.base.paths import data_dir
from microtransit.errors import InputError
from microtransit.zone import Zone, grid_zone


def station_grid(name: str = "grid") -> Zone:
    """A 4 x 4 grid (40 s per block) with stops 5 and 10 as rail stations."""
    z = grid_zone(4, 4, idle_stops=(0, 15), name=name)
    kinds = list(z.stop_kind)
    kinds[5] = kinds[10] = "station"
    return dataclasses.replace(z, stop_kind=tuple(kinds))


@pytest.fixture(scope="session")
def grid() -> Zone:
    return station_grid()


@pytest.fixture(scope="session")
def line() -> Zone:
    """Three stops in a row: s0 - s1 - s2, 40 s apart."""
    return grid_zone(1, 3, idle_stops=(0,), name="line")


@pytest.fixture
def requests_frame() -> pd.DataFrame:
    return pd.DataFrame({
        "request_id": ["a", "b", "c"],
        "user_id": ["u1", "u2", "u1"],
        "passengers": [1, 2, 4],
        "pickup_stop": ["s0", "s5", "s3"],
        "dropoff_stop": ["s5", "s0", "s12"],
        "t_request": [25200.0, 25200.0, 40000.5],
        "day": ["2022-08-31"] * 3,
        "kind": ["station", "station", "direct"],
    })


@pytest.fixture(scope="session")
def shared_data():  # type: ignore[no-untyped-def]
    try:
        return data_dir()
    except InputError:
        pytest.skip("shared data not available")


def load_real_zone(name: str, path):  # type: ignore[no-untyped-def]
    try:
        from microtransit.zone import load_zone
    except ImportError:
        pytest.skip("microtransit.zone.load_zone not available")
    try:
        return load_zone(name, data_dir=path)
    except InputError as exc:
        pytest.skip(f"zone {name} cannot be built here: {exc}")
