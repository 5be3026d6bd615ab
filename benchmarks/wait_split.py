"""Where riders' waits go: each served rider by the state of the vehicle it was finally
assigned to, at the moment of that assignment.

    python benchmarks/wait_split.py DIR/CASE [DIR/CASE ...]

``DIR/CASE`` names a pair of tables ``DIR/CASE-trips.parquet`` and ``DIR/CASE-legs.parquet``
as ``bench_scale.py --keep DIR`` writes them (``10x-III-insertion``, say). A vehicle is
*free* at an assignment when no rider is on board (the leg in progress carries nobody, or
it stands) and no other rider assigned to it is still to be picked up; *busy* otherwise.
Printed per case: riders, mean wait, mean time from request to assignment, and the share
and mean wait of the riders assigned to a free and to a busy vehicle
(docs/dispatch.md "Three 10x mornings").
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd


def split(trips: pd.DataFrame, legs: pd.DataFrame) -> dict[str, float]:
    """The figures above for one run's served trips and legs."""
    if "status" in trips:
        trips = trips[trips.status == "served"]
    legs = legs.sort_values(["vehicle_id", "t_depart"], kind="stable")
    free_parts = []
    for vid, mine in trips.groupby("vehicle_id"):
        lv = legs[legs.vehicle_id == vid]
        depart, arrive = lv.t_depart.to_numpy(), lv.t_arrive.to_numpy()
        at = mine.t_assigned.to_numpy()
        i = np.searchsorted(depart, at, side="right") - 1
        k = np.maximum(i, 0)
        moving = (i >= 0) & (arrive[k] > at)
        aboard = np.where(moving, lv.onboard_passengers.to_numpy()[k], 0)
        pickups = mine.t_pickup.to_numpy()
        # riders of this vehicle assigned before this one and not yet picked up
        waiting = ((at[None, :] < at[:, None]) & (pickups[None, :] > at[:, None])).sum(axis=1)
        free_parts.append(pd.Series((aboard == 0) & (waiting == 0), index=mine.index))
    free = pd.concat(free_parts).reindex(trips.index).to_numpy()
    wait = (trips.t_pickup - trips.t_request).to_numpy()
    return {"riders": len(trips), "wait": float(wait.mean()),
            "to_assignment": float((trips.t_assigned - trips.t_request).mean()),
            "free_share": float(free.mean()), "free_wait": float(wait[free].mean()),
            "busy_wait": float(wait[~free].mean())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="+", help="DIR/CASE of bench_scale.py --keep tables")
    args = ap.parse_args()
    print("| case | riders | wait | request to assignment | free | their wait | busy "
          "| their wait |")
    print("|---|---|---|---|---|---|---|---|")
    for case in args.cases:
        s = split(pd.read_parquet(f"{case}-trips.parquet"),
                  pd.read_parquet(f"{case}-legs.parquet"))
        print(f"| {case} | {s['riders']:,} | {s['wait']:.1f} s | {s['to_assignment']:.1f} s | "
              f"{s['free_share']:.1%} | {s['free_wait']:.1f} s | {1 - s['free_share']:.1%} | "
              f"{s['busy_wait']:.1f} s |")


if __name__ == "__main__":
    main()
