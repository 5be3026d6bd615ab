"""Which input makes the small fleets saturate at 3x ridership? (docs/experiments.md)

The paper's p95 waits at 3x with the smallest fleets are 53.05 min (Belvedere, 3 shuttles)
and 37.13 min (West Atlanta, 5); ours are far lower. This runs those two scenarios (SFL I,
seed 0) with one input changed at a time: the network's congestion factor ``b`` (travel
times = b x free flow; ours 1.3), the dwell per stop visit (ours 30 s), and prints the
demand's busiest hour, the mean and p95 wait, and the fleet's busy share.

    python benchmarks/bench_saturation.py
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pandas as pd

from microtransit.config import Scenario
from microtransit.sim import simulate
from microtransit.sim.run import scenario_demand
from microtransit.zone import ZoneParams, load_zone

CASES = (("belvedere", 3, 53.05), ("west-atlanta", 5, 37.13))
VARIANTS: tuple[tuple[str, float, float], ...] = (
    # label, congestion b, dwell s
    ("as built (b 1.3, dwell 30 s)", 1.3, 30.0),
    ("slower network (b 2.0)", 2.0, 30.0),
    ("much slower network (b 2.6)", 2.6, 30.0),
    ("longer dwell (120 s)", 1.3, 120.0),
    ("b 2.0 and dwell 120 s", 2.0, 120.0),
)


def main() -> None:
    rows = []
    for zone_name, fleet, paper_p95 in CASES:
        base = Scenario(zone=zone_name, fleet=fleet, sfl="I", ridership=3)
        for label, b, dwell in VARIANTS:
            t0 = time.perf_counter()
            zone = load_zone(zone_name, params=ZoneParams(congestion_b=b))
            sc = base.replace(dispatch=dataclasses.replace(base.dispatch, dwell_s=dwell))
            demand = scenario_demand(sc, zone)
            hours = np.floor(np.asarray(demand.t_request) / 3600).astype(int)
            busiest = int(np.bincount(hours).max())
            res = simulate(zone, demand, sc)
            s = res.summary
            legs = res.legs
            busy_h = float((legs["t_arrive"] - legs["t_depart"]).sum()) / 3600
            span_h = (sc.service_window[1] - sc.service_window[0]) / 3600
            rows.append({
                "zone": zone_name, "fleet": fleet, "variant": label,
                "requests": len(demand), "busiest_hour_trips": busiest,
                "mean_trip_min": float(np.mean(zone.time_s[demand.pickup, demand.dropoff])) / 60,
                "wait_mean_min": s["wait_mean_s"] / 60, "wait_p95_min": s["wait_p95_s"] / 60,
                "paper_p95_min": paper_p95,
                "driving_share": busy_h / (fleet * span_h),
                "wall_s": time.perf_counter() - t0,
            })
            print(pd.DataFrame(rows[-1:]).round(2).to_string(index=False, header=len(rows) == 1),
                  flush=True)
    df = pd.DataFrame(rows)
    print()
    print(df.round(2).to_string(index=False))


if __name__ == "__main__":
    main()
