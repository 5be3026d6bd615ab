"""Build the report of a sweep directory: tables (CSV), figures (PNG), a map and one
self-contained ``report.html`` (figures and map embedded: it renders with no network and
no file beside it; docs/experiments.md, "The report")."""

from __future__ import annotations

import base64
import datetime as dt
import html
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from microtransit.base._atomic import atomic_write, atomic_write_text
from microtransit.base.outputs import check_output_dir, output_dir
from microtransit.config import Scenario
from microtransit.errors import InputError, MicrotransitError
from microtransit.experiments.results import LeftOut, warn_left_out
from microtransit.experiments.store import ResultStore, run_key
from microtransit.paper import COST_TABLES, DAILY_SERVICE_HOURS, EMPTY_KM_TABLE, ZONES
from microtransit.report import plots
from microtransit.report.findings import Finding, check_findings
from microtransit.report.maps import write_tracks_map
from microtransit.report.tables import (
    add_variant,
    empty_km_table,
    km_per_vehicle,
    paper_cost_table,
    paper_empty_km_table,
    primary_variant,
    request_group_table,
    scenario_stats,
    status_table,
    sweep_cost_table,
    vehicle_type_table,
    waits_table,
)
from microtransit.zone import Zone, load_zone

log = logging.getLogger("microtransit")

ZONE_ORDER = ZONES


@dataclass
class Report:
    """What :func:`build_report` wrote."""

    html: Path
    figures: list[Path] = field(default_factory=list)
    tables: list[Path] = field(default_factory=list)
    map: Path | None = None
    findings: list[Finding] = field(default_factory=list)

    def moved(self, old: Path, new: Path) -> Report:
        """The same report with its paths under ``old`` now under ``new``."""
        def at(p: Path) -> Path:
            return new / p.relative_to(old)

        return Report(at(self.html), [at(p) for p in self.figures],
                      [at(p) for p in self.tables], None if self.map is None else at(self.map),
                      self.findings)


def _zones(stats: pd.DataFrame) -> list[str]:
    present = set(stats["zone"])
    return [z for z in ZONE_ORDER if z in present] + sorted(present - set(ZONE_ORDER))


def pooled_wait_p95(store: ResultStore, runs: pd.DataFrame) -> dict[tuple[str, int], float]:
    """95th percentile wait (min) over all trips of every SFL and fleet, per zone and
    ridership, using seed 0 of each scenario (so SFL I is not weighted by its seeds);
    a (zone, ridership) whose runs lack trips tables is left out."""
    out: dict[tuple[str, int], float] = {}
    for (zone, rid), g in runs[runs["seed"] == 0].groupby(["zone", "ridership"]):
        waits = []
        for key in g["key"]:
            path = store.runs_dir / key / "trips.parquet"
            if not path.is_file():
                break
            t = pd.read_parquet(path, columns=["t_request", "t_pickup"])
            waits.append((t["t_pickup"] - t["t_request"]).to_numpy(dtype=float))
        else:
            if waits:
                out[(str(zone), int(rid))] = float(np.percentile(np.concatenate(waits), 95) / 60)
    return out


def choose_map_run(runs: pd.DataFrame, store: ResultStore) -> str | None:
    """The run to map: Belvedere, 4 shuttles, SFL III, base ridership, seed 0 when present
    (the pilot's fleet, automated), else the first run with a legs table."""
    prefs = runs[(runs["zone"] == "belvedere") & (runs["fleet"] == 4) & (runs["sfl"] == "III")
                 & (runs["ridership"] == 1) & (runs["seed"] == 0)]
    for key in [*prefs["key"], *runs["key"]]:
        if (store.runs_dir / key / "legs.parquet").is_file():
            return str(key)
    return None


