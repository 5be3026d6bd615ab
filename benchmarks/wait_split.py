"""Where riders' waits go: each served rider by the state of the vehicle it was finally
assigned to, at the moment of that assignment.

    python benchmarks/wait_split.py DIR/CASE [DIR/CASE ...]

``DIR/CASE`` names the trips table ``DIR/CASE-trips.parquet`` as ``bench_scale.py --keep
DIR`` writes it (``10x-III-insertion``, say). A vehicle is *free* at an assignment when no
other rider assigned to it earlier is still to be dropped off (none on board, none to pick
up); *busy* otherwise.
Printed per case: riders, mean wait, mean time from request to assignment, and the share
and mean wait of the riders assigned to a free and to a busy vehicle
(docs/dispatch.md "Three 10x mornings").
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd


def split(trips: pd.DataFrame) -> dict[str, float]:
    """The figures above for one run's trips (the served ones are used)."""
    if "status" in trips:
        trips = trips[trips.status == "served"]
    free = np.empty(len(trips), dtype=bool)
    rows = trips.reset_index(drop=True)
    for _vid, mine in rows.groupby("vehicle_id"):
        at, off = mine.t_assigned.to_numpy(), mine.t_dropoff.to_numpy()
        # riders of this vehicle assigned before this one and not yet dropped off: on
        # board, or still to be picked up
        others = ((at[None, :] < at[:, None]) & (off[None, :] > at[:, None])).sum(axis=1)
        free[mine.index.to_numpy()] = others == 0
    wait = (rows.t_pickup - rows.t_request).to_numpy()
    return {"riders": len(rows), "wait": float(wait.mean()),
            "to_assignment": float((rows.t_assigned - rows.t_request).mean()),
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
        s = split(pd.read_parquet(f"{case}-trips.parquet"))
        print(f"| {case} | {s['riders']:,} | {s['wait']:.1f} s | {s['to_assignment']:.1f} s | "
              f"{s['free_share']:.1%} | {s['free_wait']:.1f} s | {1 - s['free_share']:.1%} | "
              f"{s['busy_wait']:.1f} s |")


if __name__ == "__main__":
    main()
