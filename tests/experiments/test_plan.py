"""Fleet planning: the search against brute force, the seeds rule, caching, the plan directory
and the command line."""

from __future__ import annotations

import functools
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from microtransit.base.outputs import MARKER, read_marker
from microtransit.config import Scenario
from microtransit.demand.model import Demand
from microtransit.errors import InputError
from microtransit.experiments.fleet_sizing import (
    FleetSearch,
    Target,
    check_plan_dir,
    plan_fleets,
    read_plan_cache,
    write_plan,
)
from microtransit.sim import simulate
from microtransit.zone import grid_zone

# --- the search on step functions --------------------------------------------------------------


@pytest.mark.parametrize("max_fleet", [1, 2, 7, 12])
def test_search_finds_every_threshold_from_every_start(max_fleet: int) -> None:
    for threshold in range(1, max_fleet + 3):  # beyond max_fleet: never met
        for start in range(1, max_fleet + 2):
            s = FleetSearch(start, max_fleet)
            while (f := s.next()) is not None:
                assert f not in s.probes  # never the same fleet twice
                s.record(f, f >= threshold)
            expect = threshold if threshold <= max_fleet else None
            assert s.answer == expect, (threshold, start)
            if expect is None:
                assert max_fleet in s.probes  # "not met up to max_fleet" was simulated
            elif expect > 1:
                assert expect - 1 in s.probes  # the fleet one smaller was seen to miss
            # galloping then bisecting: logarithmic in the distance to the answer
            assert len(s.probes) <= 2 * math.ceil(math.log2(max_fleet + 1)) + 2


def test_search_refuses_a_fleet_outside_its_bracket() -> None:
    s = FleetSearch(4, 10)
    s.record(4, True)
    with pytest.raises(ValueError, match="outside"):
        s.record(6, True)


# --- plan_fleets on a synthetic KPI --------------------------------------------------------------


