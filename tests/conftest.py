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


@pytest.fixture(autouse=True, scope="session")
def _output_key(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Sign the outputs tests write with a key of their own, not the user's
    (microtransit.outputs.key_path); subprocesses inherit it through the environment."""
    import os

    from microtransit.outputs import KEY_ENV

    os.environ.setdefault(KEY_ENV, str(tmp_path_factory.mktemp("key") / "output.key"))
