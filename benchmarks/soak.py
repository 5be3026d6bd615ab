"""Soak: many whole runs in one process, to see that memory does not grow with them.

Runs west-atlanta at 3x ridership with 5 shuttles, every SFL, seeds 0..K-1 (default 20),
through :func:`microtransit.sim.run_scenario` (zone, demand, dispatch, audit: everything a
sweep worker does), and prints the resident memory (VmRSS) after the first and the last run.

    python benchmarks/soak.py --seeds 20
"""

from __future__ import annotations

import argparse
import gc
import time
from pathlib import Path

from microtransit.config import SFLS, Scenario
from microtransit.sim import run_scenario


def rss_mib() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--zone", default="west-atlanta")
    ap.add_argument("--fleet", type=int, default=5)
    ap.add_argument("--ridership", type=int, default=3)
    args = ap.parse_args()
    t0 = time.perf_counter()
    samples: list[tuple[int, str, int, float]] = []
    k = 0
    for sfl in SFLS:
        for seed in range(args.seeds):
            sc = Scenario(zone=args.zone, fleet=args.fleet, sfl=sfl, ridership=args.ridership,
                          seed=seed)
            res = run_scenario(sc)
            assert res.summary["audit"] == "passed"
            del res
            gc.collect()
            k += 1
            samples.append((k, sfl, seed, rss_mib()))
            print(f"run {k:3d} SFL {sfl:>3} seed {seed:2d}: RSS {samples[-1][3]:7.1f} MiB",
                  flush=True)
    first, last = samples[0][3], samples[-1][3]
    peak = max(s[3] for s in samples)
    print(f"{k} runs in {time.perf_counter() - t0:.0f} s; RSS after the first run "
          f"{first:.1f} MiB, after the last {last:.1f} MiB (peak {peak:.1f} MiB)")


if __name__ == "__main__":
    main()