def build_report(sweep_dir: str | Path, *, out_dir: str | Path | None = None,
                 map_run: str | None = None) -> Report:
    """Tables, figures, map and ``report.html`` for the sweep in ``sweep_dir``.

    Parameters
    ----------
    sweep_dir
        A directory written by :func:`microtransit.experiments.run_sweep`.
    out_dir
        Where to write (default ``sweep_dir/report``).
    map_run
        The run key (directory name under ``runs/``) to map; default
        :func:`choose_map_run`.

    Raises
    ------
    InputError
        If the sweep has no finished run, or ``map_run`` is not one of them.
    """
    store = ResultStore(sweep_dir)
    if not store.root.is_dir():
        raise InputError("no such sweep directory", file=store.root)
    if not store.runs_dir.is_dir():
        raise InputError("not a sweep directory (no runs/ in it)", file=store.root)
    if map_run is not None and not (store.runs_dir / map_run).is_dir():
        raise InputError("no such run in the sweep", file=store.runs_dir, field=map_run)
    # every input read before anything is written; a run whose summary or tables fail
    # their checks is left out with a warning (microtransit.experiments.results)
    summaries, left_out = store.load_results(warn=False)
    bad_map = next((lo for lo in left_out if lo.key == map_run), None)
    if bad_map is not None:
        raise InputError(f"left out of the results: {bad_map.reason}", file=store.runs_dir,
                         field=bad_map.key)
    warn_left_out(left_out)
    store.read_grid()  # a damaged sweep.json is refused now, not after the figures
    final = Path(out_dir) if out_dir is not None else store.root / "report"
    # a report is made from its sweep alone, so an earlier one is replaced without --force
    # (never a directory holding anything else: microtransit.base.outputs)
    check_output_dir(final, "report", force=True)
    with output_dir(final, "report", force=True) as tmp:
        report = _write_report(store, summaries, tmp, map_run, left_out)
    log.info("report written to %s", final / "report.html")
    return report.moved(tmp, final)


def _write_report(store: ResultStore, summaries: pd.DataFrame, out: Path,
                  map_run: str | None, left_out: Sequence[LeftOut] = ()) -> Report:
    """Write the report into ``out`` (a fresh directory)."""
    (out / "figures").mkdir(parents=True, exist_ok=True)
    (out / "tables").mkdir(parents=True, exist_ok=True)
    runs = add_variant(summaries)
    variant = primary_variant(runs)
    main = runs[runs["variant"] == variant]
    stats = scenario_stats(main)
    km = km_per_vehicle(main)
    zones = _zones(stats)
    report = Report(html=out / "report.html")
    sections: list[str] = []

    # --- findings ------------------------------------------------------------------------
    report.findings = check_findings(stats, km, pooled_p95_min=pooled_wait_p95(store, main))
    sections.append(_findings_html(report.findings))

    # --- figures -------------------------------------------------------------------------
    figs: list[tuple[str, Path]] = []
    for zone in zones:
        t = plots.zone_title(zone)
        for metric in ("wait", "travel"):
            fig = plots.new_figure()
            plots.plot_by_sfl(stats, zone, metric=metric, ridership=1, ax=fig.add_subplot())
            figs.append((f"{t}: average {metric} time per trip across SFLs, base ridership",
                         plots.save(fig, out / "figures" / f"{metric}_by_sfl_{zone}.png")))
        for sfl in ("I", "III"):
            fig = plots.new_figure()
            plots.plot_wait_by_ridership(stats, zone, sfl, ax=fig.add_subplot())
            name = f"wait_by_ridership_{zone}_{sfl}.png"
            figs.append((f"{t}: average waiting time across ridership levels, SFL {sfl}",
                         plots.save(fig, out / "figures" / name)))
        figs.append((f"{t}: distance traveled by each shuttle",
                     plots.save(plots.plot_km_per_shuttle(km, zone),
                                out / "figures" / f"km_per_shuttle_{zone}.png")))
        figs.append((f"{t}: ridesharing rates",
                     plots.save(plots.plot_ridesharing(stats, zone),
                                out / "figures" / f"ridesharing_{zone}.png")))
    report.figures = [p for _, p in figs]
    sections.append(_figures_html(figs, out))

    # --- tables --------------------------------------------------------------------------
    parts = ['<h2 id="tables">Tables</h2>']
    for zone in zones:
        t = plots.zone_title(zone)
        ours = empty_km_table(stats, zone, with_ci=True)
        report.tables.append(
            _csv(empty_km_table(stats, zone), out / "tables" / f"empty_km_{zone}.csv"))
        paper = zone in EMPTY_KM_TABLE
        number = f" (paper table {EMPTY_KM_TABLE[zone]})" if paper else ""
        parts.append(f"<h3>{t}: total empty km{number}</h3>")
        parts.append("<p>Ours (SFL I: mean ± 95% CI over seeds):</p>" + _table_html(ours))
        if paper:
            parts.append("<p>Paper:</p>" + _table_html(paper_empty_km_table(zone)))
        cost = sweep_cost_table(stats, zone)
        report.tables.append(_csv(cost, out / "tables" / f"cost_per_user_{zone}.csv"))
        users = ", ".join(f"{r}x: {u:g}" for r, u in
                          stats[stats["zone"] == zone].groupby("ridership")["users"].mean().items())
        nums = (" (paper tables {} and {})".format(*COST_TABLES[zone])
                if zone in COST_TABLES else "")
        parts.append(f"<h3>{t}: cost per user ($), hourly cost x {DAILY_SERVICE_HOURS} h x "
                     f"fleet / users{nums}</h3><p>Ours, with our users ({users}):</p>"
                     + _table_html(cost))
        if paper:
            parts.append("<p>From the paper's user counts (corrected where the paper is wrong, "
                         "see docs/experiments.md):</p>" + _table_html(paper_cost_table(zone)))
    waits = waits_table(stats)
    report.tables.append(_csv(waits, out / "tables" / "waits.csv"))
    parts.append("<h3>Waiting time per zone x fleet x SFL x ridership (minutes)</h3>"
                 "<p>Mean, standard deviation and 95th percentile of the wait per trip (each the "
                 "mean over seeds); <code>wait_mean_ci_min</code> is the 95% CI of the mean over "
                 "seeds; <code>n</code> the number of seeds.</p>"
                 + _table_html(waits.set_index(["zone", "fleet", "sfl", "ridership"])))
    parts += _rules_html(main, out, report)
    if runs["variant"].nunique() > 1:
        by_variant = add_variant(runs).groupby("variant")[
            ["wait_mean_s", "wait_p95_s", "km_total", "empty_km", "ridesharing_rate"]].mean()
        parts.append("<h3>Variants in this sweep (mean over all their runs)</h3>"
                     f"<p>Tables and figures above use <b>{html.escape(variant)}</b>.</p>"
                     + _table_html(by_variant.round(3)))
    sections.append("\n".join(parts))

    # --- map -----------------------------------------------------------------------------
    key = map_run or choose_map_run(main, store)
    if key is not None:
        run_zone = _run_zone(store.runs_dir / key)
        report.map = write_tracks_map(store.runs_dir / key, out / "map.html",
                                      title=f"vehicle tracks: {key}", zone=run_zone)
        drawn = ("along their road paths, over the zone's roads and stops (red rings: idle "
                 "stops)"
                 if run_zone is not None else "as straight segments between stops (zone not found)")
        sections.append(_map_html(key, report.map, drawn))

    # --- runs ----------------------------------------------------------------------------
    sections.insert(0, _overview_html(store, runs, variant, left_out))
    page = _page("microtransit sweep report", sections)
    atomic_write_text(report.html, page)
    return report


