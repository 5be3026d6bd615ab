"""Our rows of the peer comparison tables: nyc-midtown mornings against FleetPy.

Usage::

    python benchmarks/bench_peer.py                        # 100 and 50 shuttles, 4 rows each
    python benchmarks/bench_peer.py --fleets 100 --rows cg-service insertion-service
    python benchmarks/bench_peer.py --hours 0.33 --fleets 100 --rows cg-service  # smoke test
    python benchmarks/bench_peer.py --reassign always      # override every row's reassign
    python benchmarks/bench_peer.py --all-days             # service rows, 3 mornings, 100
    python benchmarks/bench_peer.py --json out.json --markdown out.md
    python benchmarks/bench_peer.py --fleets 100 --rows cg-service insertion-service \
        --max-wait 600                                     # promises: rejection, served KPIs
    python benchmarks/bench_peer.py --fleets 100 --rows insertion-service cg-service \
        --quote at-request [--max-wait 600]                # quotes at the first decision

The case: the morning of 2013-01-03 (06:00-09:00, 3,192 requests, file
taxiDataDAR_manhattan_midtown_2_0.csv) on the 168-stop nyc-midtown matrix, SFL II,
no repositioning (``RebalanceParams(enabled=False, park="anywhere")``: an idle shuttle
waits where it became idle, as FleetPy without a repositioning module), capacity 6, 30 s
dwell, ride at most max(2 x direct, direct + 600 s). Rows (``--rows``): ``cg-paper`` and
``insertion-paper`` (``DispatchParams()``, the paper's RTDARS), ``cg-service`` and
``insertion-service`` (``DispatchParams.from_preset("service")``).

The FleetPy rows (batch insertion re-optimizing every 30 s, same matrix and rules) were
measured outside this repository; they are constants here. "Decision" is the wall time of
one dispatch call (``epochs.solve_s``): mean / p95 / max over the epochs with something
to dispatch (status not "empty"); the JSON also has the max over all epochs. "Wall" is
the wall time of the simulation (``summary["wall_s"]``, what ``microtransit run``
reports: the epoch loop, without loading and without the output audit); the JSON also
has ``wall_simulate_s``, the whole ``simulate`` call with tables and audit.

A check line per target says met / missed with the numbers. The targets are for the
whole morning of 2013-01-03; on a shorter window (``--hours``) or another day the lines
are printed but marked as not comparable. Progress goes to stderr; the tables to stdout.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import operator
import os
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from microtransit.base._atomic import atomic_write_text
from microtransit.base.paths import data_dir
from microtransit.config import DispatchParams, EngineParams, RebalanceParams, Scenario
from microtransit.demand import Demand, load_demand, nyc_trip_files
from microtransit.sim import simulate
from microtransit.sim.run import json_safe
from microtransit.zone import Zone, load_zone

ZONE = "nyc-midtown"
PEER_DAY = "2013-01-03"
START_S = 6 * 3600.0
END_S = 9 * 3600.0
FULL_HOURS = (END_S - START_S) / 3600.0

#: row name -> (dispatcher, preset)
ROWS: dict[str, tuple[str, str]] = {
    "cg-paper": ("cg", "paper"),
    "insertion-paper": ("insertion", "paper"),
    "cg-service": ("cg", "service"),
    "insertion-service": ("insertion", "service"),
}
SERVICE_ROWS = ("cg-service", "insertion-service")
DISPATCHER_NAME = {"cg": "column generation", "insertion": "insertion"}

PEER_LABEL = "FleetPy batch insertion, 30 s (measured outside this repository, same rules)"
#: FleetPy on the 2013-01-03 morning, measured outside this repository (None = not measured)
PEER: dict[int, dict[str, float | None]] = {
    100: {"wait_mean_s": 228.0, "wait_p95_s": 464.0, "travel_mean_s": 394.0,
          "km_total": 3543.0, "empty_km": 1199.0, "decision_mean_s": 0.32,
          "decision_p95_s": 0.80, "decision_max_s": None, "wall_s": 197.0},
    50: {"wait_mean_s": 631.0, "wait_p95_s": 1509.0, "travel_mean_s": 438.0,
         "km_total": 3149.0, "empty_km": None, "decision_mean_s": None,
         "decision_p95_s": None, "decision_max_s": None, "wall_s": None},
}

OPS: dict[str, Callable[[float, float], bool]] = {"<": operator.lt, "<=": operator.le}


@dataclasses.dataclass(frozen=True)
class Target:
    key: str
    op: str
    value: float
    label: str
    unit: str


TARGETS: dict[int, tuple[Target, ...]] = {
    100: (
        Target("wait_mean_s", "<", 228.0, "mean wait", "s"),
        Target("wait_p95_s", "<", 464.0, "p95 wait", "s"),
        Target("travel_mean_s", "<", 394.0, "mean in-vehicle", "s"),
        Target("km_total", "<=", 3543.0, "fleet km", "km"),
        Target("decision_p95_s", "<", 0.8, "decision p95", "s"),
        Target("wall_s", "<", 100.0, "wall", "s"),
    ),
    50: (
        Target("wait_mean_s", "<", 631.0, "mean wait", "s"),
        Target("wait_p95_s", "<", 1509.0, "p95 wait", "s"),
        Target("km_total", "<=", 3149.0, "fleet km", "km"),
        Target("decision_max_all_s", "<", 30.0, "every epoch's decision", "s"),
    ),
}


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def clock(t: float) -> str:
    m = round(t / 60.0)
    return f"{m // 60:02d}:{m % 60:02d}"


def window(demand: Demand, hours: float | None) -> tuple[Demand, float]:
    """The requests of the first ``hours`` of the morning (None = all) and the service end."""
    if hours is None or hours >= FULL_HOURS:
        return demand, END_S
    end = START_S + hours * 3600.0
    return demand.select(np.flatnonzero(demand.t_request < end)), end


def row_params(preset: str, reassign: str | None, max_wait_s: float = 0.0,
               quote: str = "none") -> tuple[DispatchParams, EngineParams]:
    engine = EngineParams.from_preset(preset)
    if reassign is not None:
        engine = dataclasses.replace(engine, reassign=reassign)  # type: ignore[arg-type]
    return DispatchParams.from_preset(preset, max_wait_s=max_wait_s, quote=quote), engine


def row_label(name: str, reassign: str | None, max_wait_s: float = 0.0,
              quote: str = "none") -> str:
    dispatcher, preset = ROWS[name]
    label = f"microtransit {DISPATCHER_NAME[dispatcher]}, {preset} preset"
    label += f", reassign {reassign}" if reassign is not None else ""
    label += f", quote {quote}" if quote != "none" else ""
    return label + (f", max wait {max_wait_s:g} s" if max_wait_s > 0 else "")


def run_row(zone: Zone, demand: Demand, *, name: str, day: str, fleet: int, sfl: str,
            hours: float | None, reassign: str | None, max_wait_s: float = 0.0,
            quote: str = "none") -> dict[str, Any]:
    """Simulate one row and return its numbers (or its error)."""
    dispatcher, preset = ROWS[name]
    sub, end = window(demand, hours)
    params, engine = row_params(preset, reassign, max_wait_s, quote)
    scenario = Scenario(zone=ZONE, day=day, fleet=fleet, sfl=sfl,  # type: ignore[arg-type]
                        dispatcher=dispatcher,  # type: ignore[arg-type]
                        service_end_s=end, dispatch=params, engine=engine,
                        rebalance=RebalanceParams(enabled=False, park="anywhere"))
    row: dict[str, Any] = {
        "row": name, "label": row_label(name, reassign, max_wait_s, quote), "day": day,
        "fleet": fleet, "max_wait_s": max_wait_s, "quote": quote,
        "sfl": sfl, "dispatcher": dispatcher, "preset": preset,
        "hours": FULL_HOURS if hours is None else min(hours, FULL_HOURS),
        "service_end_s": end, "requests": len(sub.t_request),
        "dispatch": dataclasses.asdict(params), "engine": dataclasses.asdict(engine),
    }
    tag = f"[{name} fleet {fleet} {day}]"
    log(f"{tag} start: {row['requests']} requests, 06:00-{clock(end)}, SFL {sfl}, "
        f"reassign {engine.reassign}")
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    last = [START_S]

    def progress(t: float) -> None:
        if t - last[0] >= 1800.0:
            last[0] = t
            log(f"{tag}   {clock(t)} simulated, {time.perf_counter() - t0:.0f} s wall")

    try:
        r = simulate(zone, sub, scenario, progress=progress)
    except Exception as exc:
        log(f"{tag} FAILED after {time.perf_counter() - t0:.0f} s: {exc}")
        traceback.print_exc(file=sys.stderr)
        row["error"] = f"{type(exc).__name__}: {exc}"
        return row
    wall_simulate = time.perf_counter() - t0
    cpu_simulate = time.process_time() - cpu0
    s = r.summary
    busy = r.epochs[r.epochs.status != "empty"]
    solve = busy.solve_s.to_numpy(dtype=float)
    row.update({
        "wait_mean_s": s["wait_mean_s"], "wait_p95_s": s["wait_p95_s"],
        "travel_mean_s": s["travel_mean_s"], "km_total": s["km_total"],
        "empty_km": s["empty_km"],
        "decision_mean_s": float(solve.mean()) if len(solve) else 0.0,
        "decision_p95_s": float(np.percentile(solve, 95)) if len(solve) else 0.0,
        "decision_max_s": float(solve.max()) if len(solve) else 0.0,
        "decision_max_all_s": float(r.epochs.solve_s.max()) if len(r.epochs) else 0.0,
        "epochs": len(r.epochs), "dispatch_epochs": len(busy),
        "epochs_over_30s": int((r.epochs.solve_s >= 30.0).sum()),
        "status": {str(k): int(v) for k, v in busy.status.value_counts().items()},
        "fallbacks": s["fallbacks"], "wall_s": s["wall_s"], "wall_simulate_s": wall_simulate,
        "cpu_simulate_s": cpu_simulate, "day_end_s": s["day_end_s"],
        "requests_served": s["requests_served"], "rejected_rate": s["rejected_rate"],
        "requests_rejected": s["requests_rejected"], "promises_late": s["promises_late"],
        # with quotes: pickups a later plan moved within the window, quote plans kept
        **{k: s[k] for k in ("pickups_moved_from_quote", "pickup_shift_from_quote_mean_s",
                             "quote_kept_epochs") if k in s},
        "load_average_1min": os.getloadavg()[0],
    })
    log(f"{tag} done in {wall_simulate:.0f} s: wait {row['wait_mean_s']:.0f} s "
        f"(p95 {row['wait_p95_s']:.0f}), in-vehicle {row['travel_mean_s']:.0f} s, "
        f"{row['km_total']:,.0f} km ({row['empty_km']:,.0f} empty), decision "
        f"{row['decision_mean_s']:.2f} / {row['decision_p95_s']:.2f} / "
        f"{row['decision_max_s']:.2f} s, fallbacks {row['fallbacks']}, rejected "
        f"{100 * row['rejected_rate']:.1f}%, CPU {cpu_simulate:.0f} s")
    return row


# ----- markdown ----------------------------------------------------------------------------
def fmt(value: float | None, unit: str = "", digits: int = 0) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{value:,.{digits}f}{' ' + unit if unit else ''}"


def seconds(value: float | None) -> str:
    """A duration with the digits it needs: 0.004 s, 0.32 s, 4.1 s, 197 s."""
    if value is None or not math.isfinite(value):
        return "–"
    return fmt(value, digits=3 if value < 0.1 else 2 if value < 1 else 1 if value < 10 else 0)


def decision_cell(d: dict[str, Any]) -> str:
    parts = [d.get(k) for k in ("decision_mean_s", "decision_p95_s", "decision_max_s")]
    if all(p is None for p in parts):
        return "–"
    return " / ".join(seconds(p) for p in parts) + " s"


def table_row(label: str, d: dict[str, Any]) -> str:
    if "error" in d:
        return f"| {label} | failed: {d['error']} | | | | | | |"
    return (f"| {label} | {fmt(d.get('wait_mean_s'), 's')} | {fmt(d.get('wait_p95_s'), 's')} | "
            f"{fmt(d.get('travel_mean_s'), 's')} | {fmt(d.get('km_total'))} | "
            f"{fmt(d.get('empty_km'))} | {decision_cell(d)} | {wall_cell(d.get('wall_s'))} |")


def wall_cell(value: float | None) -> str:
    return "–" if value is None else seconds(value) + " s"


def show(value: float, unit: str) -> str:
    return f"{seconds(value)} s" if unit == "s" else fmt(value, unit)


def comparable(rows: list[dict[str, Any]]) -> bool:
    return all(r["day"] == PEER_DAY and r["hours"] >= FULL_HOURS and r["sfl"] == "II"
               for r in rows)


def check_lines(fleet: int, rows: list[dict[str, Any]]) -> list[str]:
    """One line per target of this fleet size: each row's number and met / missed."""
    targets = TARGETS.get(fleet, ())
    ok_rows = [r for r in rows if "error" not in r]
    if not targets or not rows:
        return []
    note = "" if comparable(rows) else \
        " (not comparable: the targets are for the whole 2013-01-03 morning at SFL II)"
    lines = [f"Checks, {fleet} shuttles{note}:", ""]
    for tg in targets:
        parts = []
        for r in ok_rows:
            v = float(r[tg.key])
            verdict = "met" if OPS[tg.op](v, tg.value) else "missed"
            parts.append(f"{r['row']} {show(v, tg.unit)} {verdict}")
        parts += [f"{r['row']} failed" for r in rows if "error" in r]
        lines.append(f"- {tg.label} {tg.op} {show(tg.value, tg.unit)}: " + "; ".join(parts))
    return lines


