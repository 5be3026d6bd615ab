"""How evenly a fleet shares the work: the coefficient of variation of km per shuttle.

The paper: "all shuttles exhibit relatively similar travel distances" (its km-per-shuttle
figure; we read that as CV below 0.25). For each zone and fleet of the paper's grid this
runs SFL I-IV x ridership 1-3 at seed 0 and prints the median CV per zone and fleet, and
the empty km per SFL, for the engine options given.

    python benchmarks/bench_balance.py --vehicle-order index
    python benchmarks/bench_balance.py --vehicle-order least-used --out balance.csv
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import pandas as pd

from microtransit.config import SFLS, Scenario
from microtransit.paper import PAPER_FLEETS
from microtransit.sim import run_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle-order", default=None, choices=("least-used", "index"))
    ap.add_argument("--zones", default="belvedere,west-atlanta")
    ap.add_argument("--ridership", default="1,2,3")
    ap.add_argument("--sfls", default=",".join(SFLS))
    ap.add_argument("--commit-s", type=float, default=None,
                    help="RebalanceParams.commit_s (relocation hysteresis)")
    ap.add_argument("--move-parked", action="store_true",
                    help="RebalanceParams.move_parked (parked shuttles join V_idle_hat)")
    ap.add_argument("--out", default=None, help="CSV of every run")
    args = ap.parse_args()
    rows = []
    t0 = time.perf_counter()
    for zone in args.zones.split(","):
        for fleet in PAPER_FLEETS[zone]:
            for sfl in args.sfls.split(","):
                for rid in (int(r) for r in args.ridership.split(",")):
                    sc = Scenario(zone=zone, fleet=fleet, sfl=sfl, ridership=rid)
                    if args.vehicle_order is not None:
                        sc = sc.replace(engine=dataclasses.replace(
                            sc.engine, vehicle_order=args.vehicle_order))
                    if args.commit_s is not None:
                        sc = sc.replace(rebalance=dataclasses.replace(
                            sc.rebalance, commit_s=args.commit_s))
                    if args.move_parked:
                        sc = sc.replace(rebalance=dataclasses.replace(
                            sc.rebalance, move_parked=True))
                    res = run_scenario(sc)
                    s = res.summary
                    legs = res.legs
                    reloc = legs[legs["kind"] == "relocate"]
                    cut = int((reloc["to_stop"] == "").sum())
                    km = np.asarray(s["km_per_vehicle"], dtype=float)
                    rows.append({"zone": zone, "fleet": fleet, "sfl": sfl, "ridership": rid,
                                 "cv": float(km.std() / km.mean()), "km_max": float(km.max()),
                                 "km_min": float(km.min()), "empty_km": s["empty_km"],
                                 "wait_mean_min": s["wait_mean_s"] / 60,
                                 "wait_p95_min": s["wait_p95_s"] / 60,
                                 "relocation_km": float(reloc["distance_m"].sum()) / 1000,
                                 "relocations_turned": cut})
    df = pd.DataFrame(rows)
    if args.out:
        df.to_csv(args.out, index=False)
    print(f"{len(df)} runs in {time.perf_counter() - t0:.0f} s")
    print("median CV of km per shuttle by zone and fleet:")
    print(df.groupby(["zone", "fleet"])["cv"].median().round(3).to_string())
    print("worst CV:", round(float(df["cv"].max()), 3), "  km max:", round(df["km_max"].max(), 1))
    print("empty km by zone and SFL (sum over fleets and ridership):")
    print(df.groupby(["zone", "sfl"])["empty_km"].sum().round(1).to_string())
    print("relocation km / relocation legs turned on the road, by zone and SFL:")
    print(df.groupby(["zone", "sfl"])[["relocation_km", "relocations_turned"]].sum()
          .round(1).to_string())
    print("mean wait (min) by zone and SFL:")
    print(df.groupby(["zone", "sfl"])["wait_mean_min"].mean().round(2).to_string())


if __name__ == "__main__":
    main()
