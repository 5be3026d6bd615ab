"""Time zone building and cached loading (targets: build < 60 s, load < 1 s).

Run: ``python benchmarks/bench_zone.py [--data DIR] [--repeat N]``. Uses a temporary cache
directory so the figures do not depend on (or disturb) the user's cache.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--data", default=None)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as cache:
        os.environ["MICROTRANSIT_CACHE"] = cache
        from microtransit.zone import ZONE_NAMES, cache_path, load_zone

        print(f"{'zone':<14}{'stops':>6}{'build s':>10}{'load s (best)':>15}{'bundle MB':>11}")
        for name in ZONE_NAMES:
            t0 = time.perf_counter()
            zone = load_zone(name, data_dir=args.data, rebuild=True)
            build = time.perf_counter() - t0
            loads = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                load_zone(name, data_dir=args.data)
                loads.append(time.perf_counter() - t0)
            size = cache_path(name, data_dir=args.data).stat().st_size / 1e6
            print(f"{name:<14}{zone.n_stops:>6}{build:>10.2f}{min(loads):>15.3f}{size:>11.1f}")


if __name__ == "__main__":
    main()
