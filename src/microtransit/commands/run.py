"""``microtransit run``: simulate one scenario and write its run directory."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from microtransit.base.outputs import check_output_dir
from microtransit.config import Scenario, apply_options


def _clock(t: float) -> str:
    h, rem = divmod(int(t), 3600)
    return f"{h:02d}:{rem // 60:02d}"


#: A ride this many times its direct time on average earns the --preset service hint.
RIDE_HINT_RATIO = 2.0


def _minutes(s: float | None) -> str:
    return "-" if s is None or s != s else f"{s / 60:.2f}"


def _group_rows(summary: dict[str, Any]) -> list[tuple[str, str]]:
    """Rows per vehicle type and per group of requests, with fleet groups or wheelchair
    riders (docs/operating-rules.md "Outputs")."""
    rows = []
    for vtype, k in summary.get("by_vehicle_type", {}).items():
        rows.append((f"{vtype} x {k['vehicles']}",
                     f"{k['trips']} trips, wait {_minutes(k['wait_mean_s'])} min, "
                     f"{k['breaks_taken']} breaks"))
    groups = summary.get("by_request_group")
    if groups and groups["wheelchair"]["trips"]:
        w, o = groups["wheelchair"], groups["other"]
        rows.append(("wait mean wheelchair / other (min)",
                     f"{_minutes(w['wait_mean_s'])} / {_minutes(o['wait_mean_s'])}"))
    return rows


def print_summary(console: Console, summary: dict[str, Any],
                  scenario: Scenario | None = None) -> None:
    """The headline numbers of a run as a small table, and a one-line hint when rides take
    far longer than the direct trip under a route cost that ignores in-vehicle time."""
    table = Table(title="Run summary", show_header=False)
    direct = summary.get("direct_mean_s", float("nan"))
    ratio = summary["travel_mean_s"] / direct if direct and direct == direct else float("nan")
    rows = [
        ("requests / users", f"{summary['requests']} / {summary['users']}"),
        ("wait mean / p95 (min)",
         f"{summary['wait_mean_s'] / 60:.2f} / {summary['wait_p95_s'] / 60:.2f}"),
        ("travel mean (min)", f"{summary['travel_mean_s'] / 60:.2f}"),
        ("ride / direct time (means)", f"{ratio:.2f}x" if ratio == ratio else "-"),
        ("km total / empty", f"{summary['km_total']:.1f} / {summary['empty_km']:.1f}"),
        ("km per shuttle", ", ".join(f"{k:.1f}" for k in summary["km_per_vehicle"])),
        ("ridesharing rate", f"{summary['ridesharing_rate']:.3f}"),
        ("dispatch s mean / p95 / max",
         f"{summary['dispatch_s_mean']:.3f} / {summary['dispatch_s_p95']:.3f} / "
         f"{summary['dispatch_s_max']:.3f}"),
        ("fallbacks", str(summary["fallbacks"])),
        ("requests moved to another shuttle", str(summary.get("reassigned", 0))),
        ("day ends", _clock(summary["day_end_s"]) if summary["day_end_s"] == summary["day_end_s"]
         else "-"),
        ("wall time (s)", f"{summary['wall_s']:.1f}"),
    ]
    rows[-1:-1] = _group_rows(summary)
    for k, v in rows:
        table.add_row(k, v)
    console.print(table)
    if (ratio >= RIDE_HINT_RATIO and scenario is not None
            and scenario.dispatch.ride_weight == 0):
        console.print(f"hint: rides take {ratio:.1f}x their direct time: this route cost "
                      "weighs waiting only (the paper's); --preset service also weighs "
                      "in-vehicle time (docs/dispatch.md)", highlight=False, markup=False)


#: The flag that sets each scenario key: errors name the flag, not the key.
FLAGS = {"zone": "--zone", "fleet": "--fleet", "sfl": "--sfl", "ridership": "--ridership",
         "seed": "--seed", "dispatcher": "--dispatcher", "day": "--day",
         "requests_file": "--requests", "dispatch.preset": "--preset",
         "dispatch.wait_weight": "--wait-weight", "dispatch.ride_weight": "--ride-weight",
         "dispatch.drive_weight": "--drive-weight", "engine.latency": "--latency",
         "engine.reassign": "--reassign", "engine.fleet_start": "--start",
         "dispatch.pricing.processes": "--pricing-processes", "rebalance": "--rebalance"}


def register(app: typer.Typer) -> None:
    """Add the ``run`` command to ``app`` (called by :mod:`microtransit.cli`)."""

    @app.command()
    def run(
        zone: str | None = typer.Option(
            None, help="belvedere (default) | west-atlanta | nyc-midtown | SPEC.toml"),
        fleet: int | None = typer.Option(None, min=1, help="Number of shuttles (default 4)."),
        sfl: str | None = typer.Option(
            None, help="Shuttle functionality level I, II, III, IV (default I)."),
        ridership: int | None = typer.Option(
            None, min=1, max=3, help="Base day x 1, 2 or 3 (default 1)."),
        seed: int | None = typer.Option(
            None, help="Seed of the scenario's random generator (default 0)."),
        dispatcher: str | None = typer.Option(
            None, help="cg (RTDARS column generation, default) | insertion"),
        rebalance: str | None = typer.Option(
            None, help="paper (default) | parked-aware | off (idle vehicles go to their "
            "nearest idle stop) | stay (no repositioning: idle vehicles wait where they are)"),
        preset: str | None = typer.Option(
            None, help="Dispatch preset: paper (default, the paper's RTDARS) | service "
            "(see docs/dispatch.md)."),
        wait_weight: float | None = typer.Option(
            None, help="Route cost weight of riders' waiting time (paper: 1)."),
        ride_weight: float | None = typer.Option(
            None, help="Route cost weight of riders' in-vehicle time (paper: 0)."),
        drive_weight: float | None = typer.Option(
            None, help="Route cost weight of vehicle driving time (paper: 0)."),
        latency: str | None = typer.Option(
            None, help="epoch (paper: plans apply at the next epoch start) | none"),
        reassign: str | None = typer.Option(
            None, help="never (paper) | sav (SFL III/IV) | always: may assigned requests "
            "move to another vehicle before pickup?"),
        fleet_start: str | None = typer.Option(
            None, "--start", help="idle-stops (paper) | spread | index: where the fleet "
            "starts the day (see docs/dispatch.md)"),
        pricing_processes: int | None = typer.Option(
            None, min=1, help="Processes that share column generation's work per vehicle "
            "(default 1; the same decisions with any number, sooner with one per core: "
            "docs/dispatch.md \"Pricing in several processes\")."),
        day: str | None = typer.Option(None, help="A day of the zone's history (YYYY-MM-DD)."),
        requests: Path | None = typer.Option(None, help="A request file (CSV or Parquet)."),
        config: Path | None = typer.Option(None, help="A scenario TOML, e.g. a run's config.toml; "
                                           "options given here override it."),
        out: Path = typer.Option(Path("runs/run"), help="Run directory to write (new, empty, "
                                 "or an earlier run with --force)."),
        force: bool = typer.Option(False, help="Replace an earlier run directory at --out."),
        data: Path | None = typer.Option(None, help="Shared data directory."),
        quiet: bool = typer.Option(False, help="No progress bar."),
    ) -> None:
        """Simulate one service day and write trips, legs, epochs, summary and config."""
        from microtransit.base.paths import data_dir
        from microtransit.fleet import naming_the_scenario_file
        from microtransit.sim import run_scenario
        from microtransit.zone.custom import is_spec_path

        base = Scenario.from_toml(config) if config else Scenario()
        given = {"zone": zone, "fleet": fleet, "ridership": ridership, "seed": seed,
                 "dispatcher": dispatcher, "day": day,
                 "sfl": None if sfl is None else sfl.upper(),
                 "requests_file": None if requests is None else str(requests),
                 "dispatch.preset": preset, "dispatch.wait_weight": wait_weight,
                 "dispatch.ride_weight": ride_weight, "dispatch.drive_weight": drive_weight,
                 "engine.latency": latency, "engine.reassign": reassign,
                 "engine.fleet_start": fleet_start,
                 "dispatch.pricing.processes": pricing_processes}
        scenario = apply_options(base, given, rebalance=rebalance, file=config, names=FLAGS)
        check_output_dir(out, "run", force=force)  # before any work
        # a zone spec (.toml) brings its own files: the shared data is not needed
        data_path = data if is_spec_path(scenario.zone) else data_dir(data)
        console = Console(stderr=True)
        start, end = scenario.service_window
        with Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                      TextColumn("{task.fields[clock]}"), TimeElapsedColumn(),
                      console=console, disable=quiet, transient=True) as bar:
            task = bar.add_task(f"{scenario.zone} x{scenario.ridership} fleet {scenario.fleet} "
                                f"SFL {scenario.sfl}", total=end - start, clock="")

            def progress(t: float) -> None:
                bar.update(task, completed=min(t, end) - start, clock=_clock(t))

            with naming_the_scenario_file(config):
                result = run_scenario(scenario, data_dir=data_path, out_dir=out,
                                      progress=progress, force=force)
        print_summary(Console(), result.summary, result.scenario)
        Console().print(f"run written to [bold]{out}[/]")