def _rules_html(runs: pd.DataFrame, out: Path, report: Report) -> list[str]:
    """The operating rules' tables (docs/operating-rules.md "Outputs"), each only when a
    run has it: requests by status when some were not served, KPIs per vehicle type with
    ``[[fleet]]`` groups, waits per group of requests with wheelchair riders."""
    parts = []
    status = status_table(runs)
    if not status.empty:
        report.tables.append(_csv(status.reset_index(), out / "tables" / "requests_by_status.csv"))
        parts.append("<h3>Requests by status (% of requests, mean over seeds)</h3>"
                     "<p>Rejected: no pickup could be promised within <code>max_wait_s</code>"
                     "; cancelled by the rider; no-show at the stop. "
                     "<code>promises_late</code>: pickups a driver's response delay or a "
                     "no-show's wait made later than promised. Waits and travel times above "
                     "are over the served requests.</p>" + _table_html(status))
    types = vehicle_type_table(runs)
    if not types.empty:
        report.tables.append(_csv(types.reset_index(), out / "tables" / "by_vehicle_type.csv"))
        parts.append("<h3>Per vehicle type (mean over seeds)</h3><p>Vehicles of the type, "
                     "their km and hours in service, breaks taken, trips and riders carried, "
                     "and their riders' mean wait.</p>" + _table_html(types))
    groups = request_group_table(runs)
    if not groups.empty and (groups.reset_index()["group"] == "wheelchair").any() and \
            groups.xs("wheelchair", level="group")["trips"].sum() > 0:
        report.tables.append(_csv(groups.reset_index(), out / "tables" / "by_request_group.csv"))
        parts.append("<h3>Per group of requests (mean over seeds)</h3><p>Riders needing a "
                     "wheelchair place and the others: trips, served, and the served riders' "
                     "mean and 95th-percentile wait (minutes).</p>" + _table_html(groups))
    return parts


