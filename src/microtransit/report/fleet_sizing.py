"""The fleet plan's one-page report: ``plan.html`` with its chart (docs/experiments.md,
"Fleet planning"). It draws what :func:`~microtransit.experiments.fleet_sizing.plan_fleets`
found; it computes nothing."""

from __future__ import annotations

import base64
import html
import io
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from microtransit.config import SFLS
from microtransit.paper import DAILY_SERVICE_HOURS
from microtransit.report.html import CSS
from microtransit.report.plots import SFL_COLORS, new_figure, zone_title

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from microtransit.experiments.fleet_sizing import Evaluation, Plan


# the seeds behind a point: open rings beside it, so the point does not hide them
SEED_DX = 0.14
SEED_STYLE: dict[str, Any] = {"marker": "o", "ls": "none", "ms": 4.5, "mfc": "white",
                              "mew": 1.0, "alpha": 0.9, "zorder": 4}


def plan_chart_png(plan: Plan) -> bytes:
    """:func:`plan_chart` as PNG bytes."""
    buf = io.BytesIO()
    plan_chart(plan).savefig(buf, format="png")
    return buf.getvalue()


def plan_chart(plan: Plan) -> Figure:
    """KPI against fleet per SFL (every evaluated fleet), with the target line; where a
    point stands for several seeds (SFL I), each seed is an open ring beside it."""
    fig = new_figure(7.0, 3.8)
    ax = fig.add_subplot()
    target_min = plan.target.minutes
    values = [target_min]
    offsets: dict[str, float] = {s: (i - 1.5) * 0.06 for i, s in enumerate(SFLS)}
    for p in plan.sfls:
        if not p.evaluations:
            continue
        color = SFL_COLORS.get(p.sfl, "#555")
        x = np.array([e.fleet for e in p.evaluations], dtype=float) + offsets[p.sfl]
        y = np.array([e.value_s / 60 for e in p.evaluations])
        values += list(y)
        ax.plot(x, y, "-o", color=color, ms=5, lw=1.2, label=f"SFL {p.sfl}")
        if len(p.evaluations[0].values_s) > 1:  # the seeds behind SFL I's points
            for k, (xi, e) in enumerate(zip(x, p.evaluations, strict=True)):
                seeds = np.array(e.values_s) / 60
                ax.plot(np.full(len(seeds), xi + SEED_DX), seeds, color=color,
                        mec=color, label=f"SFL {p.sfl}: each seed" if k == 0 else None,
                        **SEED_STYLE)
                values += list(seeds)
        found = p.found
        if found is not None:
            ax.plot([found.fleet + offsets[p.sfl]], [found.value_s / 60], "*", color=color,
                    ms=15, mec="k", mew=0.6, zorder=5)
    ax.axhline(target_min, color="k", ls="--", lw=1)
    ax.annotate(f"target {target_min:g} min", (0.0, target_min), xycoords=("axes fraction",
                "data"), xytext=(4, 4), textcoords="offset points", ha="left", fontsize=8)
    finite = [v for v in values if v > 0 and math.isfinite(v)]
    if finite and max(finite) / min(finite) > 20:
        ax.set_yscale("log")
    ax.set_xlabel("fleet (shuttles)")
    ax.set_ylabel(f"{plan.target.metric_label} (min)")
    ax.xaxis.get_major_locator().set_params(integer=True)  # type: ignore[call-arg]
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncols=5, loc="lower center", bbox_to_anchor=(0.5, 1.0),
              frameon=False)
    return fig