def markdown(rows: list[dict[str, Any]]) -> str:
    out: list[str] = []
    groups: dict[tuple[str, int], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["day"], r["fleet"]), []).append(r)
    for (day, fleet), group in groups.items():
        hours = group[0]["hours"]
        end = clock(group[0]["service_end_s"])
        out.append(f"### {day}, 06:00-{end} ({hours:g} h, {group[0]['requests']:,} requests), "
                   f"{fleet} shuttles, SFL {group[0]['sfl']}, no repositioning")
        out.append("")
        out.append(f"| {fleet} shuttles | mean wait | p95 wait | mean in-vehicle | fleet km | "
                   "empty km | decision mean / p95 / max | wall |")
        out.append("|---|---|---|---|---|---|---|---|")
        if day == PEER_DAY and fleet in PEER:
            out.append(table_row(PEER_LABEL, PEER[fleet]))
        for r in group:
            out.append(table_row(r["label"], r))
        out.append("")
        if day == PEER_DAY:
            lines = check_lines(fleet, group)
            if lines:
                out += [*lines, ""]
    out.append("Decision: wall time of one dispatch call, over the epochs with requests to "
               "dispatch. Wall: the simulation's epoch loop (summary wall_s). FleetPy: "
               "measured outside this repository, same matrix and rules (capacity 6, 30 s "
               "boarding, ride <= max(2 x direct, direct + 600 s), no repositioning).")
    return "\n".join(out) + "\n"


