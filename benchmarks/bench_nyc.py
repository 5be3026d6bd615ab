"""Benchmark the column-generation dispatcher on the large nyc-midtown case.

Usage::

    python benchmarks/bench_nyc.py                    # first hour, SFL III, 60 vehicles
    python benchmarks/bench_nyc.py --hours 3 --sfl II # the whole morning
    python benchmarks/bench_nyc.py --dispatcher insertion
    python benchmarks/bench_nyc.py --json out.json

Reports per dispatching epoch (status not "empty") the mean / p95 / max solve time,
columns and CG iterations, the epoch statuses, the whole run's wall time and the headline
KPIs. Target: the whole 3 h morning (2,941 requests, 60 vehicles) under 10 minutes wall.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

from microtransit.config import Scenario
from microtransit.demand import load_demand
from microtransit.sim import simulate
from microtransit.zone import load_zone

START_S = 6 * 3600.0


def measure(hours: float, sfl: str, fleet: int, dispatcher: str) -> dict[str, Any]:
    zone = load_zone("nyc-midtown")
    demand = load_demand(zone)
    end = START_S + hours * 3600.0
    sub = demand.select(np.flatnonzero(demand.t_request < end))
    scenario = Scenario(zone="nyc-midtown", fleet=fleet, sfl=sfl,  # type: ignore[arg-type]
                        dispatcher=dispatcher, service_end_s=end)  # type: ignore[arg-type]
    t0 = time.perf_counter()
    r = simulate(zone, sub, scenario)
    wall = time.perf_counter() - t0
    e = r.epochs[r.epochs.status != "empty"]
    s = r.summary
    return {
        "hours": hours, "sfl": sfl, "fleet": fleet, "dispatcher": dispatcher,
        "requests": len(sub.t_request), "epochs": len(e),
        "solve_mean_s": float(e.solve_s.mean()), "solve_p95_s": float(e.solve_s.quantile(0.95)),
        "solve_max_s": float(e.solve_s.max()), "columns_mean": float(e["columns"].mean()),
        "cg_iter_mean": float(e.cg_iterations.mean()),
        "status": {str(k): int(v) for k, v in e.status.value_counts().items()},
        "wait_mean_min": s["wait_mean_s"] / 60, "wait_p95_min": s["wait_p95_s"] / 60,
        "km_total": s["km_total"], "wall_s": wall,
        "objective_sum": float(e["objective"].sum()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--sfl", default="III")
    ap.add_argument("--fleet", type=int, default=60)
    ap.add_argument("--dispatcher", default="cg", choices=("cg", "insertion"))
    ap.add_argument("--json", help="write the row as JSON here")
    args = ap.parse_args()
    row = measure(args.hours, args.sfl, args.fleet, args.dispatcher)
    for k, v in row.items():
        print(f"{k:>14}: {v:.4g}" if isinstance(v, float) else f"{k:>14}: {v}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(row, f, indent=1)


if __name__ == "__main__":
    main()
