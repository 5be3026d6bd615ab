"""A small service on a 4x4 grid zone, in process (FastAPI's TestClient), with its store
in the test's temporary directory."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from microtransit.config import Scenario
from microtransit.service import Service, Store, create_app, sqlite_url
from microtransit.zone import grid_zone
from microtransit.zone.model import Zone

T0 = 6 * 3600.0


@pytest.fixture(scope="session")
def grid() -> Zone:
    return grid_zone(4, 4, idle_stops=(0, 15))


def grid_scenario(**kw: object) -> Scenario:
    base: dict[str, object] = {"zone": "grid", "fleet": 3, "sfl": "II", "seed": 3}
    base.update(kw)
    return Scenario(**base)  # type: ignore[arg-type]


def day_rows(seed: int, n: int, stops: int = 16) -> list[tuple[int, int, float, int]]:
    """``n`` requests ``(pickup, dropoff, t_request, passengers)`` in time order."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        p, d = rng.choice(stops, size=2, replace=False)
        rows.append((int(p), int(d), T0 + float(rng.uniform(0, 1800)), int(rng.integers(1, 3))))
    rows.sort(key=lambda r: r[2])
    return rows


@pytest.fixture(scope="session")
def postgres(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Callable[[], str]]:
    """``postgres()``: the URL of a new, empty database on a PostgreSQL server this test
    session starts itself (``pgserver``: a private data directory, a Unix socket only, no
    TCP port), stopped and deleted at the end; skipped, with the reason, where it cannot
    start."""
    with warnings.catch_warnings():  # pgserver asks platformdirs for a runtime directory
        warnings.filterwarnings("ignore", message="XDG_RUNTIME_DIR")
        try:
            import pgserver
        except ImportError as exc:
            pytest.skip(f"PostgreSQL not available: pgserver is not installed ({exc})")
        try:
            server = pgserver.get_server(tmp_path_factory.mktemp("pg"), cleanup_mode="delete")
        except Exception as exc:
            pytest.skip(f"PostgreSQL did not start: {exc}")
    made = 0

    def new_database() -> str:
        nonlocal made
        made += 1
        name = f"service{made}"
        server.psql(f"CREATE DATABASE {name};")
        return str(server.get_uri(name))

    yield new_database
    server.cleanup()


@pytest.fixture(params=["sqlite", "postgresql"])
def store_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """A new store: SQLite in the test's directory, or a PostgreSQL database."""
    if request.param == "sqlite":
        return sqlite_url(tmp_path / "svc")
    return str(request.getfixturevalue("postgres")())


@pytest.fixture
def open_service(tmp_path: Path, grid: Zone) -> Iterator[Callable[..., TestClient]]:
    """``open_service(scenario=None, db=None)``: a TestClient on a (re)opened service."""
    clients: list[TestClient] = []

    def make(scenario: Scenario | None = None, db: str | None = None,
             **kw: object) -> TestClient:
        store = Store(db or sqlite_url(tmp_path / "svc"))
        svc = Service(grid, scenario or grid_scenario(), store, **kw)  # type: ignore[arg-type]
        client = TestClient(create_app(svc))
        client.__enter__()
        clients.append(client)
        return client

    yield make
    for c in clients:
        c.__exit__(None, None, None)
        c.app.state.service.store.close()


#: summary keys that differ between a replay and ``run`` by nature: timings and provenance
NOT_COMPARED = {"wall_s", "dispatch_s_mean", "dispatch_s_p95", "dispatch_s_max", "replay",
                "scenario"}


def assert_replay_equals_run(run: Any, got: Any, *, responses: bool = False) -> None:
    """The replayed day equals ``run``'s: trips, legs, epochs (but their solve times),
    the summary (but :data:`NOT_COMPARED`), with ``responses`` the drawn response delays
    too; and its audit passed."""
    import pandas as pd

    pd.testing.assert_frame_equal(run.trips, got.trips)
    pd.testing.assert_frame_equal(run.legs, got.legs)
    pd.testing.assert_frame_equal(run.epochs.drop(columns=["solve_s"]),
                                  got.epochs.drop(columns=["solve_s"]))
    if responses:
        pd.testing.assert_frame_equal(run.responses, got.responses)
    summary = {k: v for k, v in run.summary.items() if k not in NOT_COMPARED}
    assert summary == {k: v for k, v in got.summary.items()
                       if k not in NOT_COMPARED}
    assert got.summary["audit"] == "passed"