def write_outputs(args: argparse.Namespace, rows: list[dict[str, Any]]) -> None:
    if args.json:
        doc = {"zone": ZONE, "rebalance": {"enabled": False, "park": "anywhere"},
               "peer": {"label": PEER_LABEL, "day": PEER_DAY, "rows": PEER},
               "targets": {f: [dataclasses.asdict(t) for t in ts] for f, ts in TARGETS.items()},
               "rows": rows}
        atomic_write_text(args.json, json.dumps(json_safe(doc), indent=1) + "\n")
    if args.markdown:
        atomic_write_text(args.markdown, markdown(rows))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fleets", type=int, nargs="+", default=None,
                    help="fleet sizes [default: 100 50; --all-days: 100]")
    ap.add_argument("--day", default=PEER_DAY, help=f"the morning [default: {PEER_DAY}]")
    ap.add_argument("--rows", nargs="+", choices=tuple(ROWS), default=None,
                    help="rows to run [default: all four; --all-days: the service rows]")
    ap.add_argument("--hours", type=float, default=None,
                    help="only the first HOURS of the morning (smoke tests) [default: all 3]")
    ap.add_argument("--sfl", default="II", choices=("I", "II", "III", "IV"))
    ap.add_argument("--reassign", default=None, choices=("never", "sav", "always"),
                    help="override every row's reassign setting")
    ap.add_argument("--all-days", action="store_true",
                    help="the service rows at 100 shuttles on each of the three mornings")
    ap.add_argument("--max-wait", type=float, default=0.0,
                    help="every row promises a pickup within this many seconds or rejects "
                         "(dispatch.max_wait_s) [default: 0, no promise]")
    ap.add_argument("--quote", default="none", choices=("none", "at-request"),
                    help="quote each request at its first decision (dispatch.quote) "
                         "[default: none]")
    ap.add_argument("--json", help="write all rows as JSON here")
    ap.add_argument("--markdown", help="write the tables and checks as markdown here")
    ap.add_argument("--data", type=Path, default=None, help="shared data directory")
    args = ap.parse_args()
    if args.hours is not None and not args.hours > 0:
        ap.error("--hours must be positive")
    rows_wanted = args.rows or (list(SERVICE_ROWS) if args.all_days else list(ROWS))
    fleets = args.fleets or ([100] if args.all_days else [100, 50])
    data = data_dir(args.data)
    days = list(nyc_trip_files(data)) if args.all_days else [args.day]

    zone = load_zone(ZONE, data_dir=data)
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    total = len(days) * len(fleets) * len(rows_wanted)
    for day in days:
        demand = load_demand(zone, day=day, data_dir=data)
        for fleet in fleets:
            for name in rows_wanted:
                log(f"run {len(rows) + 1}/{total} ({time.perf_counter() - t0:.0f} s so far)")
                rows.append(run_row(zone, demand, name=name, day=day, fleet=fleet,
                                    sfl=args.sfl, hours=args.hours, reassign=args.reassign,
                                    max_wait_s=args.max_wait, quote=args.quote))
                write_outputs(args, rows)  # after every row: a long run keeps what it did
    log(f"all {total} runs in {time.perf_counter() - t0:.0f} s")
    sys.stdout.write(markdown(rows))


if __name__ == "__main__":
    main()
