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

from microtransit.base.paths import data_dir as resolve_data_dir
from microtransit.base.paths import is_shipped
from microtransit.errors import InputError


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
    (microtransit.base.outputs.key_path); subprocesses inherit it through the environment."""
    import os

    from microtransit.base.outputs import KEY_ENV

    os.environ.setdefault(KEY_ENV, str(tmp_path_factory.mktemp("key") / "output.key"))


def check_sound(zone, demand, run, *, response_times=None):  # type: ignore[no-untyped-def]
    """``run``'s tables pass the audit, and the same tables with one rider lost or one
    ride stretched past its limit do not: a check that can fail, where ``summary["audit"]
    == "passed"`` after ``simulate`` always holds (a violation raises first)."""
    import numpy as np

    from microtransit.sim import audit_run

    def judge(trips):  # type: ignore[no-untyped-def]
        return audit_run(zone, trips, run.legs, scenario=run.scenario, demand=demand,
                         responses=run.responses, response_times=response_times)

    assert judge(run.trips) == []
    assert len(run.trips) == len(demand)
    served = np.flatnonzero(np.isfinite(run.trips.t_dropoff.to_numpy()))
    assert len(served), "nothing served: nothing to audit"
    k = int(served[-1])
    rid = run.trips.request_id.iloc[k]
    lost = run.trips.drop(index=run.trips.index[k]).reset_index(drop=True)
    assert f"request {rid}: in the day's demand but not in trips" in judge(lost)
    p = run.scenario.dispatch
    direct = float(run.trips.direct_time_s.iloc[k])
    stretched = run.trips.copy()
    stretched.loc[stretched.index[k], "t_dropoff"] = (
        stretched.t_pickup.iloc[k] + max(p.ride_factor * direct, direct + p.ride_slack_s) + 1.0)
    assert any(v.startswith(f"request {rid}: on board ") and "above its ride limit" in v
               for v in judge(stretched))


@pytest.fixture(name="check_sound")
def check_sound_fixture():  # type: ignore[no-untyped-def]
    """:func:`check_sound`, for test packages that cannot import this module."""
    return check_sound