class FakeRuns:
    """p95 wait = 60 / fleet minutes, plus 2 minutes per seed at SFL I (the only random level);
    counts its calls."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, int, int]] = []

    def __call__(self, sc: Scenario) -> dict[str, Any]:
        self.calls.append((sc.sfl, sc.fleet, sc.seed))
        wait = 60.0 / sc.fleet + (2.0 * sc.seed if sc.sfl == "I" else 0.0)
        return {"requests": 10, "users": 12, "wait_p95_s": wait * 60, "wait_mean_s": wait * 30,
                "wait_max_s": wait * 90, "travel_p95_s": 0.0, "travel_mean_s": 0.0, "wall_s": 0.0}


def test_every_seed_vs_mean_over_seeds_and_the_runs_needed() -> None:
    runs = FakeRuns()
    # SFL I seeds 0, 1, 2 add 0, 2, 4 min: every seed <= 15 needs 60/f <= 11 -> f = 6;
    # the mean (+2) needs 60/f <= 13 -> f = 5; SFL II-IV need 60/f <= 15 -> f = 4
    every = plan_fleets("belvedere", target=Target("wait_p95", 15.0, "every"), seeds=3,
                        run=runs, start=4)
    assert [p.fleet for p in every.sfls] == [6, 4, 4, 4]
    mean = plan_fleets("belvedere", target=Target("wait_p95", 15.0, "mean"), seeds=3,
                       run=FakeRuns(), start=4)
    assert [p.fleet for p in mean.sfls] == [5, 4, 4, 4]
    i = every.sfls[0]
    assert i.found is not None
    assert i.found.values_s == (600.0, 720.0, 840.0)
    assert i.found.value_s == 840.0  # the worst seed
    assert i.below is not None
    assert i.below.fleet == 5
    assert not i.below.meets
    # SFL I: 3 seeds per fleet; II-IV one run each (deterministic), started at I's answer
    assert all(seed == 0 for sfl, _, seed in runs.calls if sfl != "I")
    assert i.runs == 3 * len(i.evaluations)
    assert len(runs.calls) == len(set(runs.calls)) == every.simulated
    # cost per user at the fleet found: $35/h x 13 h x 6 shuttles / 12 users
    assert i.cost_per_user(35) == 227.5
    table = every.table()
    assert list(table["fleet"]) == [6, 4, 4, 4]
    assert list(table["fleet_below"]) == [5, 3, 3, 3]
    assert (table["wait_p95_below_min"] > 15).all()
    assert (table["wait_p95_min"] <= 15).all()


def test_a_fleet_that_rejects_riders_misses_the_target() -> None:
    # FakeRuns meets p95 <= 15 min from 4 shuttles at SFL II; with requests rejected below 6
    # (a shift ending too early for them, a promise not given) the plan finds 6, and the
    # rejections are kept with the runs
    class Rejecting(FakeRuns):
        def __call__(self, sc: Scenario) -> dict[str, Any]:
            return {**super().__call__(sc), "requests_rejected": 2 if sc.fleet < 6 else 0}

    plan = plan_fleets("belvedere", target=Target("wait_p95", 15.0), seeds=1,
                       run=Rejecting(), sfls=["II"], start=4)
    (ii,) = plan.sfls
    assert ii.fleet == 6
    assert ii.below is not None
    assert ii.below.fleet == 5
    assert not ii.below.meets
    assert ii.below.value_s <= 15 * 60  # its waits alone would meet it


def test_not_met_up_to_max_fleet_and_fleet_one() -> None:
    plan = plan_fleets("belvedere", target=Target("wait_p95", 5.0), seeds=2, run=FakeRuns(),
                       sfls=["II", "I"], max_fleet=8)
    ii, i = plan.sfls
    assert ii.fleet is None
    assert ii.at(8) is not None
    assert not ii.at(8).meets
    assert math.isnan(ii.cost_per_user(35))
    assert i.fleet is None
    # SFL I needs 60/f + 4 <= 10 (f = 10 > 8): none; SFL III then starts again at `start`
    runs = FakeRuns()
    plan = plan_fleets("belvedere", target=Target("wait_p95", 10.0), seeds=3, run=runs,
                       sfls=["I", "III"], max_fleet=8, start=3)
    assert [p.fleet for p in plan.sfls] == [None, 6]
    assert next(f for sfl, f, _ in runs.calls if sfl == "III") == 3
    easy = plan_fleets("belvedere", target=Target("wait_p95", 90.0), seeds=1, run=FakeRuns(),
                       sfls=["III"], start=3)
    assert easy.sfls[0].fleet == 1
    assert easy.sfls[0].below is None
    assert list(easy.table()["fleet_below"].isna()) == [True]


def test_cache_reuses_every_run() -> None:
    first_runs = FakeRuns()
    first = plan_fleets("belvedere", seeds=2, run=first_runs)
    again_runs = FakeRuns()
    again = plan_fleets("belvedere", seeds=2, run=again_runs, cache=first.runs)
    assert again_runs.calls == []
    assert (again.simulated, again.reused) == (0, first.simulated)
    assert again.table().equals(first.table())
    # another target over the same runs simulates only fleets not run before
    other = FakeRuns()
    tighter = plan_fleets("belvedere", seeds=2, run=other, cache=first.runs,
                          target=Target("wait_p95", 10.0))
    assert other.calls
    assert not set(other.calls) & set(first_runs.calls)
    assert tighter.reused > 0
    assert [p.fleet for p in tighter.sfls] == [8, 6, 6, 6]  # 60/f + 2 <= 10, 60/f <= 10


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"sfls": ["V"]}, "sfl"), ({"sfls": ["I", "I"]}, "sfl"), ({"seeds": 0}, "seeds"),
    ({"max_fleet": 0}, "max_fleet"), ({"start": 0}, "start"),
    ({"seeds": 1001}, "seeds"), ({"max_fleet": 10_001}, "max_fleet"),
    ({"requests": "day.csv", "ridership": 2}, "ridership"),  # was silently 1
])
def test_bad_arguments(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(InputError) as exc:
        plan_fleets("belvedere", run=FakeRuns(), **kwargs)
    assert exc.value.field == field


@pytest.mark.parametrize(("args", "match"), [
    (("wait_p50", 15.0), "metric must be one of"), (("wait_p95", -1.0), "positive"),
    (("wait_p95", float("nan")), "positive"), (("wait_p95", 15.0, "most"), "over must be"),
])
def test_bad_targets(args: tuple[Any, ...], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Target(*args)


# --- the real simulator on a tiny grid, against brute force --------------------------------------

ZONE = grid_zone(4, 4, idle_stops=(0, 15))
BASE = Scenario(zone="grid", service_end_s=7.5 * 3600)


def _demand() -> Demand:
    rng = np.random.default_rng(3)
    pairs = [rng.choice(16, 2, replace=False) for _ in range(16)]
    n = len(pairs)
    return Demand(zone="grid", request_id=tuple(f"r{k}" for k in range(n)),
                  user_id=tuple(f"u{k}" for k in range(n)), passengers=np.ones(n, dtype=int),
                  pickup=np.array([int(p) for p, _ in pairs]),
                  dropoff=np.array([int(d) for _, d in pairs]),
                  t_request=6 * 3600 + 60.0 * np.arange(n), kind=("",) * n)


DEMAND = _demand()


@functools.cache  # the brute force and the planner share runs: one simulation per scenario
def grid_run(sc: Scenario) -> dict[str, Any]:
    return dict(simulate(ZONE, DEMAND, sc).summary)


@pytest.mark.parametrize("over", ["every", "mean"])
def test_planner_matches_brute_force_on_a_tiny_day(over: str) -> None:
    target, seeds, max_fleet = Target("wait_p95", 8.0, over), 2, 6  # type: ignore[arg-type]
    plan = plan_fleets("grid", base=BASE, target=target, seeds=seeds, sfls=["I", "III"],
                       max_fleet=max_fleet, run=grid_run)
    for p in plan.sfls:
        n_seeds = seeds if p.sfl == "I" else 1
        meets = {f: target.meets(target.aggregate(
            [grid_run(BASE.replace(sfl=p.sfl, fleet=f, seed=k))["wait_p95_s"]
             for k in range(n_seeds)])) for f in range(1, max_fleet + 1)}
        smallest = min(f for f, ok in meets.items() if ok)
        assert p.fleet == smallest, (p.sfl, meets)
        assert smallest > 1
        assert not meets[smallest - 1]
        assert p.below is not None
        assert p.below.fleet == smallest - 1
        assert not p.below.meets
        assert p.found is not None
        assert p.found.meets
        assert p.runs < n_seeds * max_fleet  # fewer runs than the brute force
        # the plan's numbers are the simulator's: same scenario + seed, same result
        assert p.found.values_s == tuple(
            grid_run(BASE.replace(sfl=p.sfl, fleet=smallest, seed=k))["wait_p95_s"]
            for k in range(n_seeds))


# --- the plan directory ------------------------------------------------------------------------


def test_plan_directory_is_written_whole_and_replaced_only_with_force(tmp_path: Path) -> None:
    plan = plan_fleets("belvedere", seeds=2, run=FakeRuns())
    out = tmp_path / "p"
    write_plan(plan, out)
    assert {p.name for p in out.iterdir()} == {
        MARKER, "plan.csv", "evaluations.csv", "plan.json", "plan.html", "runs.json"}
    assert read_marker(out)["kind"] == "plan"  # type: ignore[index]
    csv = pd.read_csv(out / "plan.csv")
    assert list(csv["sfl"]) == ["I", "II", "III", "IV"]
    assert list(csv["fleet"]) == [5, 4, 4, 4]
    data = json.loads((out / "plan.json").read_text())
    assert data["target"] == {"metric": "wait_p95", "minutes": 15.0, "over": "every",
                              "field": "wait_p95_s"}
    assert data["plans"][0]["cost_per_user"]["35"] == plan.sfls[0].cost_per_user(35)
    page = (out / "plan.html").read_text()
    assert "data:image/png;base64," in page
    assert "http" not in page  # self-contained: no CDN, no links out
    assert read_plan_cache(out) == plan.runs
    with pytest.raises(InputError, match="--force"):
        check_plan_dir(out)
    write_plan(plan, out, force=True)  # an earlier plan is replaced with force
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporaries left
    other = tmp_path / "other"
    other.mkdir()
    (other / "keep.txt").write_text("x")
    with pytest.raises(InputError, match="did not write"):
        check_plan_dir(other, force=True)
    with pytest.raises(InputError):
        write_plan(plan, other, force=True)
    assert [p.name for p in other.iterdir()] == ["keep.txt"]
    assert read_plan_cache(other) == {}


# --- the command line --------------------------------------------------------------------------


def cli(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        *args: str) -> tuple[int, str, str]:
    """Run ``microtransit plan ARGS`` through the console entry point, in this process."""
    from microtransit.cli import main

    monkeypatch.setattr(sys, "argv", ["microtransit", "plan", *args])
    with pytest.raises(SystemExit) as exc:
        main()
    out = capsys.readouterr()
    return int(exc.value.code or 0), out.out, out.err


@pytest.mark.parametrize(("args", "message"), [
    (["--target-min", "-5"], "--target-min"),
    (["--metric", "wait_p50"], "metric must be one of"),
    (["--sfl", "I,V"], "--sfl"),
    (["--seeds", "0"], "--seeds"),
    (["--requests", "day.csv", "--ridership", "2"], "--ridership cannot be given"),
    (["--hourly", "35,x"], "--hourly"),
])
def test_bad_options_exit_2_with_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str], args: list[str],
                                          message: str) -> None:
    out = tmp_path / "plan"
    code, _, err = cli(monkeypatch, capsys, *args, "--out", str(out))
    assert code == 2, err
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_refuses_an_existing_directory_that_is_not_a_plan(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "results"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    code, _, err = cli(monkeypatch, capsys, "--out", str(out))
    assert code == 2
    assert "did not write" in err
    assert [p.name for p in out.iterdir()] == ["notes.txt"]


def test_plan_cli_on_belvedere(tmp_path: Path, data_dir: Path, monkeypatch: pytest.MonkeyPatch,
                               capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "plan"
    args = ["--zone", "belvedere", "--sfl", "IV", "--start", "2", "--executor", "serial",
            "--out", str(out), "--data", str(data_dir)]
    code, stdout, err = cli(monkeypatch, capsys, *args)
    assert code == 0, err
    assert "Fleet plan" in stdout
    csv = pd.read_csv(out / "plan.csv")
    row = csv.iloc[0]
    assert row["sfl"] == "IV"
    assert bool(row["met"])
    assert row["wait_p95_min"] <= 15
    if row["fleet"] > 1:  # the fleet one smaller was simulated and misses
        assert row["fleet_below"] == row["fleet"] - 1
        assert row["wait_p95_below_min"] > 15
    assert row["users"] == 43  # the base day
    assert row["cost_per_user_35"] == round(35 * 13 * row["fleet"] / 43, 2)
    first = json.loads((out / "plan.json").read_text())
    # a rerun into the same directory needs --force, then simulates nothing: same plan
    code, _, err = cli(monkeypatch, capsys, *args)
    assert code == 2
    assert "--force" in err
    code, _, err = cli(monkeypatch, capsys, *args, "--force")
    assert code == 0, err
    again = json.loads((out / "plan.json").read_text())
    assert again["timing"]["simulated"] == 0
    assert again["timing"]["reused"] == first["timing"]["simulated"]
    assert again["plans"] == first["plans"]
