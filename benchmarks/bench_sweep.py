"""Wall time, CPU time and peak memory of the paper sweep per executor, and a digest of its
results.

    python benchmarks/bench_sweep.py [--executors serial,process,dask] [--workers 2]
                                     [--seeds 10] [--out DIR] [--data DIR]
                                     [--scheduler tcp://HOST:PORT] [--every K]

Each executor sweeps into a fresh directory under --out (default: a temporary one,
removed afterwards). Printed per executor: wall time; CPU time (user + system) of this
process and of its waited-for children (pool workers; LocalCluster nannies and their
workers), or with --scheduler of the cluster's worker processes (read through the
scheduler before and after); the load average before and after; peak resident memory
(getrusage); and a digest of every result (each run's summary without its timing fields,
its tables without their timing column, its config): equal digests mean identical
results. ``--every K`` takes every K-th run of the grid (a sample that keeps its mix of
zones, fleets, SFLs and ridership levels, for a machine too busy for the whole grid).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import pandas as pd

from microtransit.experiments import ResultStore, make_executor, paper_grid, run_sweep
from microtransit.experiments.store import comparable

# timing columns of the run tables: compute time, not results
TIMING_COLUMNS = {"solve_s"}


def results_digest(root: Path) -> str:
    """sha256 over every finished run: comparable summary, tables (minus timing), config."""
    store = ResultStore(root)
    h = hashlib.sha256()
    for key, summary in store.summaries():
        h.update(key.encode())
        h.update(json.dumps(comparable(summary), sort_keys=True).encode())
        for p in sorted((store.runs_dir / key).glob("*.parquet")):
            df = pd.read_parquet(p)
            df = df.drop(columns=[c for c in df.columns if c in TIMING_COLUMNS])
            h.update(p.name.encode())
            h.update(pd.util.hash_pandas_object(df, index=True).to_numpy().tobytes())
            h.update(repr(list(df.columns)).encode() + repr(list(df.dtypes)).encode())
        h.update((store.runs_dir / key / "config.toml").read_bytes())
    return h.hexdigest()[:16]


def _cluster_cpu_s(scheduler: str) -> float:
    """CPU seconds used so far by the worker processes of the cluster at ``scheduler``."""
    from distributed import Client

    def cpu() -> float:
        import psutil

        t = psutil.Process().cpu_times()
        return float(t.user + t.system)

    with Client(scheduler, timeout=30) as client:
        return float(sum(client.run(cpu).values()))


def _cpu_s() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def measure(name: str, grid: list[Any], root: Path, *, workers: int, data: Path | None,
            scheduler: str | None) -> dict[str, Any]:
    """Run one sweep into ``root`` (which must not exist: nothing is removed but what this
    script made) and return its measurements."""
    if root.exists():
        raise SystemExit(f"{root} exists: give --out a new directory (nothing is replaced)")
    ex = make_executor(name, workers=workers, scheduler=scheduler)
    load0 = os.getloadavg()[0]
    cluster0 = _cluster_cpu_s(scheduler) if scheduler else 0.0
    cpu0 = _cpu_s()
    t0 = time.perf_counter()
    res = run_sweep(grid, root, executor=ex, data_dir=data)
    wall = time.perf_counter() - t0
    cpu = _cpu_s() - cpu0 + (_cluster_cpu_s(scheduler) - cluster0 if scheduler else 0.0)
    return {
        "executor": name + (" (cluster)" if scheduler else ""),
        "workers": ex.workers, "runs": len(grid), "done": res.done, "failed": res.failed,
        "wall_s": round(wall, 1), "cpu_s": round(cpu, 1),
        "load_before": round(load0, 2), "load_after": round(os.getloadavg()[0], 2),
        "peak_rss_self_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
        "peak_rss_child_mb": round(
            resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024),
        "digest": results_digest(root),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--executors", default="serial,process,dask")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--data", type=Path, default=None)
    ap.add_argument("--scheduler", default=None,
                    help="an existing Dask cluster (with --executors dask)")
    ap.add_argument("--every", type=int, default=1, help="every K-th run of the grid")
    args = ap.parse_args()
    grid = paper_grid(args.seeds)[::args.every]
    for name in args.executors.split(","):
        if args.out is not None and (args.out / name).exists():
            raise SystemExit(f"{args.out / name} exists: give --out a new directory "
                             "(nothing is replaced)")
    base = args.out or Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    try:
        for name in args.executors.split(","):
            row = measure(name, grid, base / name, workers=args.workers, data=args.data,
                          scheduler=args.scheduler)
            print(json.dumps(row), flush=True)
    finally:
        if args.out is None:  # the temporary directory this script made
            shutil.rmtree(base, ignore_errors=True)


if __name__ == "__main__":
    main()