def _run_zone(run_dir: Path) -> Zone | None:
    """The zone of a run (from its config.toml), or None when it cannot be loaded."""
    try:
        scenario = Scenario.from_toml(run_dir / "config.toml")
        return load_zone(scenario.zone)
    except MicrotransitError as exc:
        log.warning("tracks map without road paths: %s", exc)
        return None


# --- HTML pieces -----------------------------------------------------------------------------

CSS = """
body{font-family:system-ui,sans-serif;max-width:1300px;margin:1em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;font-size:12px;margin:.5em 0 1em}
th,td{border:1px solid #ccc;padding:2px 6px;text-align:right}
th{background:#f2f2f2}
.findings td,.findings th{text-align:left;vertical-align:top}
.v-reproduced,.v-close{background:#dff0d8}.v-mostly{background:#fcf8e3}
.v-not-reproduced,.v-differs{background:#f2dede}.v-not-checked{background:#eee}
figure{display:inline-block;margin:.5em;vertical-align:top;max-width:48%}
figure.wide{display:block;max-width:100%}
figure img{max-width:100%;border:1px solid #ddd}
figcaption{font-size:13px}
"""


def _page(title: str, sections: list[str]) -> str:
    body = "\n".join(f"<section>{s}</section>" for s in sections)
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{title}</title>"
            f"<style>{CSS}</style></head><body><h1>{title}</h1>{body}</body></html>")


def _map_html(key: str, map_file: Path, drawn: str) -> str:
    """The map section: the map's page inside an ``<iframe srcdoc>``, not ``src="map.html"``,
    so report.html stays one file that needs nothing beside it."""
    srcdoc = html.escape(map_file.read_text(), quote=True)
    return (f'<h2 id="map">Vehicle tracks</h2><p>Run <code>{html.escape(key)}</code>: legs '
            f'drawn {drawn}, dashed for relocations; use the time slider. <a href="'
            f'{html.escape(map_file.name)}">Open the map full screen</a> (the same map, written '
            f'beside this page).</p><iframe title="vehicle tracks" srcdoc="{srcdoc}" '
            'style="width:100%;height:600px;border:1px solid #ccc"></iframe>')


def _overview_html(store: ResultStore, runs: pd.DataFrame, variant: str,
                   left_out: Sequence[LeftOut] = ()) -> str:
    grid = store.read_grid()
    finished = set(runs["key"])
    missing = [s for s in grid if run_key(s) not in finished]
    failures = store.failures()
    walls = runs["wall_s"].dropna() if "wall_s" in runs else pd.Series(dtype=float)
    lines = [
        '<h2 id="overview">Sweep</h2><ul>',
        f"<li>directory: <code>{html.escape(str(store.root))}</code></li>",
        f"<li>{len(runs)} finished runs over "
        f"{runs.groupby(['zone', 'fleet', 'sfl', 'ridership']).ngroups} scenarios; "
        f"{len(failures)} failed; {len(left_out)} left out (below); {len(missing)} of the "
        f"last grid's {len(grid)} runs not finished</li>",
        f"<li>variant reported: <b>{html.escape(variant)}</b></li>",
    ]
    if len(walls):
        lines.append(f"<li>simulation wall time per run: mean {walls.mean():.1f} s, "
                     f"max {walls.max():.1f} s, total {duration(float(walls.sum()))}</li>")
    lines.append(f"<li>report built {dt.datetime.now().isoformat(timespec='seconds')}</li></ul>")
    lines.append("<p>Contents: <a href='#findings'>findings</a> · <a href='#figures'>figures</a> · "
                 "<a href='#tables'>tables</a> · <a href='#map'>map</a></p>")
    if left_out:
        lines.append("<h3>Runs left out</h3><p>Finished, but their summary or tables fail "
                     "the checks of docs/experiments.md (\"The report\"): in no table or "
                     "figure.</p><ul>" + "".join(
                         f"<li><code>{html.escape(lo.key)}</code>: {html.escape(lo.reason)}</li>"
                         for lo in left_out) + "</ul>")
    if failures:
        lines.append("<h3>Failed runs</h3><ul>" + "".join(
            f"<li><code>{html.escape(f['key'])}</code>: {html.escape(f['error'])}</li>"
            for f in failures) + "</ul>")
    return "\n".join(lines)