def plan_html(plan: Plan) -> str:
    """plan.html: one self-contained page (CSS and chart inline, no network)."""
    t = plan.target
    sc = plan.base
    demand = (f"request file {html.escape(Path(sc.requests_file).name)}" if sc.requests_file
              else f"base day x{sc.ridership}")
    any_eval = next((e for p in plan.sfls for e in p.evaluations), None)
    counts = ("" if any_eval is None else
              f"<p>{any_eval.requests} requests, {any_eval.users:g} users in the day.</p>")
    over = (f"on every one of {plan.seeds} seeds" if t.over == "every" else
            f"on the mean over {plan.seeds} seeds")
    over += " (SFL I; SFLs II-IV are deterministic: one run)"
    bound = f"{t.metric_label} &le; {t.minutes:g} min"
    head = ("<tr><th>SFL</th><th>fleet found</th>"
            f"<th>{t.metric_label} (min)</th><th>fleet one smaller</th>"
            f"<th>its {t.metric_label} (min)</th><th>users</th>"
            + "".join(f"<th>$/user at ${h}/h</th>" for h in plan.hourly)
            + "<th>fleets evaluated</th><th>runs</th></tr>")
    rows = []
    for p in plan.sfls:
        found, below = p.found, p.below
        at_max = p.at(plan.max_fleet)
        fleet = (str(p.fleet) if p.fleet is not None
                 else f"<span class='miss'>not met up to {plan.max_fleet}"
                 + (f" ({at_max.value_s / 60:.2f} min there)" if at_max else "") + "</span>")
        below_fleet = ("-" if p.fleet is None else "none (1 meets)" if p.fleet == 1
                       else str(p.fleet - 1))
        cells = [f"SFL {p.sfl}", fleet, _fmt(_minutes(found)), below_fleet,
                 _fmt(_minutes(below)), _fmt(None if found is None else found.users, "{:g}")]
        cells += [_fmt(p.cost_per_user(h), "{:.2f}") for h in plan.hourly]
        cells += [" ".join(str(e.fleet) for e in p.evaluations), str(p.runs)]
        rows.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    table = f"<table class='plan'>{head}{''.join(rows)}</table>"
    savings = _savings_html(plan)
    chart = base64.b64encode(plan_chart_png(plan)).decode()
    title = f"Fleet plan: {html.escape(zone_title(sc.zone))}, {demand}"
    body = (
        f"{counts}<p>Target: <b>{bound}</b> {over}. For each shuttle functionality level (SFL) the "
        f"smallest fleet of at most {plan.max_fleet} that meets it; the fleet one smaller was "
        "simulated too and misses it. Dispatcher "
        f"<code>{html.escape(sc.dispatcher)}</code>, preset "
        f"<code>{html.escape(sc.dispatch.preset)}</code>, service "
        f"{_clock(sc.service_window[0])}-{_clock(sc.service_window[1])}.</p>{table}{savings}"
        f"<figure class='wide'><img alt='KPI against fleet' src='data:image/png;base64,{chart}'>"
        f"<figcaption>{html.escape(t.metric_label)} against fleet for every evaluated "
        f"fleet (SFL I: the {'worst' if t.over == 'every' else 'mean'} of the seeds, small "
        "rings the seeds); stars: the fleets found.</figcaption></figure>"
        f"<p class='note'>Cost per user = hourly cost x {DAILY_SERVICE_HOURS} h x fleet / users "
        "(the paper's Sec. 4.8, labour assumed equal across SFLs; $35-$50/h is its estimate "
        "for six-seat minivans). The search assumes one more shuttle never breaks a met "
        "target (docs/experiments.md, \"Fleet planning\"). "
        f"{plan.simulated} runs simulated, {plan.reused} reused from an earlier plan, "
        f"{plan.wall_s:.0f} s.</p>")
    css = CSS + (".plan td:first-child{text-align:left;white-space:nowrap}.miss{color:#a94442}"
                 "body{max-width:1000px}.note{font-size:13px;color:#444}"
                 "table.plan{font-size:14px}")
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{title}</title>"
            f"<style>{css}</style></head><body><h1>{title}</h1>{body}</body></html>")


def _savings_html(plan: Plan) -> str:
    """One sentence per level against the first level planned: what automation saves."""
    first = plan.sfls[0]
    if first.fleet is None or len(plan.sfls) < 2 or not plan.hourly:
        return ""
    h = plan.hourly[0]
    items = []
    for p in plan.sfls[1:]:
        if p.fleet is None:
            continue
        saved = first.cost_per_user(h) - p.cost_per_user(h)
        diff = first.fleet - p.fleet
        if diff == 0:
            items.append(f"<li>SFL {p.sfl}: the same {p.fleet} shuttles, no saving</li>")
            continue
        what = f"{diff} fewer" if diff > 0 else f"{-diff} more"
        items.append(f"<li>SFL {p.sfl}: {p.fleet} shuttles instead of {first.fleet} ({what}): "
                     f"${abs(saved):.2f} per user {'less' if saved > 0 else 'more'} at "
                     f"${h}/h</li>")
    if not items:
        return ""
    return f"<p>Against SFL {first.sfl}:</p><ul>{''.join(items)}</ul>"


def _fmt(value: float | None, spec: str = "{:.2f}") -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) \
        else spec.format(value)


def _clock(t: float) -> str:
    h, rem = divmod(int(t), 3600)
    return f"{h:02d}:{rem // 60:02d}"


def _minutes(e: Evaluation | None) -> float | None:
    return None if e is None else e.value_s / 60
