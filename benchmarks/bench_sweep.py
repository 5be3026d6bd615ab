"""Wall time and peak memory of the paper sweep per executor.

    python benchmarks/bench_sweep.py [--executors serial,process,dask] [--workers 2]
                                     [--seeds 10] [--out DIR] [--data DIR]

Each executor sweeps into a fresh directory under --out (default: a temporary one); the
peak resident memory reported is the largest of this process and its (waited-for)
children, from getrusage (Dask workers are children of the nanny processes, which are
children of this one).
"""

from __future__ import annotations

import argparse
import resource
import shutil
import tempfile
import time
from pathlib import Path

from microtransit.experiments import make_executor, paper_grid, run_sweep


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--executors", default="serial,process,dask")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--data", type=Path, default=None)
    args = ap.parse_args()
    grid = paper_grid(args.seeds)
    base = args.out or Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    for name in args.executors.split(","):
        root = base / name
        shutil.rmtree(root, ignore_errors=True)
        ex = make_executor(name, workers=args.workers)
        t0 = time.perf_counter()
        res = run_sweep(grid, root, executor=ex, data_dir=args.data)
        wall = time.perf_counter() - t0
        self_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        child_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        print(f"{name:8s} runs={len(grid)} done={res.done} failed={res.failed} "
              f"wall={wall:.1f}s peak_rss_self={self_mb:.0f}MB peak_rss_child={child_mb:.0f}MB")


if __name__ == "__main__":
    main()
