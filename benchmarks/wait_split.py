"""Where riders' waits go: each served rider by the state of the vehicle it was finally
assigned to, at the moment of that assignment.

    python benchmarks/wait_split.py DIR/CASE [DIR/CASE ...] [--by-load] [--fleet N ...]

``DIR/CASE`` names the trips table ``DIR/CASE-trips.parquet`` as ``bench_scale.py --keep
DIR`` writes it (``10x-III-insertion``, say). A vehicle is *free* at an assignment when no
other rider assigned to it earlier is still to be dropped off (none on board, none to pick
up); *busy* otherwise.
Printed per case: riders, mean wait, mean ride and their sum (the journey), mean time from
request to assignment, and the share and mean wait of the riders assigned to a free and to
a busy vehicle. ``--by-load`` adds the share and mean wait of the riders by that number of
riders (0 = free, 6 = six or more); ``--fleet N`` (one fleet size per case) adds, from
``DIR/CASE-legs.parquet``, the share of the fleet's time per half hour spent driving with
riders aboard, driving empty to a pickup, relocating to an idle stop, and not driving
(standing at an idle stop, or dwelling at a stop); with ``--zone Z`` also, at the hours
``--parked-at``, the shuttles standing at each idle stop and the pickups of the hour before
nearest to it (docs/dispatch.md "Three 10x mornings", "Service at scale: the rebalancer
counts the parked shuttles").
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
import pandas as pd

MAX_LOAD = 6


def riders_ahead(trips: pd.DataFrame) -> np.ndarray:
    """Per served trip (in ``trips``' order, reset), how many riders assigned earlier to its
    vehicle are still to be dropped off at its assignment."""
    ahead = np.empty(len(trips), dtype=np.int64)
    for _vid, mine in trips.groupby("vehicle_id"):
        at, off = mine.t_assigned.to_numpy(), mine.t_dropoff.to_numpy()
        # riders of this vehicle assigned before this one and not yet dropped off: on
        # board, or still to be picked up
        ahead[mine.index.to_numpy()] = ((at[None, :] < at[:, None])
                                        & (off[None, :] > at[:, None])).sum(axis=1)
    return ahead


def served(trips: pd.DataFrame) -> pd.DataFrame:
    if "status" in trips:
        trips = trips[trips.status == "served"]
    return trips.reset_index(drop=True)


def split(trips: pd.DataFrame) -> dict[str, float]:
    """The figures above for one run's trips (the served ones are used)."""
    rows = served(trips)
    free = riders_ahead(rows) == 0
    wait = (rows.t_pickup - rows.t_request).to_numpy()
    ride = (rows.t_dropoff - rows.t_pickup).to_numpy()
    return {"riders": len(rows), "wait": float(wait.mean()), "ride": float(ride.mean()),
            "to_assignment": float((rows.t_assigned - rows.t_request).mean()),
            "free_share": float(free.mean()), "free_wait": float(wait[free].mean()),
            "busy_wait": float(wait[~free].mean())}


def by_load(trips: pd.DataFrame) -> pd.DataFrame:
    """Share (%) and mean wait (s) of the served riders by riders ahead of them."""
    rows = served(trips)
    load = np.minimum(riders_ahead(rows), MAX_LOAD)
    wait = (rows.t_pickup - rows.t_request).to_numpy()
    frame = pd.DataFrame({"load": load, "wait": wait}).groupby("load").wait
    return pd.DataFrame({"share": frame.size() / len(rows) * 100.0, "wait": frame.mean()})


def fleet_time(legs: pd.DataFrame, fleet: int, *, start_s: float, end_s: float,
               bin_s: float = 1800.0) -> pd.DataFrame:
    """Share (%) of ``fleet`` vehicles' time per bin: driving with riders, driving empty in
    service, relocating, not driving (the rest)."""
    depart, arrive = legs.t_depart.to_numpy(), legs.t_arrive.to_numpy()
    service = (legs.kind == "service").to_numpy()
    aboard = (legs.onboard_passengers > 0).to_numpy()
    out = []
    for a in np.arange(start_s, end_s, bin_s):
        b = min(a + bin_s, end_s)
        overlap = np.clip(np.minimum(arrive, b) - np.maximum(depart, a), 0.0, None)
        total = fleet * (b - a)
        loaded = overlap[service & aboard].sum() / total
        empty = overlap[service & ~aboard].sum() / total
        relocating = overlap[~service].sum() / total
        out.append({"from_h": a / 3600.0, "with riders": loaded * 100, "empty": empty * 100,
                    "relocating": relocating * 100,
                    "not driving": (1.0 - loaded - empty - relocating) * 100})
    return pd.DataFrame(out)


def parked_at_idle_stops(legs: pd.DataFrame, trips: pd.DataFrame, zone: Any,
                         at_h: list[float], *, window_s: float = 3600.0) -> pd.DataFrame:
    """At each hour ``at_h``: per idle stop of ``zone``, the vehicles standing there after a
    relocation, and the pickups of the ``window_s`` before whose nearest idle stop it is."""
    legs = legs.sort_values(["vehicle_id", "t_depart"], kind="stable")
    index = {stop: i for i, stop in enumerate(zone.stop_id)}
    # the rebalancer's own p_n^idle, as a position in the idle-stop list
    position = {int(stop): k for k, stop in enumerate(zone.idle_stops)}
    nearest = np.asarray([position[int(s)] for s in zone.nearest_idle])
    idle_ids = [zone.stop_id[i] for i in zone.idle_stops]
    out = []
    for hour in at_h:
        t = hour * 3600.0
        last = legs[legs.t_arrive <= t].groupby("vehicle_id").tail(1)
        driving = set(legs[(legs.t_depart <= t) & (legs.t_arrive > t)].vehicle_id)
        standing = last[~last.vehicle_id.isin(driving) & (last.kind == "relocate")]
        parked = standing.to_stop.value_counts()
        recent = trips[(trips.t_request > t - window_s) & (trips.t_request <= t)]
        pickups = np.bincount(nearest[[index[s] for s in recent.pickup_stop]],
                              minlength=len(idle_ids))
        row: dict[str, Any] = {"hour": hour}
        for k, stop in enumerate(idle_ids):
            row[f"{stop} parked"] = int(parked.get(stop, 0))
            row[f"{stop} pickups"] = int(pickups[k])
        out.append(row)
    return pd.DataFrame(out)


def markdown(frame: pd.DataFrame, *, index: bool = True) -> str:
    """A Markdown table of ``frame`` (one decimal), without the ``tabulate`` package."""
    frame = frame.reset_index() if index else frame
    heads = [" / ".join(str(p) for p in c if p != "") if isinstance(c, tuple) else str(c)
             for c in frame.columns]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for row in frame.itertuples(index=False):
        lines.append("| " + " | ".join(f"{v:.1f}" if isinstance(v, float) else str(v)
                                       for v in row) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="+", help="DIR/CASE of bench_scale.py --keep tables")
    ap.add_argument("--by-load", action="store_true",
                    help="also the wait by riders ahead at the assignment")
    ap.add_argument("--fleet", type=int, nargs="*", default=[],
                    help="fleet size of each case: also the fleet's time shares")
    ap.add_argument("--start-h", type=float, default=6.0, help="first hour of --fleet bins")
    ap.add_argument("--end-h", type=float, default=9.0, help="end of --fleet bins")
    ap.add_argument("--zone", help="with --fleet: also where the idle shuttles stand at the "
                    "hours --parked-at, by idle stop of this zone")
    ap.add_argument("--parked-at", type=float, nargs="*", default=[6.5, 7.0, 7.5, 8.0, 8.5])
    args = ap.parse_args()
    if args.zone and not args.fleet:
        ap.error("--zone needs --fleet (the legs are read with the fleet's time shares)")
    if args.fleet and len(args.fleet) != len(args.cases):
        ap.error(f"--fleet gives {len(args.fleet)} sizes for {len(args.cases)} cases")
    print("| case | riders | wait | ride | journey | request to assignment | free "
          "| their wait | busy | their wait |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    trips = {case: pd.read_parquet(f"{case}-trips.parquet") for case in args.cases}
    for case, table in trips.items():
        s = split(table)
        print(f"| {case} | {s['riders']:,} | {s['wait']:.1f} s | {s['ride']:.1f} s | "
              f"{s['wait'] + s['ride']:.1f} s | {s['to_assignment']:.1f} s | "
              f"{s['free_share']:.1%} | {s['free_wait']:.1f} s | {1 - s['free_share']:.1%} | "
              f"{s['busy_wait']:.1f} s |")
    if args.by_load:
        loads = pd.concat({case: by_load(t) for case, t in trips.items()}, axis=1)
        print(f"\nRiders ahead at the assignment ({MAX_LOAD} = {MAX_LOAD} or more): "
              "share of riders (%) and their mean wait (s)\n")
        print(markdown(loads))
    for case, fleet in zip(args.cases, args.fleet, strict=False):
        legs = pd.read_parquet(f"{case}-legs.parquet")
        shares = fleet_time(legs, fleet, start_s=args.start_h * 3600, end_s=args.end_h * 3600)
        print(f"\n{case}, {fleet} vehicles: share of the fleet's time (%)\n")
        print(markdown(shares, index=False))
        if args.zone:
            from microtransit.zone import load_zone

            parked = parked_at_idle_stops(legs, trips[case], load_zone(args.zone),
                                          args.parked_at)
            print(f"\n{case}: shuttles standing at each idle stop after a relocation, and "
                  "the pickups of the hour before whose nearest idle stop it is\n")
            print(markdown(parked, index=False))


if __name__ == "__main__":
    main()
