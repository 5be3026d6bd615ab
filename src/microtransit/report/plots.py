"""Figures in the style of the paper's Section 4. Each function draws the table it is given
(from :mod:`microtransit.report.tables`) and computes nothing.

Figures are built on :class:`matplotlib.figure.Figure` directly (no pyplot, no global
backend state); :func:`save` writes a PNG through the Agg canvas.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from microtransit.base._atomic import atomic_write
from microtransit.config import SFLS
from microtransit.paper import MAX_KM_PER_SHUTTLE

ZONE_TITLES = {"belvedere": "Belvedere", "west-atlanta": "West Atlanta"}
FLEET_MARKERS = ("o", "s", "^", "D", "v")
SFL_COLORS = {"I": "#1f77b4", "II": "#ff7f0e", "III": "#2ca02c", "IV": "#d62728"}
RIDERSHIP_LABELS = {1: "base (1x)", 2: "2x", 3: "3x"}


def zone_title(zone: str) -> str:
    """The zone's name in figure titles (``west-atlanta`` -> ``West Atlanta``)."""
    return ZONE_TITLES.get(zone, zone)


def new_figure(width: float = 6.4, height: float = 4.2) -> Figure:
    """An empty figure of ``width`` x ``height`` inches on its own Agg canvas (no pyplot)."""
    fig = Figure(figsize=(width, height), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def fleet_label(fleet: int) -> str:
    """``"3 shuttles"``: a fleet size as a legend or title says it."""
    return f"{fleet} shuttle" + ("" if int(fleet) == 1 else "s")


def save(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG atomically (temporary name, then rename)."""
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"))


def plot_by_sfl(
    stats: pd.DataFrame, zone: str, *, metric: str = "wait", ridership: int = 1,
    ax: Axes | None = None,
) -> Axes:
    """Average wait (or travel) time per trip across SFLs, one series per fleet size:
    dots are means, bars one (pooled trip-level) standard deviation; minutes.

    ``stats`` is :func:`~microtransit.report.tables.scenario_stats`; ``metric`` is
    ``"wait"`` or ``"travel"``.
    """
    ax = ax or new_figure().add_subplot()
    z = stats[(stats["zone"] == zone) & (stats["ridership"] == ridership)]
    fleets = sorted(z["fleet"].unique())
    width = 0.6 / max(1, len(fleets))
    for i, fleet in enumerate(fleets):
        g = z[z["fleet"] == fleet].sort_values("sfl")
        x = np.array([SFLS.index(str(s)) for s in g["sfl"]]) + (i - (len(fleets) - 1) / 2) * width
        sd_col = f"{metric}_pooled_sd_s" if f"{metric}_pooled_sd_s" in g else f"{metric}_sd_s"
        ax.errorbar(x, g[f"{metric}_mean_s"] / 60, yerr=g[sd_col] / 60, fmt=FLEET_MARKERS[i % 5],
                    capsize=3, label=fleet_label(fleet))
    ax.set_xticks(range(len(SFLS)), [f"SFL {s}" for s in SFLS])
    word = "waiting" if metric == "wait" else "travel"
    ax.set_ylabel(f"average {word} time per trip (min)")
    ax.set_title(f"{zone_title(zone)}: {word} time, {RIDERSHIP_LABELS.get(ridership, ridership)}")
    ax.set_ylim(bottom=0)
    ax.grid(axis="y", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:  # nothing plotted (a one-run sweep): no legend
        ax.legend(title="fleet", fontsize="small")
    return ax


def plot_wait_by_ridership(
    stats: pd.DataFrame, zone: str, sfl: str, *, ax: Axes | None = None
) -> Axes:
    """Average waiting time per trip across ridership levels for one SFL, one series per
    fleet size (dots = means, bars = 1 sd); minutes."""
    ax = ax or new_figure().add_subplot()
    z = stats[(stats["zone"] == zone) & (stats["sfl"] == sfl)]
    fleets = sorted(z["fleet"].unique())
    width = 0.6 / max(1, len(fleets))
    for i, fleet in enumerate(fleets):
        g = z[z["fleet"] == fleet].sort_values("ridership")
        x = g["ridership"].to_numpy(dtype=float) + (i - (len(fleets) - 1) / 2) * width
        sd_col = "wait_pooled_sd_s" if "wait_pooled_sd_s" in g else "wait_sd_s"
        ax.errorbar(x, g["wait_mean_s"] / 60, yerr=g[sd_col] / 60, fmt=FLEET_MARKERS[i % 5],
                    capsize=3, label=fleet_label(fleet))
    rids = sorted(int(r) for r in z["ridership"].unique())
    ax.set_xticks(rids, [RIDERSHIP_LABELS.get(r, str(r)) for r in rids])
    ax.set_xlabel("ridership")
    ax.set_ylabel("average waiting time per trip (min)")
    ax.set_title(f"{zone_title(zone)}: SFL {sfl}")
    ax.set_ylim(bottom=0)
    ax.grid(axis="y", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:  # nothing plotted (a one-run sweep): no legend
        ax.legend(title="fleet", fontsize="small")
    return ax


def plot_km_per_shuttle(km: pd.DataFrame, zone: str, *, fig: Figure | None = None,
                        limit_km: float = MAX_KM_PER_SHUTTLE) -> Figure:
    """Distance driven by each shuttle in a day: one panel per SFL, x = fleet size and
    ridership, one point per shuttle (and per seed); the dashed line marks ``limit_km``.

    ``km`` is :func:`~microtransit.report.tables.km_per_vehicle`.
    """
    fig = fig or new_figure(10, 6.5)
    z = km[km["zone"] == zone]
    axes = fig.subplots(2, 2, sharey=True).ravel()
    fleets = sorted(z["fleet"].unique())
    rids = sorted(z["ridership"].unique())
    combos = [(f, r) for f in fleets for r in rids]
    rng = np.random.default_rng(0)  # jitter only: fixed, so the figure is reproducible
    for ax, sfl in zip(axes, SFLS, strict=True):
        g = z[z["sfl"] == sfl]
        for j, (f, r) in enumerate(combos):
            pts = g[(g["fleet"] == f) & (g["ridership"] == r)]["km"].to_numpy()
            x = j + rng.uniform(-0.18, 0.18, size=len(pts))
            ax.scatter(x, pts, s=12, alpha=0.6, color=f"C{fleets.index(f)}",
                       label=fleet_label(f) if r == rids[0] else None)
        ax.axhline(limit_km, color="grey", ls="--", lw=1)
        ax.set_xticks(range(len(combos)), [f"{f}\n{r}x" for f, r in combos], fontsize=7)
        ax.set_title(f"SFL {sfl}")
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("km per shuttle")
    axes[2].set_ylabel("km per shuttle")
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize="small")
    fig.suptitle(f"Distance traveled by each shuttle in {zone_title(zone)} "
                 "(x: fleet size / ridership)")
    return fig


def plot_ridesharing(stats: pd.DataFrame, zone: str, *, fig: Figure | None = None) -> Figure:
    """Ridesharing rate (share of fleet km with more than one request on board), one panel
    per fleet size, x = ridership, one series per SFL; dots are the mean over seeds, bars
    one standard deviation over seeds where there are several (a 95% CI of two or three
    seeds spans most of the axis)."""
    z = stats[stats["zone"] == zone]
    fleets = sorted(z["fleet"].unique())
    fig = fig or new_figure(4 * max(1, len(fleets)), 3.6)
    axes = np.atleast_1d(fig.subplots(1, max(1, len(fleets)), sharey=True))
    for ax, fleet in zip(axes, fleets, strict=False):
        g = z[z["fleet"] == fleet]
        for k, sfl in enumerate(SFLS):
            s = g[g["sfl"] == sfl].sort_values("ridership")
            if s.empty:
                continue
            x = s["ridership"].to_numpy(dtype=float) + (k - 1.5) * 0.12
            sd = (s["ridesharing_rate_seed_sd"].fillna(0) * 100
                  if "ridesharing_rate_seed_sd" in s else None)
            ax.errorbar(x, s["ridesharing_rate"] * 100, yerr=sd, fmt="o-", ms=4, capsize=2,
                        color=SFL_COLORS[sfl], label=f"SFL {sfl}")
        rids = sorted(int(r) for r in g["ridership"].unique())
        ax.set_xticks(rids, [RIDERSHIP_LABELS.get(r, str(r)) for r in rids])
        ax.set_title(f"{zone_title(zone)}, {fleet_label(fleet)}")
        ax.grid(axis="y", alpha=0.3)
        ax.set_ylim(bottom=0)
    axes[0].set_ylabel("ridesharing rate (% of km)")
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize="small")
    return fig
