"""Shared fixtures, and the ``data`` marker: tests that need the raw data.

The raw data (``../shared/data`` beside the checkout, or ``$MICROTRANSIT_DATA``) is not in
a clone: there the package falls back to its shipped inputs (docs/zones.md, "Shipped
inputs"), which every other test runs on. A test marked ``data`` needs the raw files
themselves (the taxi trips, the raw-vs-shipped comparisons) and is skipped, with that
reason, where only the shipped inputs are found.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import pytest

from microtransit.errors import InputError
from microtransit.paths import data_dir as resolve_data_dir
from microtransit.paths import is_shipped


@cache
def raw_data_missing() -> str | None:
    """Why the raw data cannot be used here, or None when it can."""
    try:
        path = resolve_data_dir()
    except InputError as exc:
        return f"raw data not available: {exc}"
    if is_shipped(path):
        return ("raw data not available: no ../shared/data beside the checkout and no "
                "$MICROTRANSIT_DATA (only the shipped inputs)")
    return None


def pytest_runtest_setup(item: pytest.Item) -> None:
    """Skip a ``data`` test, with the reason, where the raw data is absent."""
    if item.get_closest_marker("data") is not None:
        reason = raw_data_missing()
        if reason is not None:
            pytest.skip(reason)


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The data directory the package resolves: the raw data, else the shipped inputs."""
    try:
        return resolve_data_dir()
    except InputError as exc:
        pytest.skip(f"shared data not available: {exc}")


@pytest.fixture(scope="session")
def raw_data() -> Path:
    """The raw data directory (for tests marked ``data``); skips where it is absent."""
    reason = raw_data_missing()
    if reason is not None:
        pytest.skip(reason)
    return resolve_data_dir()


@pytest.fixture(autouse=True, scope="session")
def _output_key(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Sign the outputs tests write with a key of their own, not the user's
    (microtransit.outputs.key_path); subprocesses inherit it through the environment."""
    import os

    from microtransit.outputs import KEY_ENV

    os.environ.setdefault(KEY_ENV, str(tmp_path_factory.mktemp("key") / "output.key"))
