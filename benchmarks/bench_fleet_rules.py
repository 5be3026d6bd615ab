"""Fleet rules measured against the whole-day fleet (docs/operating-rules.md "Measured").

1. *Shifts*: Belvedere and West Atlanta, the paper's middle fleet (4 and 6 shuttles), each
   shuttle driven by the pilot's two drivers (06:00-13:00, 13:00-19:00) with a 30-minute
   break each (09:30-11:30 and 15:00-17:00 windows, both break rules), next to the same
   shuttles in service all day.
2. *Wheelchairs*: the same zones and fleets, 10% of the requests (drawn with the seed)
   needing a wheelchair place and one vehicle in four with one (a van: 6 seats + 1
   wheelchair place; the others shuttles of 6 seats; ``n // 4`` vans: 1 of 4 in
   Belvedere, 1 of 6 in West Atlanta): waits per group of requests, next to
   the same day with nobody needing a wheelchair place.

Each row: one run (seed 0, SFL and ridership as given, cg unless ``--dispatchers``), with the
process CPU time beside the wall time and the load average (the machine is shared).

    python benchmarks/bench_fleet_rules.py --out fleet-rules.csv
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from typing import Any

import numpy as np
import pandas as pd

from microtransit.config import Scenario
from microtransit.errors import MicrotransitError
from microtransit.sim import simulate
from microtransit.sim.run import scenario_demand
from microtransit.zone import load_zone

FLEETS = {"belvedere": 4, "west-atlanta": 6}
#: the pilot's two drivers per shuttle and their breaks (examples/shifts)
SHIFTS = [[21600, 46800], [46800, 68400]]
BREAKS = [{"length_s": 1800, "earliest_s": 34200, "latest_s": 41400},
          {"length_s": 1800, "earliest_s": 54000, "latest_s": 61200}]


def fleet_of(kind: str, n: int) -> Any:
    if kind == "whole-day":
        return n
    if kind in ("shifts", "shifts-staggered"):
        group: dict[str, Any] = {"type": "shuttle", "count": n, "shift": SHIFTS,
                                 "breaks": BREAKS}
        if kind == "shifts-staggered":
            group["break_rule"] = "staggered"
        return [group]
    if kind == "one-van-in-four":
        vans = max(1, n // 4)
        return [{"type": "van", "count": vans},
                {"type": "shuttle", "count": n - vans}]
    raise ValueError(kind)


def one_run(zone_name: str, fleet: Any, sfl: str, ridership: int, dispatcher: str,
            wheelchair_share: float, seed: int) -> dict[str, Any]:
    sc = Scenario.from_dict({"zone": zone_name, "fleet": fleet, "sfl": sfl,
                             "ridership": ridership, "dispatcher": dispatcher, "seed": seed})
    zone = load_zone(zone_name)
    demand = scenario_demand(sc, zone)
    if wheelchair_share > 0:
        rng = np.random.default_rng(seed)
        k = round(wheelchair_share * len(demand))
        flags = np.zeros(len(demand), dtype=bool)
        flags[rng.choice(len(demand), size=k, replace=False)] = True
        demand = dataclasses.replace(demand, wheelchair=flags)
    cpu0, wall0 = time.process_time(), time.perf_counter()
    row: dict[str, Any] = {
        "zone": zone_name, "sfl": sfl, "ridership": ridership, "dispatcher": dispatcher}
    try:
        res = simulate(zone, demand, sc)
    except MicrotransitError as exc:  # a day that cannot finish
        return {**row, "error": str(exc).split(":")[0]}
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    s = res.summary
    row.update({
        "requests": s["requests"], "rejected": s["requests_rejected"],
        "wait_mean_min": s["wait_mean_s"] / 60,
        "wait_p95_min": s["wait_p95_s"] / 60, "travel_mean_min": s["travel_mean_s"] / 60,
        "km": s["km_total"], "day_end_h": s["day_end_s"] / 3600,
        "cpu_s": cpu, "wall_s": wall, "load1": os.getloadavg()[0],
    })
    if len(res.vehicles):
        row["hours_in_service"] = float(res.vehicles["hours_in_service"].sum())
        row["breaks_taken"] = int(res.vehicles["breaks"].map(len).sum())
    groups = s.get("by_request_group")
    if groups:
        for g in ("wheelchair", "other"):
            row[f"{g}_trips"] = groups[g]["trips"]
            row[f"{g}_wait_mean_min"] = (groups[g]["wait_mean_s"] or np.nan) / 60
            row[f"{g}_wait_p95_min"] = (groups[g]["wait_p95_s"] or np.nan) / 60
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--zones", default="belvedere,west-atlanta")
    ap.add_argument("--ridership", default="1,3")
    ap.add_argument("--sfls", default="I,III")
    ap.add_argument("--dispatchers", default="cg")
    ap.add_argument("--parts", default="shifts,wheelchair")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="CSV of every run")
    args = ap.parse_args()
    rows = []
    parts = args.parts.split(",")
    for zone in args.zones.split(","):
        n = FLEETS[zone]
        for rid in (int(r) for r in args.ridership.split(",")):
            for sfl in args.sfls.split(","):
                for disp in args.dispatchers.split(","):
                    runs: list[tuple[str, str, float]] = []
                    if "shifts" in parts:
                        runs += [("shifts", k, 0.0)
                                 for k in ("whole-day", "shifts", "shifts-staggered")]
                    if "wheelchair" in parts:
                        runs += [("wheelchair", "whole-day", 0.0),
                                 ("wheelchair", "one-van-in-four", 0.1)]
                    for part, kind, share in runs:
                        row = one_run(zone, fleet_of(kind, n), sfl, rid, disp, share,
                                      args.seed)
                        row = {"part": part, "fleet": kind, "vehicles": n, **row}
                        rows.append(row)
                        print(" ".join(f"{k}={v:.2f}" if isinstance(v, float) else
                                       f"{k}={v}" for k, v in row.items()), flush=True)
    df = pd.DataFrame(rows)
    if args.out:
        df.to_csv(args.out, index=False)
    with pd.option_context("display.width", 250, "display.max_columns", 40):
        print(df.round(2).to_string(index=False))


if __name__ == "__main__":
    main()
