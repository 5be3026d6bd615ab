"""Column generation against greedy insertion: the same objective, on identical inputs.

Usage::

    python benchmarks/bench_cg_vs_insertion.py                      # every case, both presets
    python benchmarks/bench_cg_vs_insertion.py --skip-nyc           # the four Atlanta days
    python benchmarks/bench_cg_vs_insertion.py --cases nyc-100-II --hours 0.25  # smoke test
    python benchmarks/bench_cg_vs_insertion.py --presets service --cases belvedere-4-III
    python benchmarks/bench_cg_vs_insertion.py --json out.json --markdown out.md

Each case and preset runs two days:

1. **The CG day.** Column generation dispatches; at every epoch a
   :class:`ShadowDispatcher` first hands the very same arguments (the same vehicle
   states and pending list, after the same day's request table and travel-time matrix)
   to a greedy insertion dispatcher, whose answer is recorded and thrown away. The two answers'
   ``stats.objective`` (the Model 1 objective of the returned solution: route costs plus
   the penalties of the pending requests left unserved, under the preset's cost and
   penalty rule) are compared epoch by epoch: their sums, the number of epochs where CG
   is worse than insertion by more than 1e-6 (it should be 0: CG starts from the greedy
   insertion solution), and the mean relative gap ``(insertion - cg) / |insertion|``.
   The comparison uses the epochs where both objectives are finite (a dispatcher that
   had nothing to dispatch or fell back to "keep every plan" reports none).
2. **The insertion day.** Insertion dispatches on its own, for its own day KPIs: from
   the first epoch on, the two days see different states.

KPIs side by side (CG day / insertion day): mean and p95 wait, mean in-vehicle time, fleet
km, empty km, and the wall time of one dispatch call (mean / p95 over the epochs with
something to dispatch; on the CG day the primary's call only, without the shadow's).

Cases (``--cases``): the Atlanta base day 2022-08-31 in belvedere with 4 shuttles and in
west-atlanta with 6, SFL II and III, the default rebalancing; the nyc-midtown morning of
2013-01-03 (06:00-09:00) with 100 shuttles, SFL II, no repositioning
(``RebalanceParams(enabled=False, park="anywhere")``), cut to its first ``--hours``.
Presets (``--presets``): ``paper`` (``DispatchParams()``) and ``service``
(``DispatchParams.from_preset("service")``). An Atlanta day takes seconds; the whole nyc
morning minutes per day and preset.

Progress and any epoch where CG is worse go to stderr; the table to stdout. The exit
status is 1 if some epoch had CG worse than insertion or a run failed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from microtransit.base._atomic import atomic_write_text
from microtransit.base.paths import data_dir
from microtransit.config import DispatchParams, EngineParams, RebalanceParams, Scenario
from microtransit.demand import BASE_DAY, Demand, load_demand
from microtransit.dispatch.types import (
    DayContext,
    Dispatcher,
    DispatchResult,
    VehicleState,
)
from microtransit.sim import make_dispatcher, simulate
from microtransit.sim.run import json_safe
from microtransit.zone import Zone, load_zone

TOL = 1e-6  # CG counts as worse when its objective exceeds insertion's by more than this
NYC_DAY = "2013-01-03"
NYC_START_S = 6 * 3600.0
NYC_END_S = 9 * 3600.0
PRESETS = ("paper", "service")


# ----- the shadow dispatcher ----------------------------------------------------------------
@dataclass(frozen=True)
class EpochRecord:
    """One dispatch call of both dispatchers on the same inputs."""

    t_epoch: float
    primary_objective: float
    shadow_objective: float
    primary_status: str
    shadow_status: str
    primary_s: float  # wall seconds of the primary's dispatch call
    shadow_s: float  # wall seconds of the shadow's dispatch call
    primary_assigned: int  # requests in the result's ``assigned``
    shadow_assigned: int
    pending: int


def _fingerprint(vehicles: Sequence[VehicleState], pending: Sequence[int]) -> tuple[Any, ...]:
    """Everything of the per-epoch inputs a dispatcher could change in place."""
    return (tuple(int(n) for n in pending), tuple(
        (v.vid, v.origin_stop, v.t_ready, v.onboard, v.plan,
         None if v.origin_times is None else np.asarray(v.origin_times).tobytes(),
         tuple(sorted(v.ride_allow.items())), v.movable)
        for v in vehicles))


class ShadowDispatcher:
    """A :class:`Dispatcher` that runs ``shadow`` then ``primary`` on the same arguments
    each epoch, returns the primary's result and records both in :attr:`records`.

    Both are prepared with the same day; the epoch's arguments are passed on as they are
    (the same objects). With ``check_inputs``, a shadow that changes the vehicle states
    or the pending list in place raises, so the primary is known to see what the shadow saw.
    """

    def __init__(self, primary: Dispatcher, shadow: Dispatcher, *,
                 check_inputs: bool = True) -> None:
        self.primary = primary
        self.shadow = shadow
        self.check_inputs = check_inputs
        self.records: list[EpochRecord] = []

    def prepare(self, day: DayContext) -> None:
        self.shadow.prepare(day)
        self.primary.prepare(day)

    def dispatch(
        self,
        *,
        t_epoch: float,
        vehicles: Sequence[VehicleState],
        pending: Sequence[int],
    ) -> DispatchResult:
        before = _fingerprint(vehicles, pending) if self.check_inputs else None
        t0 = time.perf_counter()
        shadow = self.shadow.dispatch(t_epoch=t_epoch, vehicles=vehicles, pending=pending)
        t1 = time.perf_counter()
        if self.check_inputs and _fingerprint(vehicles, pending) != before:
            raise RuntimeError(f"t={t_epoch:.0f}: the shadow dispatcher changed its inputs")
        primary = self.primary.dispatch(t_epoch=t_epoch, vehicles=vehicles, pending=pending)
        t2 = time.perf_counter()
        self.records.append(EpochRecord(
            t_epoch=float(t_epoch),
            primary_objective=float(primary.stats.objective),
            shadow_objective=float(shadow.stats.objective),
            primary_status=str(primary.stats.status), shadow_status=str(shadow.stats.status),
            primary_s=t2 - t1, shadow_s=t1 - t0,
            primary_assigned=len(primary.assigned), shadow_assigned=len(shadow.assigned),
            pending=len(pending)))
        return primary


def compare(records: Sequence[EpochRecord]) -> dict[str, Any]:
    """Per-epoch objective comparison, primary (CG) against shadow (insertion)."""
    both = [r for r in records
            if math.isfinite(r.primary_objective) and math.isfinite(r.shadow_objective)]
    worse = [r for r in both if r.primary_objective > r.shadow_objective + TOL]
    better = [r for r in both if r.primary_objective < r.shadow_objective - TOL]
    gaps = [(r.shadow_objective - r.primary_objective) / max(abs(r.shadow_objective), 1e-9)
            for r in both]
    return {
        "calls": len(records),
        "epochs_compared": len(both),
        "epochs_not_compared": len(records) - len(both),
        "objective_sum_cg": float(sum(r.primary_objective for r in both)),
        "objective_sum_insertion": float(sum(r.shadow_objective for r in both)),
        "epochs_cg_worse": len(worse),
        "epochs_cg_better": len(better),
        "epochs_equal": len(both) - len(worse) - len(better),
        "rel_gap_mean": float(np.mean(gaps)) if gaps else float("nan"),
        "rel_gap_max": float(np.max(gaps)) if gaps else float("nan"),
        "status_cg": _counts(r.primary_status for r in records),
        "status_insertion": _counts(r.shadow_status for r in records),
        "shadow_s_mean": _mean([r.shadow_s for r in records if r.shadow_status != "empty"]),
        "worse": [dataclasses.asdict(r) for r in worse],
    }


def _counts(values: Any) -> dict[str, int]:
    out: dict[str, int] = {}
    for v in values:
        out[v] = out.get(v, 0) + 1
    return dict(sorted(out.items()))


def _mean(values: Sequence[float]) -> float:
    return float(np.mean(values)) if len(values) else 0.0


def _p95(values: Sequence[float]) -> float:
    return float(np.percentile(values, 95)) if len(values) else 0.0


# ----- cases --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    name: str
    zone: str
    fleet: int
    sfl: str
    nyc: bool = False

    @property
    def day(self) -> str:
        return NYC_DAY if self.nyc else BASE_DAY


CASES: dict[str, Case] = {c.name: c for c in (
    Case("belvedere-4-II", "belvedere", 4, "II"),
    Case("belvedere-4-III", "belvedere", 4, "III"),
    Case("west-atlanta-6-II", "west-atlanta", 6, "II"),
    Case("west-atlanta-6-III", "west-atlanta", 6, "III"),
    Case("nyc-100-II", "nyc-midtown", 100, "II", nyc=True),
)}


def preset_params(preset: str) -> DispatchParams:
    return DispatchParams() if preset == "paper" else DispatchParams.from_preset(preset)


def case_scenario(case: Case, preset: str, end_s: float | None) -> Scenario:
    params = preset_params(preset)
    if case.nyc:
        return Scenario(zone=case.zone, day=case.day, fleet=case.fleet,
                        sfl=case.sfl,  # type: ignore[arg-type]
                        service_end_s=NYC_END_S if end_s is None else end_s,
                        dispatch=params, engine=EngineParams.from_preset(preset),
                        rebalance=RebalanceParams(enabled=False, park="anywhere"))
    return Scenario(zone=case.zone, fleet=case.fleet, sfl=case.sfl,  # type: ignore[arg-type]
                    dispatch=params, engine=EngineParams.from_preset(preset))


def nyc_window(demand: Demand, hours: float | None) -> tuple[Demand, float]:
    """The requests of the first ``hours`` of the morning (None = all) and the service end."""
    if hours is None or NYC_START_S + hours * 3600.0 >= NYC_END_S:
        return demand, NYC_END_S
    end = NYC_START_S + hours * 3600.0
    return demand.select(np.flatnonzero(demand.t_request < end)), end


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def day_kpis(summary: dict[str, Any], solve: Sequence[float], wall: float) -> dict[str, Any]:
    return {
        "requests": summary["requests"],
        "wait_mean_s": summary["wait_mean_s"], "wait_p95_s": summary["wait_p95_s"],
        "travel_mean_s": summary["travel_mean_s"], "km_total": summary["km_total"],
        "empty_km": summary["empty_km"],
        "dispatch_s_mean": _mean(solve), "dispatch_s_p95": _p95(solve),
        "dispatch_s_max": float(max(solve, default=0.0)),
        "dispatch_epochs": len(solve), "fallbacks": summary["fallbacks"],
        "wall_s": summary["wall_s"], "wall_simulate_s": wall,
    }


def run_row(zone: Zone, demand: Demand, case: Case, preset: str, end_s: float | None,
            per_epoch: bool) -> dict[str, Any]:
    """The CG day with the insertion shadow, then the insertion day."""
    scenario = case_scenario(case, preset, end_s)
    row: dict[str, Any] = {
        "case": case.name, "zone": case.zone, "day": case.day, "fleet": case.fleet,
        "sfl": case.sfl, "preset": preset, "requests": len(demand.t_request),
        "service_end_s": scenario.service_end_s,
        "rebalance": dataclasses.asdict(scenario.rebalance),
        "dispatch": dataclasses.asdict(scenario.dispatch),
    }
    tag = f"[{case.name} {preset}]"
    try:
        shadow = ShadowDispatcher(make_dispatcher(scenario.replace(dispatcher="cg")),
                                  make_dispatcher(scenario.replace(dispatcher="insertion")))
        t0 = time.perf_counter()
        r_cg = simulate(zone, demand, scenario.replace(dispatcher="cg"), dispatcher=shadow)
        wall_cg = time.perf_counter() - t0
        cmp_ = compare(shadow.records)
        solve_cg = [r.primary_s for r in shadow.records if r.primary_status != "empty"]
        row["comparison"] = cmp_
        row["cg"] = day_kpis(r_cg.summary, solve_cg, wall_cg)
        if per_epoch:
            row["epochs"] = [dataclasses.asdict(r) for r in shadow.records]
        log(f"{tag} CG day in {wall_cg:.1f} s: {cmp_['epochs_compared']} epochs compared, "
            f"CG worse in {cmp_['epochs_cg_worse']}, better in {cmp_['epochs_cg_better']}, "
            f"mean rel gap {cmp_['rel_gap_mean']:.4%}")
        for w in cmp_["worse"]:
            log(f"{tag}   CG WORSE at t={w['t_epoch']:.0f}: cg {w['primary_objective']:.6f} "
                f"({w['primary_status']}) > insertion {w['shadow_objective']:.6f} "
                f"({w['shadow_status']}), pending {w['pending']}")
        t0 = time.perf_counter()
        ins_scenario = scenario.replace(dispatcher="insertion")
        r_ins = simulate(zone, demand, ins_scenario, dispatcher=make_dispatcher(ins_scenario))
        wall_ins = time.perf_counter() - t0
        busy = r_ins.epochs[r_ins.epochs.status != "empty"]
        row["insertion"] = day_kpis(r_ins.summary, busy.solve_s.to_numpy(dtype=float).tolist(),
                                    wall_ins)
        row["insertion"]["objective_sum_own_day"] = float(np.nansum(busy["objective"]))
        log(f"{tag} insertion day in {wall_ins:.1f} s")
    except Exception as exc:
        log(f"{tag} FAILED: {exc}")
        traceback.print_exc(file=sys.stderr)
        row["error"] = f"{type(exc).__name__}: {exc}"
    return row


# ----- output -------------------------------------------------------------------------------
def num(value: float | None, digits: int = 0) -> str:
    if value is None or not math.isfinite(value):
        return "–"
    return f"{value:,.{digits}f}"


def secs(value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return "–"
    return num(value, 3 if value < 0.1 else 2 if value < 1 else 1 if value < 10 else 0)


def objective(value: float) -> str:
    return f"{value:.4g}" if abs(value) >= 1e9 else num(value)


def pair(d: dict[str, Any], key: str, fmt: Any = num) -> str:
    return f"{fmt(d['cg'][key])} / {fmt(d['insertion'][key])}"


HEADER = ("| case | preset | requests | epochs compared | Σ objective cg / insertion (same "
          "inputs) | epochs cg worse | epochs cg better | mean rel. gap | mean wait s | "
          "p95 wait s | mean in-vehicle s | km total | empty km | dispatch mean s | "
          "dispatch p95 s |")


def table_row(d: dict[str, Any]) -> str:
    if "error" in d or "insertion" not in d:
        return f"| {d['case']} | {d['preset']} | failed: {d.get('error', '?')} |" + " |" * 12
    c = d["comparison"]
    return (f"| {d['case']} | {d['preset']} | {d['requests']:,} | {c['epochs_compared']:,} | "
            f"{objective(c['objective_sum_cg'])} / {objective(c['objective_sum_insertion'])} | "
            f"{c['epochs_cg_worse']} | {c['epochs_cg_better']} | {c['rel_gap_mean']:.2%} | "
            f"{pair(d, 'wait_mean_s')} | {pair(d, 'wait_p95_s')} | {pair(d, 'travel_mean_s')} | "
            f"{pair(d, 'km_total')} | {pair(d, 'empty_km')} | {pair(d, 'dispatch_s_mean', secs)} | "
            f"{pair(d, 'dispatch_s_p95', secs)} |")


def markdown(rows: Sequence[dict[str, Any]], hours: float | None) -> str:
    out = [HEADER, "|" + "---|" * 15]
    out += [table_row(d) for d in rows]
    out.append("")
    ok = [d for d in rows if "comparison" in d]
    worse = sum(d["comparison"]["epochs_cg_worse"] for d in ok)
    compared = sum(d["comparison"]["epochs_compared"] for d in ok)
    failed = [d["case"] + " " + d["preset"] for d in rows if "error" in d]
    verdict = "met" if worse == 0 and not failed else "MISSED"
    out.append(f"Check, CG never worse than insertion on the same inputs (tolerance {TOL:g}): "
               f"{verdict}: {worse} of {compared:,} epochs worse over {len(ok)} rows"
               + (f"; failed: {', '.join(failed)}" if failed else "") + ".")
    for d in ok:
        for w in d["comparison"]["worse"]:
            out.append(f"- {d['case']} {d['preset']} t={w['t_epoch']:.0f}: cg "
                       f"{w['primary_objective']:.6f} ({w['primary_status']}) > insertion "
                       f"{w['shadow_objective']:.6f} ({w['shadow_status']})")
    out.append("")
    where = []
    if any(not CASES[d["case"]].nyc for d in rows):
        where.append(f"Atlanta: base day {BASE_DAY}, default rebalancing")
    if any(CASES[d["case"]].nyc for d in rows):
        end = NYC_END_S if hours is None else min(NYC_START_S + hours * 3600.0, NYC_END_S)
        where.append(f"nyc-midtown: {NYC_DAY} 06:00-{clock(end)}, no repositioning, service "
                     "end = window end")
    out.append("Σ objective: per-epoch Model 1 objective (route costs + penalties of the "
               "unserved pending requests, under the preset) summed over the CG day's epochs, "
               "CG's answer and insertion's on the same inputs. Mean rel. gap: mean over those "
               "epochs of (insertion - cg) / |insertion|. KPI cells: CG day / insertion day "
               "(each dispatcher on its own day). Dispatch: wall time of one dispatch call, "
               "over the epochs with something to dispatch (CG day: the CG call only). "
               + "; ".join(where) + ".")
    return "\n".join(out) + "\n"


def clock(t: float) -> str:
    m = round(t / 60.0)
    return f"{m // 60:02d}:{m % 60:02d}"


def write_outputs(args: argparse.Namespace, rows: list[dict[str, Any]]) -> None:
    if args.json:
        doc = {"tolerance": TOL, "hours": args.hours, "rows": rows}
        atomic_write_text(args.json, json.dumps(json_safe(doc), indent=1) + "\n")
    if args.markdown:
        atomic_write_text(args.markdown, markdown(rows, args.hours))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", choices=tuple(CASES), default=None,
                    help="cases to run [default: all]")
    ap.add_argument("--presets", nargs="+", choices=PRESETS, default=list(PRESETS),
                    help="dispatch presets [default: paper service]")
    ap.add_argument("--skip-nyc", action="store_true", help="leave out the nyc-midtown case")
    ap.add_argument("--hours", type=float, default=None,
                    help="nyc-midtown: only the first HOURS of the morning [default: all 3]")
    ap.add_argument("--per-epoch", action="store_true",
                    help="put every epoch's record of the CG day in the JSON")
    ap.add_argument("--json", help="write all rows as JSON here")
    ap.add_argument("--markdown", help="write the table as markdown here")
    ap.add_argument("--data", type=Path, default=None, help="shared data directory")
    args = ap.parse_args()
    if args.hours is not None and not args.hours > 0:
        ap.error("--hours must be positive")
    cases = [CASES[n] for n in (args.cases or CASES)]
    if args.skip_nyc:
        cases = [c for c in cases if not c.nyc]
    data = data_dir(args.data)
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    total = len(cases) * len(args.presets)
    for case in cases:
        zone = load_zone(case.zone, data_dir=data)
        if case.nyc:
            demand, end_s = nyc_window(load_demand(zone, day=case.day, data_dir=data),
                                       args.hours)
        else:
            demand, end_s = load_demand(zone, data_dir=data), None
        for preset in args.presets:
            log(f"run {len(rows) + 1}/{total}: {case.name} {preset} "
                f"({len(demand.t_request):,} requests; {time.perf_counter() - t0:.0f} s so far)")
            rows.append(run_row(zone, demand, case, preset, end_s, args.per_epoch))
            write_outputs(args, rows)  # after every row: a long run keeps what it did
    log(f"all {total} rows in {time.perf_counter() - t0:.0f} s")
    sys.stdout.write(markdown(rows, args.hours))
    bad = any("error" in d or d["comparison"]["epochs_cg_worse"] for d in rows)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
