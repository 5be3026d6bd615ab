"""Make the demand figures of docs/demand.md and print the numbers quoted there.

Run from the repository root: ``python docs/make_demand_figures.py [--data DIR]``.
Needs the shared data (the study zones are built from it).
"""

from __future__ import annotations

import argparse
import datetime as dt
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from microtransit.base.paths import data_dir
from microtransit.demand import (
    default_response_times,
    load_demand,
    nyc_requests,
    nyc_trip_files,
    synthetic_history,
)
from microtransit.demand.response import default_response_fit
from microtransit.zone import load_zone

FIG = Path(__file__).resolve().parent / "figures"
ZONES = ("belvedere", "west-atlanta")
COLOURS = ("#4c72b0", "#dd8452", "#55a868")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", type=Path, default=None)
    data = data_dir(ap.parse_args().data)
    FIG.mkdir(parents=True, exist_ok=True)

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    hours = np.arange(6, 19)
    daily = {}
    for ax, name in zip(axes[:2], ZONES, strict=True):
        zone = load_zone(name, data_dir=data)
        hist = synthetic_history(zone, seed=0)
        daily[name] = hist.groupby("day").size()
        for k, level in enumerate((1, 2, 3)):
            d = load_demand(zone, ridership=level, history=hist)
            s = d.summary()
            print(f"{name} x{level}: {s['trips']} trips, {s['users']} users, "
                  f"{s['station_trips']} station / {s['direct_trips']} direct, "
                  f"{len(set(d.source_day))} days, riders {s['distinct_riders']}")
            ax.bar(hours + (k - 1) * 0.28, d.trips_per_hour(start_h=6, end_h=19), width=0.28,
                   color=COLOURS[k], label=f"{level}x: {s['trips']} trips, {s['users']} users")
        ax.set_title(f"{name}, 2022-08-31 (synthetic)")
        ax.set_xticks(hours, [f"{h}" for h in hours])
        ax.set_xlabel("hour of request")
        ax.set_ylabel("requests")
        ax.legend(frameon=False, fontsize=8)
    nyc = load_zone("nyc-midtown", data_dir=data)
    ax = axes[2]
    bins = np.arange(6 * 3600, 9 * 3600 + 1, 900)
    for k, (day, f) in enumerate(nyc_trip_files(data).items()):
        d, st = nyc_requests(nyc, data, day_file=f)
        print(f"nyc-midtown {day} ({f.name}): {st.trips} trips, kept {st.kept}, dropped same "
              f"stop {st.dropped_same_stop}, outside service {st.dropped_outside_service}, "
              f"walk median {st.walk_median_m:.1f} m p95 {st.walk_p95_m:.1f} m max "
              f"{st.walk_max_m:.1f} m, mapped end = source node {st.same_as_source_node:.3f}")
        counts, _ = np.histogram(d.t_request, bins=bins)
        ax.stairs(counts, bins / 3600, color=COLOURS[k], lw=1.5,
                  label=f"{day}: {d.n_requests} requests")
    ax.set_title("nyc-midtown, per 15 min (data end 08:56)")
    ax.set_xlabel("hour of request")
    ax.set_ylabel("requests per 15 min")
    ax.legend(frameon=False, fontsize=8)
    fig.tight_layout()
    fig.savefig(FIG / "demand_requests_per_hour.png", dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(11, 3.6))
    for k, name in enumerate(ZONES):
        s = daily[name]
        x = [dt.date.fromisoformat(d) for d in s.index]
        ax.plot(x, s.to_numpy(), marker="o", ms=3, color=COLOURS[k], label=name)
        ax.annotate(f"base day {s.iloc[-1]}", (x[-1], s.iloc[-1]), textcoords="offset points",
                    xytext=(-70, 6), fontsize=8, color=COLOURS[k])
    ax.set_ylim(0, 1.2 * max(float(s.max()) for s in daily.values()))
    ax.set_title("Synthetic phase-2 history: trips per weekday (seed 0)")
    ax.set_ylabel("trips")
    ax.legend(frameon=False)
    fig.autofmt_xdate()
    fig.tight_layout()
    fig.savefig(FIG / "demand_history_daily.png", dpi=120)
    plt.close(fig)

    r = default_response_times()
    fit = default_response_fit()
    print(f"response times: n={fit.n} mu={fit.mu:.6f} sigma={fit.sigma:.6f} raw mean "
          f"{fit.raw_mean_s:.3f} raw median {fit.raw_median_s:.1f} -> mean {fit.mean_s:.4f} "
          f"median {fit.median_s:.1f} max {fit.max_s:.0f}; share <= 60 s "
          f"{np.mean(r <= 60):.3f}; p90 {np.percentile(r, 90):.0f}")
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.hist(r, bins=np.arange(0, 305, 5), color="#8172b3", alpha=0.8,
            label=f"default set D ({len(r)} values)")
    ax.axvline(r.mean(), color="k", ls="--", label=f"mean {r.mean():.2f} s")
    ax.axvline(np.median(r), color="#c44e52", ls="-", label=f"median {np.median(r):.0f} s")
    xs = np.linspace(0.5, 300, 600)
    from scipy.stats import norm
    pdf = norm.pdf((np.log(xs) - fit.mu) / fit.sigma) / (xs * fit.sigma)
    pdf /= norm.cdf((np.log(300) - fit.mu) / fit.sigma)
    ax.plot(xs, pdf * len(r) * 5, color="#555555", lw=1,
            label=f"truncated lognormal mu={fit.mu:.3f}, sigma={fit.sigma:.3f}")
    ax.set_xlabel("driver response time (s), threshold 300 s")
    ax.set_ylabel("count per 5 s")
    ax.set_title("Driver response times (fitted to the paper's mean 43.14 s, median 18 s)")
    ax.legend(frameon=False, fontsize=8)
    fig.tight_layout()
    fig.savefig(FIG / "demand_response_times.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
