"""Shared fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

from microtransit.errors import InputError
from microtransit.paths import data_dir as resolve_data_dir


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The shared data directory; skips the test when it is not there."""
    try:
        return resolve_data_dir()
    except InputError as exc:
        pytest.skip(f"shared data not available: {exc}")
