"""Per-epoch dispatch time on synthetic epochs sized like the Belvedere case, and a stress case.

Usage: ``python benchmarks/bench_dispatch.py [--epochs 200] [--stress-epochs 30] [--seed 0]``

Instances on ``grid_zone(12, 12)`` (40 s per block): 4-6 vehicles, some idle, others with
riders on board and assigned requests (planned by greedy insertion, so the plans are
realistic and feasible), and 1-6 pending requests (stress: 20) that arrived in the last
few minutes. Prints p50 / p95 / max of the dispatcher's wall time per epoch and the mean
objective, for column generation and for greedy insertion.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from microtransit.config import DispatchParams
from microtransit.dispatch import ColumnGenerationDispatcher, InsertionDispatcher
from microtransit.dispatch.types import DayContext, RequestTable, VehicleState, Visit
from microtransit.zone.assemble import grid_zone


def make_epoch(rng: np.random.Generator, times: np.ndarray, params: DispatchParams,
               n_pending: int):
    """One epoch: (vehicles, pending, requests, t_epoch)."""
    S = times.shape[0]
    t_epoch = 8 * 3600.0
    t_ready = t_epoch + params.epoch_s
    n_veh = int(rng.integers(4, 7))
    trips: list[tuple[int, int, int, float]] = []
    onboard_of: list[list[tuple[int, float]]] = []
    origin = rng.integers(0, S, size=n_veh)
    for k in range(n_veh):
        ob = []
        if rng.random() < 0.5:
            for _ in range(int(rng.integers(0, 3))):
                b = int(rng.integers(0, S - 1))
                b += b >= origin[k]
                trips.append((int(origin[k]), b, int(rng.integers(1, 3)), t_epoch - 600.0))
                ob.append((len(trips) - 1, t_ready - params.dwell_s))
        onboard_of.append(ob)
    n_assigned = int(rng.integers(0, n_veh + 1))
    first_assigned = len(trips)
    for _ in range(n_assigned + n_pending):
        a, b = rng.choice(S, size=2, replace=False)
        trips.append((int(a), int(b), int(rng.integers(1, 3)), 0.0))
    for k in range(first_assigned, first_assigned + n_assigned):
        trips[k] = (*trips[k][:3], t_epoch - float(rng.uniform(60, 600)))
    for k in range(first_assigned + n_assigned, len(trips)):
        trips[k] = (*trips[k][:3], t_epoch - float(rng.uniform(1, 240)))
    req = requests_table(times, trips, params)
    vehicles = [VehicleState(k, int(origin[k]), t_ready, onboard=tuple(onboard_of[k]),
                             plan=tuple(Visit(n, False) for n, _ in onboard_of[k]))
                for k in range(n_veh)]
    # the assigned requests: planned by greedy insertion, as an earlier epoch would have
    assigned = list(range(first_assigned, first_assigned + n_assigned))
    planner = InsertionDispatcher(params)
    planner.prepare(DayContext(req, times, params))
    res = planner.dispatch(t_epoch=t_epoch - 300.0, vehicles=vehicles, pending=assigned)
    vehicles = [VehicleState(v.vid, v.origin_stop, v.t_ready, v.onboard, res.plans[v.vid])
                for v in vehicles]
    pending = list(range(first_assigned + n_assigned, len(trips)))
    return vehicles, pending, req, t_epoch


def requests_table(times, trips, params) -> RequestTable:
    pu = np.array([t[0] for t in trips], dtype=np.int64)
    do = np.array([t[1] for t in trips], dtype=np.int64)
    direct = times[pu, do]
    return RequestTable(pu, do, np.array([t[2] for t in trips], dtype=np.int64),
                        np.array([t[3] for t in trips]), direct,
                        np.maximum(params.ride_factor * direct, direct + params.ride_slack_s))


def run(name: str, epochs: int, pending_range: tuple[int, int], seed: int) -> None:
    params = DispatchParams()
    times = np.asarray(grid_zone(12, 12).time_s)
    rng = np.random.default_rng(seed)
    cases = [make_epoch(rng, times, params, int(rng.integers(*pending_range)))
             for _ in range(epochs)]
    for label, disp in (("cg", ColumnGenerationDispatcher(params)),
                        ("insertion", InsertionDispatcher(params))):
        walls, objs, cols, iters, statuses = [], [], [], [], {}
        for vehicles, pending, req, t_epoch in cases:
            disp.prepare(DayContext(req, times, params))  # once per day in a run: not timed
            t0 = time.perf_counter()
            res = disp.dispatch(t_epoch=t_epoch, vehicles=vehicles, pending=pending)
            walls.append(time.perf_counter() - t0)
            objs.append(res.stats.objective)
            cols.append(res.stats.columns)
            iters.append(res.stats.cg_iterations)
            statuses[res.stats.status] = statuses.get(res.stats.status, 0) + 1
        w = np.array(walls)
        print(f"{name:9s} {label:9s} epochs={epochs:4d} p50={np.percentile(w, 50):.4f}s "
              f"p95={np.percentile(w, 95):.4f}s max={w.max():.4f}s "
              f"mean_obj={np.mean(objs):9.1f} mean_cols={np.mean(cols):6.1f} "
              f"mean_cg_iter={np.mean(iters):4.1f} status={statuses}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--epochs", type=int, default=200)
    ap.add_argument("--stress-epochs", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    run("belvedere", a.epochs, (1, 7), a.seed)
    run("stress20", a.stress_epochs, (20, 21), a.seed)


if __name__ == "__main__":
    main()
