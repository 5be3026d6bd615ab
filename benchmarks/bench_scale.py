"""City scale: the nyc-midtown morning at 1x/100, 1x/50, 3x/300 and 10x/1,000 shuttles (issue 18).

Usage::

    python benchmarks/bench_scale.py --out bench-scale            # the whole table
    python benchmarks/bench_scale.py --cases 10x --minutes 30     # the first 30 min only
    python benchmarks/bench_scale.py --cases 1x,3x --dispatchers cg --sfl II
    python benchmarks/bench_scale.py --cases 10x --set dispatch.pricing.vehicles_per_request=4

Each case runs the service preset (docs/dispatch.md), ``--rebalance R`` (default ``stay``:
no repositioning, as the earlier tables; ``paper``: the paper's MPC rebalancing, the
``microtransit run`` default) and one SFL on a ``K``-times morning of ``microtransit demand
nyc-midtown --scale K`` (docs/demand.md; seed ``--demand-seed``), in a fresh process so that
its peak resident memory is its own. ``--minutes M`` keeps the requests of the first ``M``
minutes and ends service there (the vehicles still deliver everyone on board). Writes
``OUT.csv`` and ``OUT.md``: KPIs (mean / p95 wait, mean in-vehicle time, km, km per request,
the summed epoch objective, and the day's cost: the objective's weights applied to what
happened, ``wait_weight`` x every rider's wait + ``ride_weight`` x every ride +
``drive_weight`` x every second the fleet drove), the decision time per dispatching epoch
(mean, p95, max; wall clock, and CPU time, which a shared machine's load inflates much
less), the rebalancing decision's CPU time per epoch that has one (mean, p95, max), the wall
and CPU time of the simulation, the peak RSS of the process, and the machine's 1-minute load
average at the end of the case (2 cores: above 2, other jobs were competing). ``--keep DIR``
also writes each case's trips and legs tables to ``DIR`` (Parquet; never over an existing
file).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

#: The cases of the issue's target table: name -> (demand multiple K, shuttles); "1x50" is
#: the saturated case (the 1x morning with half the fleet).
CASES: dict[str, tuple[int, int]] = {"1x": (1, 100), "1x50": (1, 50), "3x": (3, 300),
                                     "10x": (10, 1000), "10x-thin": (10, 100)}
#: Cases whose morning is the K-times one thinned to 1/n of its requests (drawn without
#: replacement, seeded by ``--thin-seed``): "10x-thin" is 1x demand made the way the 10x
#: morning is (docs/dispatch.md "Service at scale, measured on equal terms").
THINNED: dict[str, int] = {"10x-thin": 10}
START_S = 6 * 3600.0
COLUMNS = ("case", "scale", "fleet", "sfl", "dispatcher", "minutes", "settings", "requests",
           "wait_mean_s", "wait_p95_s", "ride_mean_s", "km_total", "km_per_request",
           "objective_sum", "day_cost", "drive_h", "unserved", "epochs", "decision_mean_s",
           "decision_p95_s",
           "decision_max_s", "decision_cpu_mean_s", "decision_cpu_p95_s", "decision_cpu_max_s",
           "rebalance", "rebalance_cpu_mean_s", "rebalance_cpu_p95_s", "rebalance_cpu_max_s",
           "wall_s", "cpu_s", "peak_rss_mb", "load_avg")


def parse_setting(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` with a dotted scenario key (``dispatch.time_limit_s=3600``,
    ``dispatch.pricing.vehicles_per_request=4``); the value read as a TOML value (a bare
    word as a string)."""
    key, _, raw = text.partition("=")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.strip(), value


