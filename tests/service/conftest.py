"""A small service on a 4x4 grid zone, in process (FastAPI's TestClient), with its store
in the test's temporary directory."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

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
        c.app.state.service.store.close()  # type: ignore[attr-defined]
