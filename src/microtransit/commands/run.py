"""``microtransit run``: simulate one scenario and write its run directory."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from microtransit.config import RebalanceParams, Scenario
from microtransit.errors import InputError


def _clock(t: float) -> str:
    h, rem = divmod(int(t), 3600)
    return f"{h:02d}:{rem // 60:02d}"


def print_summary(console: Console, summary: dict[str, Any]) -> None:
    """The headline numbers of a run as a small table."""
    table = Table(title="Run summary", show_header=False)
    rows = [
        ("requests / users", f"{summary['requests']} / {summary['users']}"),
        ("wait mean / p95 (min)",
         f"{summary['wait_mean_s'] / 60:.2f} / {summary['wait_p95_s'] / 60:.2f}"),
        ("travel mean (min)", f"{summary['travel_mean_s'] / 60:.2f}"),
        ("km total / empty", f"{summary['km_total']:.1f} / {summary['empty_km']:.1f}"),
        ("km per shuttle", ", ".join(f"{k:.1f}" for k in summary["km_per_vehicle"])),
        ("ridesharing rate", f"{summary['ridesharing_rate']:.3f}"),
        ("dispatch s mean / p95 / max",
         f"{summary['dispatch_s_mean']:.3f} / {summary['dispatch_s_p95']:.3f} / "
         f"{summary['dispatch_s_max']:.3f}"),
        ("fallbacks", str(summary["fallbacks"])),
        ("day ends", _clock(summary["day_end_s"]) if summary["day_end_s"] == summary["day_end_s"]
         else "-"),
        ("wall time (s)", f"{summary['wall_s']:.1f}"),
    ]
    for k, v in rows:
        table.add_row(k, v)
    console.print(table)


def register(app: typer.Typer) -> None:
    @app.command()
    def run(
        zone: str | None = typer.Option(
            None, help="belvedere (default) | west-atlanta | nyc-midtown | SPEC.toml"),
        fleet: int | None = typer.Option(None, min=1, help="Number of shuttles [default: 4]."),
        sfl: str | None = typer.Option(
            None, help="Shuttle functionality level I, II, III, IV [default: I]."),
        ridership: int | None = typer.Option(
            None, min=1, max=3, help="Base day x 1, 2 or 3 [default: 1]."),
        seed: int | None = typer.Option(
            None, help="Seed of the scenario's random generator [default: 0]."),
        dispatcher: str | None = typer.Option(
            None, help="cg (RTDARS column generation, default) | insertion"),
        rebalance: str | None = typer.Option(None, help="paper (default) | parked-aware | off"),
        day: str | None = typer.Option(None, help="A day of the zone's history (YYYY-MM-DD)."),
        requests: Path | None = typer.Option(None, help="A request file (CSV or Parquet)."),
        config: Path | None = typer.Option(None, help="A scenario TOML, e.g. a run's config.toml; "
                                           "options given here override it."),
        out: Path = typer.Option(Path("runs/run"), help="Run directory to write."),
        data: Path | None = typer.Option(None, help="Shared data directory."),
        quiet: bool = typer.Option(False, help="No progress bar."),
    ) -> None:
        """Simulate one service day and write trips, legs, epochs, summary and config."""
        from microtransit.paths import data_dir
        from microtransit.sim import run_scenario
        from microtransit.zone.custom import is_spec_path

        base = Scenario.from_toml(config) if config else Scenario()
        changes: dict[str, Any] = {}
        for key, value in (("zone", zone), ("fleet", fleet), ("ridership", ridership),
                           ("seed", seed), ("dispatcher", dispatcher), ("day", day)):
            if value is not None:
                changes[key] = value
        if sfl is not None:
            changes["sfl"] = sfl.upper()
        if requests is not None:
            changes["requests_file"] = str(requests)
        if rebalance is not None:
            if rebalance not in ("paper", "parked-aware", "off"):
                raise InputError("must be paper, parked-aware or off", field="--rebalance")
            changes["rebalance"] = RebalanceParams(
                enabled=rebalance != "off", window_s=base.rebalance.window_s,
                mode=base.rebalance.mode if rebalance == "off" else rebalance)  # type: ignore[arg-type]
        if changes.get("zone") == "nyc-midtown" and not config:
            changes["service_end_s"] = 9 * 3600.0  # the taxi mornings are 06:00-09:00
        try:
            scenario = base.replace(**changes)
        except (TypeError, ValueError) as exc:
            raise InputError(str(exc)) from None
        # a zone spec (.toml) brings its own files: the shared data is not needed
        data_path = data if is_spec_path(scenario.zone) else data_dir(data)
        console = Console(stderr=True)
        start, end = scenario.service_start_s, scenario.service_end_s
        with Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                      TextColumn("{task.fields[clock]}"), TimeElapsedColumn(),
                      console=console, disable=quiet, transient=True) as bar:
            task = bar.add_task(f"{scenario.zone} x{scenario.ridership} fleet {scenario.fleet} "
                                f"SFL {scenario.sfl}", total=end - start, clock="")

            def progress(t: float) -> None:
                bar.update(task, completed=min(t, end) - start, clock=_clock(t))

            result = run_scenario(scenario, data_dir=data_path, out_dir=out, progress=progress)
        print_summary(Console(), result.summary)
        Console().print(f"run written to [bold]{out}[/]")