def _findings_html(findings: list[Finding]) -> str:
    rows = "".join(
        f"<tr><td>{html.escape(f.topic)}</td><td>{html.escape(f.paper)}</td>"
        f"<td>{html.escape(f.ours)}</td>"
        f"<td class='v-{f.verdict.replace(' ', '-')}'>{html.escape(f.verdict)}</td></tr>"
        for f in findings
    )
    n_dir = sum(f.kind == "direction" and f.verdict != "not checked" for f in findings)
    n_ok = sum(f.kind == "direction" and f.verdict == "reproduced" for f in findings)
    return ('<h2 id="findings">The paper\'s findings beside ours</h2>'
            f"<p>{n_ok} of {n_dir} checked directions reproduced in every comparable cell. "
            "Directions are checked on every comparable cell of the grid (<i>mostly</i>: in more "
            "than half); levels are <i>close</i> within 25% of the paper's value. Our demand "
            "and networks are stand-ins for the pilot's, so levels are expected to differ.</p>"
            "<table class='findings'><tr><th>finding</th><th>paper</th><th>ours</th>"
            f"<th>verdict</th></tr>{rows}</table>" + _why_html(findings))


#: What our measurements say about findings that can differ (docs/experiments.md,
#: "Fidelity"), shown under the findings table for those not reproduced in this sweep.
WHY_DIFFERENT: dict[str, str] = {
    "saturat": "Our 3x days hold the paper's trip counts (117 and 246), and their busiest "
    "hour 22 and 51 trips, yet our smallest fleets drive only 57-65% of the day: our trips "
    "are short (5.5 min direct on average, posted speeds x 1.3). With travel 2.0-2.6 x free "
    "flow, or 2-minute stops, Belvedere's 3 shuttles reach a p95 wait of 40-67 min and West "
    "Atlanta's 5 reach 53-85 min (benchmarks/bench_saturation.py), the paper's 53.05 and "
    "37.13. The paper's congestion fit used pilot GPS traces that are not public; we keep "
    "the documented stand-in rather than tune it to this one number.",
    "300 km": "The same short travel times let a busy shuttle cover more km in a day: "
    "with a slower network the same hours of driving stay under 300 km.",
    "SFL IV drives": "SFL IV moves the idle stops each shift to the shift's most frequent "
    "pickup stops, and every shuttle relocates there at 06:00 and 13:00; in our stand-in "
    "demand those stops are far from the zone's idle stops, so SFL IV drives more "
    "relocation km than SFL III (Belvedere 1,799 against 1,227 km over the grid at seed 0).",
    "95th percentile wait": "Levels depend on the stand-in demand and network (see the "
    "3x saturation note): our waits are shorter because our trips are.",
}


def _why_html(findings: list[Finding]) -> str:
    notes: list[tuple[str, str]] = []
    for f in findings:
        if f.verdict in ("reproduced", "not checked"):
            continue
        for key, text in WHY_DIFFERENT.items():
            if key in f.topic and text not in (n for _, n in notes):
                notes.append((f.topic, text))
    if not notes:
        return ""
    items = "".join(f"<li><b>{html.escape(t)}</b>: {html.escape(n)}</li>" for t, n in notes)
    return ("<h3>Why some findings differ (measured)</h3><ul class='why'>" + items + "</ul>"
            "<p>Details and tables: docs/experiments.md, \"Fidelity\".</p>")


def _figures_html(figs: list[tuple[str, Path]], out: Path) -> str:
    items = []
    for caption, path in figs:
        data = base64.b64encode(path.read_bytes()).decode()
        rel = path.relative_to(out).as_posix()
        wide = " class='wide'" if path.name.startswith(("km_per_shuttle", "ridesharing")) else ""
        items.append(f"<figure{wide}><img alt='{html.escape(caption)}' "
                     f"src='data:image/png;base64,{data}'>"
                     f"<figcaption>{html.escape(caption)} (<a href='{rel}'>{rel}</a>)</figcaption>"
                     "</figure>")
    return '<h2 id="figures">Figures</h2>' + "".join(items)


def duration(seconds: float) -> str:
    """``"42 s"``, ``"3.5 min"``, ``"2.1 h"``: a wall time in the unit that shows it."""
    if seconds < 60:
        return f"{seconds:.1f} s"
    if seconds < 3600:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def _table_html(df: pd.DataFrame) -> str:
    if df.empty:
        return "<p>(empty)</p>"
    return df.to_html(na_rep="", float_format=lambda v: f"{v:.2f}", border=0, escape=True)


def _csv(df: pd.DataFrame, path: Path) -> Path:
    return atomic_write(path, df.to_csv)
