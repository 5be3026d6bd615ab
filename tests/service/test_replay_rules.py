"""Prebooked rides and no-shows through the API: ``replay`` equals ``run`` row for row."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from microtransit.demand import read_requests
from microtransit.errors import InputError
from microtransit.service.replay import replay
from microtransit.sim import simulate

from .conftest import day_rows, grid_scenario

SKIP = {"wall_s", "dispatch_s_mean", "dispatch_s_p95", "dispatch_s_max", "replay", "scenario"}


def write_rules_day(path, rows, *, prebook_every: int = 3, no_show_every: int = 4,
                    ) -> None:  # type: ignore[no-untyped-def]
    """``rows`` as a request file, every ``prebook_every``-th booked 20 to 40 min ahead and
    every ``no_show_every``-th rider not there (0: none)."""
    rng = np.random.default_rng(11)
    t_req = [round(r[2], 1) for r in rows]
    booked = [round(max(6 * 3600.0, t - float(rng.uniform(1200, 2400))), 1)
              if prebook_every and k % prebook_every == 1 else None
              for k, t in enumerate(t_req)]
    pd.DataFrame({
        "request_id": [f"q{k:03d}" for k in range(len(rows))],
        "user_id": [f"u{k % 7}" for k in range(len(rows))],
        "passengers": [r[3] for r in rows],
        "pickup_stop": [f"s{r[0]}" for r in rows],
        "dropoff_stop": [f"s{r[1]}" for r in rows],
        "t_request": t_req,
        "t_booked": booked,
        "no_show": [bool(no_show_every) and k % no_show_every == 2 for k in range(len(rows))],
    }).to_csv(path, index=False)


#: what column generation finds besides its plans: its heuristic pricing goes through the
#: requests by index, and the service numbers them as they are booked (a prebooked ride
#: early), run by request time, so the columns it generates, its iterations and the
#: objective of the master over them may differ (the plans, every trip and leg, do not
#: on these days; on another they could, at a tie)
CG_COUNTERS = ["columns", "lp_iterations", "cg_iterations", "objective"]
#: with re-assignment (the service preset) that order can also make an epoch hand a ride
#: to another vehicle for a while, which ``reassigned`` counts
BY_NUMBERING = [*CG_COUNTERS, "reassigned"]


def assert_same(run, got, *, counters: bool = True) -> None:  # type: ignore[no-untyped-def]
    pd.testing.assert_frame_equal(run.trips, got.trips)
    pd.testing.assert_frame_equal(run.legs, got.legs)
    drop = ["solve_s"] + ([] if counters else BY_NUMBERING)
    pd.testing.assert_frame_equal(run.epochs.drop(columns=drop), got.epochs.drop(columns=drop))
    assert {k: v for k, v in run.summary.items() if k not in SKIP} == \
        {k: v for k, v in got.summary.items() if k not in SKIP}
    assert got.summary["audit"] == "passed"


@pytest.mark.parametrize(("sfl", "preset"), [("II", "paper"), ("III", "service")])
def test_prebooked_and_no_shows_replay_equals_run(open_service, grid, tmp_path, sfl,
                                                  preset) -> None:  # type: ignore[no-untyped-def]
    day = tmp_path / "day.csv"
    write_rules_day(day, day_rows(6, 25))
    scenario = grid_scenario(sfl=sfl).with_overrides({"dispatch.preset": preset})
    client = open_service(scenario, lookahead="none")
    out = replay(day, client, out_dir=tmp_path / "run", zone=grid)
    demand = read_requests(day, grid, capacity=scenario.dispatch.capacity,
                           service=scenario.service_window)
    run = simulate(grid, demand, scenario)
    assert (run.trips["status"] == "no_show").sum() >= 4
    assert run.trips["t_booked"].notna().sum() >= 6
    # the decisions are the same; column generation's counters are not (CG_COUNTERS)
    assert_same(run, out.result, counters=False)
    svc = client.app.state.service
    reported = [e for evs in svc.vehicle_events for e in evs if e["type"] == "no_show"]
    assert len(reported) == (run.trips["status"] == "no_show").sum()


@pytest.mark.parametrize(("sfl", "preset"), [("II", "paper"), ("III", "service")])
def test_no_shows_replay_equals_run_exactly(open_service, grid, tmp_path, sfl, preset,
                                            ) -> None:  # type: ignore[no-untyped-def]
    """Without prebooked rides the service numbers requests as run does: every column of
    every epoch is the same, column generation's counters too."""
    day = tmp_path / "day.csv"
    write_rules_day(day, day_rows(6, 25), prebook_every=0)
    scenario = grid_scenario(sfl=sfl).with_overrides({"dispatch.preset": preset})
    out = replay(day, open_service(scenario, lookahead="none"), zone=grid)
    demand = read_requests(day, grid, capacity=scenario.dispatch.capacity,
                           service=scenario.service_window)
    run = simulate(grid, demand, scenario)
    assert (run.trips["status"] == "no_show").sum() >= 4
    assert_same(run, out.result)


def test_prebooked_replay_equals_run_one_epoch_ahead(open_service, grid, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Prebooked rides need no report: the default lookahead replays them too."""
    day = tmp_path / "day.csv"
    write_rules_day(day, day_rows(7, 20), no_show_every=0)
    scenario = grid_scenario(sfl="III").with_overrides({"dispatch.preset": "service"})
    out = replay(day, open_service(scenario), zone=grid)
    demand = read_requests(day, grid, capacity=scenario.dispatch.capacity,
                           service=scenario.service_window)
    assert_same(simulate(grid, demand, scenario), out.result, counters=False)


def test_no_shows_need_the_vehicle_model_behind_the_clock(open_service, grid, tmp_path,
                                                          ) -> None:  # type: ignore[no-untyped-def]
    day = tmp_path / "day.csv"
    write_rules_day(day, day_rows(6, 10))
    with pytest.raises(InputError, match="--lookahead none") as err:
        replay(day, open_service(grid_scenario()), zone=grid)
    assert err.value.field == "--url"
