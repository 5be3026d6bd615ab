"""The Dispatcher protocol from outside: the docs' example dispatcher (docs/examples/
nearest_vehicle.py, docs/dispatch.md "Writing your own dispatcher") runs whole days.

``grid_zone(3, 3)``: stops ``r * 3 + c``, 40 s per block; epochs of 30 s from 06:00,
decisions effective one epoch later (the paper's latency).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from microtransit.config import DispatchParams, EngineParams, Scenario
from microtransit.demand.model import Demand
from microtransit.dispatch import ColumnGenerationDispatcher, InsertionDispatcher, VehicleState
from microtransit.sim import simulate
from microtransit.zone import grid_zone

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "nearest_vehicle.py"
T0 = 6 * 3600.0


def load_example():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("nearest_vehicle", EXAMPLE)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.NearestVehicle


def demand(rows: list[tuple[int, int, float, int]]) -> Demand:
    """Requests from ``(pickup, dropoff, t_request, passengers)``, ids r0, r1, ..."""
    return Demand(
        zone="grid", request_id=tuple(f"r{k}" for k in range(len(rows))),
        user_id=tuple(f"u{k}" for k in range(len(rows))),
        passengers=np.array([r[3] for r in rows]), pickup=np.array([r[0] for r in rows]),
        dropoff=np.array([r[1] for r in rows]),
        t_request=np.array([r[2] for r in rows], dtype=float), kind=("",) * len(rows))


def test_example_is_under_50_lines_and_shown_in_the_docs():
    code = EXAMPLE.read_text()
    assert len(code.splitlines()) < 50
    page = (EXAMPLE.parents[1] / "dispatch.md").read_text()
    section = page.split("## Writing your own dispatcher", 1)[1].split("\n## ", 1)[0]
    assert f"```python\n{code}```" in section


@pytest.mark.parametrize(("order", "tie_to"), [("least-used", 1), ("index", 0)])
def test_nearest_vehicle_by_hand(order, tie_to, check_sound):
    # Shuttles start at the idle stops: vehicle 0 at stop 0, vehicle 1 at stop 8.
    # r0 (1 -> 3, 06:10): 1 block from vehicle 0, 3 from vehicle 1: vehicle 0 takes it,
    # picks up at 06:11:00 + 40 s, drops off 30 s + 2 blocks later, then goes back to 0.
    # r1 (4 -> 5, 07:00): 2 blocks from both, a tie: by default the least-used vehicle
    # (1, which has not moved) comes first; by index, vehicle 0.
    Nearest = load_example()
    zone = grid_zone(3, 3, idle_stops=(0, 8))
    sc = Scenario(zone="grid", fleet=2, sfl="II", seed=0,
                  engine=EngineParams(vehicle_order=order))
    day = demand([(1, 3, T0 + 600, 1), (4, 5, T0 + 3600, 2)])
    res = simulate(zone, day, sc, dispatcher=Nearest())
    r0, r1 = res.trips.iloc[0], res.trips.iloc[1]
    assert (r0.vehicle_id, r0.t_pickup, r0.t_dropoff) == (0, T0 + 700, T0 + 810)
    assert (r1.vehicle_id, r1.t_pickup) == (tie_to, T0 + 3660 + 80)
    check_sound(zone, day, res)


@pytest.mark.parametrize("sfl", ["I", "II", "III", "IV"])
def test_nearest_vehicle_serves_a_busy_day(sfl, check_sound):
    # 40 requests in an hour for 3 shuttles of capacity 4 on a 4 x 4 grid: plans queue
    # up several requests; SFL III re-routes SAVs mid-leg (origin_times), SFL I delays
    # human drivers. The audit (every request served once, capacity, ride limits, paths,
    # timelines) must pass, and fail the same tables with a rider lost or a ride
    # stretched past its limit.
    rng = np.random.default_rng(5)
    rows = []
    for _ in range(40):
        p, d = rng.choice(16, size=2, replace=False)
        rows.append((int(p), int(d), float(T0 + rng.uniform(0, 3600)), int(rng.integers(1, 5))))
    zone = grid_zone(4, 4, idle_stops=(0, 15))
    sc = Scenario(zone="grid", fleet=3, sfl=sfl, seed=1)
    delays = np.array([20.0, 45.0]) if sfl == "I" else None
    day = demand(rows)
    res = simulate(zone, day, sc, dispatcher=load_example()(), response_times=delays)
    check_sound(zone, day, res, response_times=delays)
    assert len(res.trips) == 40
    assert np.isfinite(res.trips.t_dropoff).all()
    assert set(res.trips.vehicle_id) == {0, 1, 2}


def test_engine_prepares_once_per_day():
    Nearest = load_example()

    days = []

    class Counting(Nearest):  # type: ignore[misc, valid-type]
        def prepare(self, day):  # type: ignore[no-untyped-def]
            days.append(day)
            super().prepare(day)

    zone = grid_zone(3, 3, idle_stops=(0,))
    d = Counting()
    sc = Scenario(zone="grid", fleet=1, sfl="II", seed=0)
    rows = [(1, 3, T0 + 600, 1), (4, 5, T0 + 900, 1), (2, 6, T0 + 1500, 1)]
    simulate(zone, demand(rows), sc, dispatcher=d)
    simulate(zone, demand(rows[:1]), sc, dispatcher=d)  # a second day: prepared again
    assert [len(day.requests) for day in days] == [3, 1]
    assert all(day.params is sc.dispatch for day in days)


@pytest.mark.parametrize("make", [ColumnGenerationDispatcher, InsertionDispatcher])
def test_dispatch_before_prepare_is_an_error(make):
    with pytest.raises(RuntimeError, match="before prepare"):
        make(DispatchParams()).dispatch(t_epoch=0.0, vehicles=[VehicleState(0, 0, 30.0)],
                                        pending=[])
