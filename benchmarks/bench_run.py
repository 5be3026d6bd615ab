"""Benchmark whole simulated days: wall time, per-epoch dispatch time and the headline KPIs.

Usage::

    python benchmarks/bench_run.py             # belvedere x4 and west-atlanta x6, SFL I/II
    python benchmarks/bench_run.py --sfl-all   # issue 5 set: all SFLs, paper vs parked-aware
    python benchmarks/bench_run.py --json out.json

Targets (issue 4): a belvedere base day under 15 s wall; per-epoch dispatch p95 under 0.2 s.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from microtransit.config import RebalanceParams, Scenario
from microtransit.demand import load_demand
from microtransit.sim import simulate
from microtransit.zone import load_zone

COLUMNS = ("zone", "fleet", "sfl", "dispatcher", "rebalance", "wait_mean_min", "wait_p95_min",
           "travel_mean_min", "km_total", "empty_km", "km_per_shuttle", "disp_mean_s", "disp_p95_s",
           "disp_max_s", "wall_s")


def measure(scenario: Scenario) -> dict[str, Any]:
    zone = load_zone(scenario.zone)
    demand = load_demand(zone, ridership=scenario.ridership)
    t0 = time.perf_counter()
    s = simulate(zone, demand, scenario).summary
    wall = time.perf_counter() - t0
    return {
        "zone": scenario.zone, "fleet": scenario.fleet, "sfl": scenario.sfl,
        "dispatcher": scenario.dispatcher, "rebalance": scenario.rebalance.mode,
        "wait_mean_min": s["wait_mean_s"] / 60, "wait_p95_min": s["wait_p95_s"] / 60,
        "travel_mean_min": s["travel_mean_s"] / 60, "km_total": s["km_total"],
        "empty_km": s["empty_km"], "km_per_shuttle": s["km_total"] / scenario.fleet,
        "disp_mean_s": s["dispatch_s_mean"], "disp_p95_s": s["dispatch_s_p95"],
        "disp_max_s": s["dispatch_s_max"], "wall_s": wall,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sfl-all", action="store_true", help="all SFLs and both rebalance modes")
    ap.add_argument("--json", help="write the rows as JSON here")
    args = ap.parse_args()
    scenarios = []
    if args.sfl_all:
        for zone, fleet in (("belvedere", 4), ("west-atlanta", 6)):
            for mode in ("paper", "parked-aware"):
                for sfl in ("I", "II", "III", "IV"):
                    scenarios.append(Scenario(zone=zone, fleet=fleet, sfl=sfl,  # type: ignore[arg-type]
                                              rebalance=RebalanceParams(mode=mode)))  # type: ignore[arg-type]
    else:
        for zone, fleet, sfls in (("belvedere", 4, ("I", "II")), ("west-atlanta", 6, ("I", "II"))):
            for sfl in sfls:
                for disp in ("cg", "insertion"):
                    scenarios.append(Scenario(zone=zone, fleet=fleet, sfl=sfl,  # type: ignore[arg-type]
                                              dispatcher=disp))  # type: ignore[arg-type]
    rows = []
    print(" | ".join(COLUMNS))
    for sc in scenarios:
        row = measure(sc)
        rows.append(row)
        print(" | ".join(f"{row[c]:.3f}" if isinstance(row[c], float) else str(row[c])
                         for c in COLUMNS), flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
