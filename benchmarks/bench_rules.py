"""The request rules measured (docs/operating-rules.md "Measured"): prebooked shares.

Usage::

    python benchmarks/bench_rules.py                    # belvedere 3x, 0/50/100% prebooked
    python benchmarks/bench_rules.py --shares 0 1 --dispatchers insertion
    python benchmarks/bench_rules.py --json out.json

The case: the belvedere 3x day (``ridership = 3``, demand seed 0), the default fleet and
SFL, the service preset, no promise. A share of the requests (drawn with a fixed seed, the
same requests at every share's prefix) is prebooked ``--ahead`` seconds before its request
time (default 3600 s; never before midnight); the others are immediate. Each row gives the
riders' waits, the km driven, how many were served, and the wall and CPU time of the
simulation. The promise rows of the same page (nyc-midtown, ``max_wait_s = 600``) come from
``benchmarks/bench_peer.py --max-wait 600``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from typing import Any

import numpy as np

from microtransit.config import DispatchParams, EngineParams, Scenario
from microtransit.demand import Demand, load_demand
from microtransit.sim import simulate
from microtransit.zone import load_zone


def prebooked(demand: Demand, share: float, ahead_s: float, seed: int = 0) -> Demand:
    """``demand`` with the first ``share`` of a fixed random order of its requests booked
    ``ahead_s`` before their request time."""
    n = len(demand)
    order = np.random.default_rng(seed).permutation(n)
    chosen = order[: round(share * n)]
    t_booked = np.full(n, np.nan)
    t_booked[chosen] = np.maximum(0.0, demand.t_request[chosen] - ahead_s)
    return dataclasses.replace(demand, t_booked=t_booked)


def run(zone_name: str, ridership: int, share: float, dispatcher: str, ahead_s: float,
        ) -> dict[str, Any]:
    zone = load_zone(zone_name)
    demand = prebooked(load_demand(zone, ridership=ridership), share, ahead_s)
    scenario = Scenario(zone=zone_name, ridership=ridership,
                        dispatcher=dispatcher,  # type: ignore[arg-type]
                        dispatch=DispatchParams.from_preset("service"),
                        engine=EngineParams.from_preset("service"))
    t0, c0 = time.perf_counter(), time.process_time()
    s = simulate(zone, demand, scenario).summary
    return {"zone": zone_name, "ridership": ridership, "share": share, "ahead_s": ahead_s,
            "dispatcher": dispatcher, "fleet": scenario.fleet, "sfl": scenario.sfl,
            "requests": s["requests"], "served": s["requests_served"],
            "wait_mean_s": s["wait_mean_s"], "wait_p95_s": s["wait_p95_s"],
            "travel_mean_s": s["travel_mean_s"], "km_total": s["km_total"],
            "empty_km": s["empty_km"], "wall_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0, "audit": s["audit"],
            "load_average_1min": os.getloadavg()[0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--zone", default="belvedere")
    ap.add_argument("--ridership", type=int, default=3)
    ap.add_argument("--shares", type=float, nargs="+", default=[0.0, 0.5, 1.0])
    ap.add_argument("--dispatchers", nargs="+", default=["cg", "insertion"],
                    choices=("cg", "insertion"))
    ap.add_argument("--ahead", type=float, default=3600.0,
                    help="seconds a prebooked ride is booked before its request time")
    ap.add_argument("--json", help="write the rows as JSON here")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f}", file=sys.stderr)
    rows = []
    print("| dispatcher | prebooked | served | wait mean / p95 | in-vehicle | km (empty) "
          "| wall / CPU | load |")
    print("|---|---|---|---|---|---|---|---|")
    for dispatcher in args.dispatchers:
        for share in args.shares:
            r = run(args.zone, args.ridership, share, dispatcher, args.ahead)
            rows.append(r)
            print(f"| {dispatcher} | {100 * share:.0f}% | {r['served']} / {r['requests']} | "
                  f"{r['wait_mean_s']:.0f} / {r['wait_p95_s']:.0f} s | "
                  f"{r['travel_mean_s']:.0f} s | {r['km_total']:.1f} ({r['empty_km']:.1f}) | "
                  f"{r['wall_s']:.1f} / {r['cpu_s']:.1f} s | {r['load_average_1min']:.1f} |",
                  flush=True)
    print(f"load average {os.getloadavg()[0]:.1f}", file=sys.stderr)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
