"""``replay`` through the service equals ``run`` on the same day, row for row."""

from __future__ import annotations

import pandas as pd
import pytest

from microtransit.demand import read_requests
from microtransit.service.replay import replay
from microtransit.sim import simulate

from .conftest import assert_replay_equals_run, day_rows, grid_scenario


def write_day(path, rows) -> None:  # type: ignore[no-untyped-def]
    pd.DataFrame({
        "request_id": [f"q{k:03d}" for k in range(len(rows))],
        "user_id": [f"u{k % 7}" for k in range(len(rows))],
        "passengers": [r[3] for r in rows],
        "pickup_stop": [f"s{r[0]}" for r in rows],
        "dropoff_stop": [f"s{r[1]}" for r in rows],
        "t_request": [round(r[2], 1) for r in rows],
    }).to_csv(path, index=False)


def sparse_rows() -> list[tuple[int, int, float, int]]:
    """Requests far apart: the replay jumps the clock between them (nothing open)."""
    t0 = 6 * 3600.0
    return [(0, 5, t0 + 100.0, 1), (3, 12, t0 + 1900.0, 2), (15, 1, t0 + 1905.5, 1),
            (15, 0, t0 + 5000.0, 1)]


@pytest.mark.parametrize(("sfl", "preset", "sparse"), [
    ("II", "paper", False), ("I", "paper", False), ("III", "service", False),
    ("II", "paper", True), ("III", "service", True)])
def test_replay_equals_run(open_service, grid, tmp_path, sfl, preset, sparse) -> None:  # type: ignore[no-untyped-def]
    day = tmp_path / "day.csv"
    write_day(day, sparse_rows() if sparse else day_rows(5, 25))
    scenario = grid_scenario(sfl=sfl).with_overrides({"dispatch.preset": preset})
    client = open_service(scenario)
    out = replay(day, client, out_dir=tmp_path / "run", zone=grid)
    demand = read_requests(day, grid, capacity=scenario.dispatch.capacity,
                           service=scenario.service_window)
    run = simulate(grid, demand, scenario)
    got = out.result
    assert_replay_equals_run(run, got)
    assert (tmp_path / "run" / "trips.parquet").exists()
    # every visit was reported by the played vehicles: boarding and alighting per request
    assert out.events >= 2 * len(run.trips)
    svc = client.app.state.service
    reported = [e for evs in svc.vehicle_events for e in evs if "request" in e]
    assert len(reported) == 2 * len(run.trips)
    # what the checks and views read is kept as the events came: the same as a pass over
    # every vehicle's events (arrived / departed, and each request's reports in order)
    for vid, events in enumerate(svc.vehicle_events):
        by_request: dict[int, dict[str, float]] = {}
        at = None
        for e in events:
            if "request" in e:
                by_request.setdefault(e["request"], {})[e["type"]] = e["t"]
            elif e["type"] in ("arrived", "departed"):
                at = e["stop"] if e["type"] == "arrived" else None
        assert svc._reports[vid] == by_request
        assert svc._at_stop[vid] == at
    assert any(svc._reports)