class CpuTimed:
    """A dispatcher wrapped to record each epoch's CPU seconds (``time.process_time``) and
    status: on a shared machine the wall-clock decision time (the epochs table's
    ``solve_s``) grows with the other jobs' load, the CPU time much less."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.cpu_s: list[float] = []
        self.status: list[str] = []

    def prepare(self, day: Any) -> None:
        self.inner.prepare(day)

    def dispatch(self, **epoch: Any) -> Any:
        c0 = time.process_time() + self._workers_cpu()
        result = self.inner.dispatch(**epoch)
        self.cpu_s.append(time.process_time() + self._workers_cpu() - c0)
        self.status.append(result.stats.status)
        return result

    def _workers_cpu(self) -> float:
        """The CPU seconds of the dispatcher's pricing workers so far, if it has any
        (``[dispatch.pricing] processes``), from Linux's /proc: their time is the
        decision's too."""
        workers = getattr(self.inner, "_workers", None)
        total = 0.0
        for proc in getattr(workers, "procs", ()):
            try:
                fields = Path(f"/proc/{proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            except (OSError, IndexError):
                continue
            total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        return total


class CpuTimedRebalancer:
    """A rebalancer wrapped to record each call's CPU seconds."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.cpu_s: list[float] = []

    def rebalance(self, **epoch: Any) -> Any:
        c0 = time.process_time()
        targets = self.inner.rebalance(**epoch)
        self.cpu_s.append(time.process_time() - c0)
        return targets


def _stats(values: list[float] | Any) -> tuple[float, float, float]:
    """Mean, p95 and max (zeros for none)."""
    import numpy as np

    a = np.asarray(values, dtype=float)
    if not len(a):
        return 0.0, 0.0, 0.0
    return float(a.mean()), float(np.percentile(a, 95)), float(a.max())


def day_cost(trips: Any, legs: Any, dispatch: Any) -> tuple[float, float, int]:
    """The objective's weights applied to the day as it happened: ``wait_weight`` x the
    served riders' waits + ``ride_weight`` x their rides + ``drive_weight`` x the seconds the
    fleet drove (service and relocation legs: what the day cost, while each epoch's
    objective counts the plans of that epoch). Returns the cost, the hours driven and the
    requests not served (whose cost it does not hold)."""
    served = trips[trips.status == "served"]
    wait = float((served.t_pickup - served.t_request).sum())
    ride = float((served.t_dropoff - served.t_pickup).sum())
    drive = float((legs.t_arrive - legs.t_depart).sum())
    cost = dispatch.wait_weight * wait + dispatch.ride_weight * ride + dispatch.drive_weight * drive
    return cost, drive / 3600.0, int(len(trips) - len(served))


def run_one(case: str, sfl: str, dispatcher: str, minutes: float | None, demand_seed: int,
            settings: list[str], rebalance: str = "stay",
            keep: Path | None = None, thin_seed: int = 0) -> dict[str, Any]:
    """One case in this process; returns its row (and writes its trips and legs to
    ``keep``, when given)."""
    import numpy as np

    from microtransit.config import Scenario, rebalance_overrides
    from microtransit.control.registry import make_rebalancer
    from microtransit.demand.city_scale import nyc_scaled_morning
    from microtransit.dispatch.registry import make_dispatcher
    from microtransit.sim import simulate
    from microtransit.zone import load_zone

    scale, fleet = CASES[case]
    zone = load_zone("nyc-midtown")
    demand = nyc_scaled_morning(zone, scale, seed=demand_seed)
    if case in THINNED:
        n_kept = len(demand) // THINNED[case]
        pick = np.random.default_rng(1000 + thin_seed).choice(len(demand), n_kept, replace=False)
        demand = demand.select(np.sort(pick))
    end = None
    if minutes is not None:
        end = START_S + minutes * 60.0
        demand = demand.select(np.flatnonzero(demand.t_request < end))
    overrides: dict[str, Any] = {
        "zone": "nyc-midtown", "fleet": fleet, "sfl": sfl, "dispatcher": dispatcher,
        "dispatch.preset": "service", **rebalance_overrides(rebalance)}
    if end is not None:
        overrides["service_end_s"] = end
    overrides.update(parse_setting(s) for s in settings)
    scenario = Scenario().with_overrides(overrides)
    timed = CpuTimed(make_dispatcher(scenario))
    balancer = CpuTimedRebalancer(make_rebalancer(scenario))
    t0, c0 = time.perf_counter(), time.process_time()
    r = simulate(zone, demand, scenario, dispatcher=timed, rebalancer=balancer)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    s = r.summary
    e = r.epochs[r.epochs.status != "empty"]
    solve = e.solve_s.to_numpy(dtype=float)
    busy = np.asarray([c for c, st in zip(timed.cpu_s, timed.status, strict=True)
                       if st != "empty"])
    cost, drive_h, unserved = day_cost(r.trips, r.legs, scenario.dispatch)
    if keep is not None:
        for name, table in (("trips", r.trips), ("legs", r.legs)):
            path = keep / f"{case}-{sfl}-{dispatcher}-{name}.parquet"
            with open(path, "xb") as fh:  # "x": never over a file already there
                table.to_parquet(fh)
    return {
        "case": case, "scale": scale, "fleet": fleet, "sfl": sfl, "dispatcher": dispatcher,
        "minutes": minutes if minutes is not None else 180, "settings": " ".join(settings),
        "requests": s["requests"],
        "wait_mean_s": s["wait_mean_s"], "wait_p95_s": s["wait_p95_s"],
        "ride_mean_s": s["travel_mean_s"], "km_total": s["km_total"],
        "km_per_request": s["km_total"] / max(1, s["requests"]),
        "objective_sum": float(e["objective"].sum()), "day_cost": cost, "drive_h": drive_h,
        "unserved": unserved, "epochs": len(e),
        "decision_mean_s": float(solve.mean()) if len(solve) else 0.0,
        "decision_p95_s": float(np.percentile(solve, 95)) if len(solve) else 0.0,
        "decision_max_s": float(solve.max()) if len(solve) else 0.0,
        "decision_cpu_mean_s": float(busy.mean()) if len(busy) else 0.0,
        "decision_cpu_p95_s": float(np.percentile(busy, 95)) if len(busy) else 0.0,
        "decision_cpu_max_s": float(busy.max()) if len(busy) else 0.0,
        "rebalance": rebalance,
        **dict(zip(("rebalance_cpu_mean_s", "rebalance_cpu_p95_s", "rebalance_cpu_max_s"),
                   _stats(balancer.cpu_s), strict=True)),
        "wall_s": wall, "cpu_s": cpu, "load_avg": os.getloadavg()[0],
        # Linux reports ru_maxrss in KiB
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def markdown(rows: list[dict[str, Any]]) -> str:
    """The rows as a Markdown table (times in s, RSS in MB)."""
    head = ("case", "shuttles", "SFL", "dispatcher", "min", "settings", "requests",
            "wait mean / p95 (s)", "ride mean (s)", "km", "km/req", "objective", "day cost",
            "decision mean / p95 / max (s)", "decision CPU mean / p95 / max (s)",
            "rebalance", "rebalancing CPU mean / p95 / max (s)", "wall (s)",
            "CPU (s)", "peak RSS (MB)", "load")
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        out.append("| " + " | ".join([
            r["case"], f"{r['fleet']:,}", r["sfl"], r["dispatcher"], f"{r['minutes']:g}",
            r["settings"] or "-", f"{r['requests']:,}",
            f"{r['wait_mean_s']:.1f} / {r['wait_p95_s']:.1f}", f"{r['ride_mean_s']:.1f}",
            f"{r['km_total']:,.0f}", f"{r['km_per_request']:.3f}", f"{r['objective_sum']:,.0f}",
            f"{r['day_cost']:,.0f}" if "day_cost" in r else "-",
            f"{r['decision_mean_s']:.3f} / {r['decision_p95_s']:.3f} / "
            f"{r['decision_max_s']:.3f}",
            f"{r['decision_cpu_mean_s']:.3f} / {r['decision_cpu_p95_s']:.3f} / "
            f"{r['decision_cpu_max_s']:.3f}", r.get("rebalance", "stay"),
            f"{r.get('rebalance_cpu_mean_s', 0.0):.3f} / {r.get('rebalance_cpu_p95_s', 0.0):.3f}"
            f" / {r.get('rebalance_cpu_max_s', 0.0):.3f}",
            f"{r['wall_s']:.1f}", f"{r['cpu_s']:.1f}", f"{r['peak_rss_mb']:,.0f}",
            f"{r['load_avg']:.1f}"]) + " |")
    return "\n".join(out) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default="1x,1x50,3x,10x",
                    help="comma list of 1x, 1x50, 3x, 10x, 10x-thin (the 10x morning thinned "
                         "to a tenth, 100 shuttles)")
    ap.add_argument("--dispatchers", default="insertion,cg", help="comma list")
    ap.add_argument("--sfl", default="II,III", help="comma list of SFLs")
    ap.add_argument("--minutes", type=float, default=None,
                    help="simulate only the first M minutes of the morning")
    ap.add_argument("--demand-seed", type=int, default=0)
    ap.add_argument("--thin-seed", type=int, default=0,
                    help="which requests a thinned case (10x-thin) keeps")
    ap.add_argument("--rebalance", default="stay", choices=("stay", "paper", "parked-aware", "off"),
                    help="as microtransit run --rebalance (default stay: no repositioning)")
    ap.add_argument("--set", dest="settings", action="append", default=[],
                    metavar="KEY=VALUE",
                    help="a scenario setting by dotted key, e.g. dispatch.time_limit_s=3600")
    ap.add_argument("--timeout", type=float, default=3600.0, help="per case, seconds")
    ap.add_argument("--out", type=Path, default=Path("bench-scale"),
                    help="writes OUT.csv and OUT.md")
    ap.add_argument("--keep", type=Path, default=None, metavar="DIR",
                    help="also write each case's trips and legs (Parquet) into DIR")
    ap.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:  # a child: one case, its row as JSON on stdout
        row = run_one(args.cases, args.sfl, args.dispatchers, args.minutes, args.demand_seed,
                      args.settings, args.rebalance, args.keep, args.thin_seed)
        print(json.dumps(row))
        return
    # the table is rewritten after every case, so it must be this run's own file
    for path in (args.out.with_suffix(".csv"), args.out.with_suffix(".md")):
        if path.exists():
            ap.error(f"{path} exists: give another --out")
    if args.keep is not None and not args.keep.is_dir():
        ap.error(f"--keep {args.keep}: not a directory")
    rows: list[dict[str, Any]] = []
    for case in args.cases.split(","):
        if case not in CASES:
            ap.error(f"unknown case {case!r} (known: {', '.join(CASES)})")
        for sfl in args.sfl.split(","):
            for dispatcher in args.dispatchers.split(","):
                cmd = [sys.executable, __file__, "--one", "--cases", case, "--sfl", sfl,
                       "--dispatchers", dispatcher, "--demand-seed", str(args.demand_seed),
                       "--rebalance", args.rebalance, "--thin-seed", str(args.thin_seed)]
                if args.keep is not None:
                    cmd += ["--keep", str(args.keep)]
                if args.minutes is not None:
                    cmd += ["--minutes", str(args.minutes)]
                for s in args.settings:
                    cmd += ["--set", s]
                print(f"{case} SFL {sfl} {dispatcher} ...", file=sys.stderr, flush=True)
                proc = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout,
                                      check=False)
                if proc.returncode != 0:
                    sys.stderr.write(proc.stderr)
                    raise SystemExit(f"case {case} SFL {sfl} {dispatcher} failed")
                row = json.loads(proc.stdout.strip().splitlines()[-1])
                print(f"  wall {row['wall_s']:.1f} s, decision p95 {row['decision_p95_s']:.3f}"
                      f" s, peak RSS {row['peak_rss_mb']:.0f} MB", file=sys.stderr, flush=True)
                rows.append(row)
                # written after every case: a long table keeps what it has measured
                with open(args.out.with_suffix(".csv"), "w", newline="") as fh:
                    w = csv.DictWriter(fh, fieldnames=COLUMNS)
                    w.writeheader()
                    w.writerows(rows)
                args.out.with_suffix(".md").write_text(markdown(rows))
    print(markdown(rows))


if __name__ == "__main__":
    main()
