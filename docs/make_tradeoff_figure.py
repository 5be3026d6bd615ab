"""Make docs/figures/dispatch_tradeoff.png: riders' time against fleet km, per objective.

Run from the repository root::

    python docs/make_tradeoff_figure.py                       # insertion, the whole morning
    python docs/make_tradeoff_figure.py --dispatcher cg       # column generation (slower)
    python docs/make_tradeoff_figure.py --drive-weights 0 1 --hours 0.33 \\
        --out /tmp/tradeoff.png --csv /tmp/tradeoff.csv --peer on   # smoke test
    python docs/make_tradeoff_figure.py --from-csv docs/figures/dispatch_tradeoff.csv  # replot

The case: 100 shuttles on the 2013-01-03 nyc-midtown morning (06:00-09:00), SFL II, no
repositioning (``RebalanceParams(enabled=False, park="anywhere")``). One point per
objective: the service preset (wait 1.25, ride 1.15) with each drive weight of
``--drive-weights`` (default 0 0.25 0.5 1 2), plus the paper preset (``DispatchParams()``:
wait 1, ride 0, drive 0, the paper's penalty, latency and start). Left panel: mean wait
against fleet km; right: mean in-vehicle time against fleet km. The FleetPy point (batch
insertion every 30 s, same matrix and rules, measured outside this repository) is drawn
when the runs are comparable with it (the whole 2013-01-03 morning, 100 shuttles, SFL II;
``--peer on`` draws it anyway, ``--peer off`` never). The points also go to a CSV. Both
files are written atomically. Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from microtransit.base._atomic import atomic_write
from microtransit.base.paths import data_dir
from microtransit.config import DispatchParams, EngineParams, RebalanceParams, Scenario
from microtransit.demand import load_demand
from microtransit.sim import simulate
from microtransit.zone import load_zone

FIG = Path(__file__).resolve().parent / "figures"
ZONE = "nyc-midtown"
PEER_DAY = "2013-01-03"
START_S = 6 * 3600.0
END_S = 9 * 3600.0
FULL_HOURS = 3.0
DRIVE_WEIGHTS = (0.0, 0.25, 0.5, 1.0, 2.0)
#: the service preset's wait and ride weights; the drive weight is varied around its 0.5
SERVICE_WAIT, SERVICE_RIDE = 1.25, 1.15

PEER_LABEL = "FleetPy (measured outside, same rules)"
#: FleetPy, 100 shuttles, the 2013-01-03 morning (measured outside this repository)
PEER = {"wait_mean_s": 228.0, "wait_p95_s": 464.0, "travel_mean_s": 394.0,
        "km_total": 3543.0, "empty_km": 1199.0}

LABEL_BOX = {"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8}
COLUMNS = ("source", "label", "dispatcher", "preset", "wait_weight", "ride_weight",
           "drive_weight", "penalty_rule", "latency", "reassign", "fleet_start", "day", "fleet",
           "sfl", "hours", "requests", "wait_mean_s", "wait_p95_s", "travel_mean_s",
           "km_total", "empty_km", "dispatch_s_mean", "dispatch_s_p95", "dispatch_s_max",
           "fallbacks", "wall_s")


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def weights_label(p: dict[str, Any]) -> str:
    w = "/".join(f"{float(p[k]):g}" for k in ("wait_weight", "ride_weight", "drive_weight"))
    return f"paper {w}" if p["preset"] == "paper" else f"w/r/d {w}"


def objectives(drive_weights: list[float], paper: bool) -> list[DispatchParams]:
    out = [DispatchParams.from_preset("service", wait_weight=SERVICE_WAIT,
                                      ride_weight=SERVICE_RIDE, drive_weight=d)
           for d in drive_weights]
    return out + ([DispatchParams()] if paper else [])


def measure(args: argparse.Namespace) -> list[dict[str, Any]]:
    data = data_dir(args.data)
    zone = load_zone(ZONE, data_dir=data)
    demand = load_demand(zone, day=args.day, data_dir=data)
    end = END_S
    if args.hours is not None and args.hours < FULL_HOURS:
        end = START_S + args.hours * 3600.0
        demand = demand.select(np.flatnonzero(demand.t_request < end))
    hours = (end - START_S) / 3600.0
    points = []
    params_list = objectives(args.drive_weights, not args.no_paper)
    t_all = time.perf_counter()
    for k, params in enumerate(params_list, 1):
        p = {"preset": params.preset, "wait_weight": params.wait_weight,
             "ride_weight": params.ride_weight, "drive_weight": params.drive_weight}
        label = weights_label(p)
        scenario = Scenario(zone=ZONE, day=args.day, fleet=args.fleet,
                            sfl=args.sfl, dispatcher=args.dispatcher, service_end_s=end,
                            dispatch=params,
                            engine=EngineParams.from_preset(params.preset),
                            rebalance=RebalanceParams(enabled=False, park="anywhere"))
        m = round(end / 60.0)
        log(f"[{k}/{len(params_list)}] {args.dispatcher} {label}: {len(demand.t_request)} "
            f"requests, 06:00-{m // 60:02d}:{m % 60:02d} "
            f"({time.perf_counter() - t_all:.0f} s so far)")
        t0 = time.perf_counter()
        r = simulate(zone, demand, scenario)
        s = r.summary
        point = {
            "source": "microtransit", "label": label, "dispatcher": args.dispatcher,
            **p, "penalty_rule": params.penalty_rule,
            "latency": scenario.engine.latency,
            "reassign": scenario.engine.reassign, "fleet_start": scenario.engine.fleet_start,
            "day": args.day,
            "fleet": args.fleet, "sfl": args.sfl, "hours": round(hours, 4),
            "requests": len(demand.t_request),
            **{key: s[key] for key in ("wait_mean_s", "wait_p95_s", "travel_mean_s",
                                       "km_total", "empty_km", "dispatch_s_mean",
                                       "dispatch_s_p95", "dispatch_s_max", "fallbacks",
                                       "wall_s")},
        }
        points.append(point)
        log(f"    done in {time.perf_counter() - t0:.0f} s: wait {s['wait_mean_s']:.0f} s, "
            f"in-vehicle {s['travel_mean_s']:.0f} s, {s['km_total']:,.0f} km")
    comparable = (args.day == PEER_DAY and args.fleet == 100 and args.sfl == "II"
                  and hours >= FULL_HOURS)
    if args.peer == "on" or (args.peer == "auto" and comparable):
        points.append({"source": "FleetPy", "label": PEER_LABEL, "dispatcher": "fleetpy-batch",
                       "day": PEER_DAY, "fleet": 100, "sfl": "II", "hours": FULL_HOURS,
                       **PEER})
    return points


def write_csv(points: list[dict[str, Any]], path: Path) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=COLUMNS, restval="")
            w.writeheader()
            for p in points:
                w.writerow({k: p.get(k, "") for k in COLUMNS})

    atomic_write(path, write)


def read_csv(path: Path) -> list[dict[str, Any]]:
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    numeric = ("wait_mean_s", "wait_p95_s", "travel_mean_s", "km_total", "empty_km", "hours")
    for r in rows:
        for k in numeric:
            r[k] = float(r[k]) if r.get(k) not in (None, "") else float("nan")
    return rows


def plot(points: list[dict[str, Any]], path: Path) -> None:
    ours = [p for p in points if p["source"] == "microtransit"]
    peer = [p for p in points if p["source"] != "microtransit"]
    sweep = sorted((p for p in ours if p["preset"] != "paper"),
                   key=lambda p: float(p["drive_weight"]))
    paper = [p for p in ours if p["preset"] == "paper"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    panels = (("wait_mean_s", "mean wait (s)"), ("travel_mean_s", "mean in-vehicle time (s)"))
    for ax, (key, ylabel) in zip(axes, panels, strict=True):
        labels: list[tuple[str, float, float, int, str]] = []  # text, x, y, dy, colour
        if sweep:
            x = [float(p["km_total"]) for p in sweep]
            y = [float(p[key]) for p in sweep]
            ax.plot(x, y, "-o", color="#4c72b0", ms=6, lw=1,
                    label=f"service preset (wait {SERVICE_WAIT:g}, ride {SERVICE_RIDE:g}), "
                    "drive weight varied")
            # below-left of the points: the frontier falls from left to right and nothing
            # lies beyond it, so that corner is free
            labels += [(f"drive {float(p['drive_weight']):g}", xi, yi, -1, "#4c72b0")
                       for p, xi, yi in zip(sweep, x, y, strict=True)]
        for p in paper:
            ax.plot(float(p["km_total"]), float(p[key]), "s", color="#dd8452", ms=8,
                    label="paper preset (wait only)")
            labels.append((p["label"], float(p["km_total"]), float(p[key]), -1, "#dd8452"))
        for p in peer:
            ax.plot(float(p["km_total"]), float(p[key]), "*", color="#c44e52", ms=14,
                    mec="k", mew=0.6, label=PEER_LABEL)
            labels.append(("FleetPy", float(p["km_total"]), float(p[key]), 1, "#c44e52"))
        ax.set_xlabel("fleet km (km driven by all shuttles)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.margins(x=0.18, y=0.15)
        lo, hi = ax.get_xlim()
        lo = max(0.0, lo)
        ax.set_xlim(lo, hi)
        for text, xi, yi, side, colour in labels:
            # side -1: below-left of the point, +1: above-right
            ax.annotate(text, (xi, yi), textcoords="offset points",
                        xytext=(7 * side, 5 * side - (6 if side < 0 else 0)),
                        ha="left" if side > 0 else "right", va="center", fontsize=8,
                        color=colour, bbox=LABEL_BOX)
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=len(names), frameon=False, fontsize=8)
    first = ours[0] if ours else peer[0]
    hours = float(first["hours"])
    window = "06:00-09:00" if hours >= FULL_HOURS else \
        f"first {hours * 60:.0f} min only (smoke run" + \
        ("; FleetPy: the whole morning)" if peer else ")")
    dispatcher = "column generation" if first["dispatcher"] == "cg" else first["dispatcher"]
    fig.suptitle(f"Dispatch objective trade-off: the service preset with its drive weight "
                 f"varied\n"
                 f"nyc-midtown {first['day']}, {window}, {first['fleet']} shuttles, "
                 f"SFL {first['sfl']}, no repositioning, {dispatcher} dispatcher", fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 0.93))
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dispatcher", default="insertion", choices=("insertion", "cg"),
                    help="insertion (default, fast) | cg")
    ap.add_argument("--drive-weights", type=float, nargs="+", default=list(DRIVE_WEIGHTS),
                    help="drive weights with the preset's wait and ride weights "
                    "[default: 0 0.25 0.5 1 2]")
    ap.add_argument("--no-paper", action="store_true", help="leave out the paper preset point")
    ap.add_argument("--hours", type=float, default=None,
                    help="only the first HOURS of the morning (smoke runs) [default: all 3]")
    ap.add_argument("--day", default=PEER_DAY)
    ap.add_argument("--fleet", type=int, default=100)
    ap.add_argument("--sfl", default="II", choices=("I", "II", "III", "IV"))
    ap.add_argument("--peer", default="auto", choices=("auto", "on", "off"),
                    help="draw the FleetPy point: auto = when comparable [default: auto]")
    ap.add_argument("--out", type=Path, default=FIG / "dispatch_tradeoff.png")
    ap.add_argument("--csv", type=Path, default=FIG / "dispatch_tradeoff.csv")
    ap.add_argument("--from-csv", type=Path, default=None,
                    help="replot the points of this CSV instead of running")
    ap.add_argument("--data", type=Path, default=None, help="shared data directory")
    args = ap.parse_args()
    if args.hours is not None and not args.hours > 0:
        ap.error("--hours must be positive")
    if any(d < 0 for d in args.drive_weights):
        ap.error("--drive-weights must be >= 0")
    if args.from_csv:
        points = read_csv(args.from_csv)
    else:
        points = measure(args)
        write_csv(points, args.csv)
        log(f"wrote {args.csv}")
    plot(points, args.out)
    log(f"wrote {args.out}")
    for p in points:
        print(f"{p['label']:>42}: wait {float(p['wait_mean_s']):6.0f} s  in-vehicle "
              f"{float(p['travel_mean_s']):6.0f} s  fleet {float(p['km_total']):8,.0f} km")


if __name__ == "__main__":
    main()
