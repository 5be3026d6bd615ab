"""``microtransit run``: simulate one scenario and write its run directory."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from microtransit.config import DispatchParams, RebalanceParams, Scenario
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
        zone: str = typer.Option("belvedere", help="belvedere | west-atlanta | nyc-midtown"),
        fleet: int = typer.Option(4, min=1, help="Number of shuttles."),
        sfl: str = typer.Option("I", help="Shuttle functionality level: I, II, III or IV."),
        ridership: int = typer.Option(1, min=1, max=3, help="Base day x 1, 2 or 3."),
        seed: int = typer.Option(0, help="Seed of the scenario's random generator."),
        dispatcher: str = typer.Option("cg", help="cg (RTDARS column generation) | insertion"),
        rebalance: str = typer.Option("paper", help="paper | parked-aware | off"),
        day: str | None = typer.Option(None, help="A day of the zone's history (YYYY-MM-DD)."),
        requests: Path | None = typer.Option(None, help="A request file (CSV or Parquet)."),
        config: Path | None = typer.Option(None, help="A scenario TOML (other options override)."),
        out: Path = typer.Option(Path("runs/run"), help="Run directory to write."),
        data: Path | None = typer.Option(None, help="Shared data directory."),
        quiet: bool = typer.Option(False, help="No progress bar."),
    ) -> None:
        """Simulate one service day and write trips, legs, epochs, summary and config."""
        from microtransit.paths import data_dir
        from microtransit.sim import run_scenario

        base = Scenario.from_toml(config) if config else Scenario()
        if rebalance not in ("paper", "parked-aware", "off"):
            raise InputError("must be paper, parked-aware or off", field="--rebalance")
        reb = RebalanceParams(enabled=rebalance != "off",
                              mode="paper" if rebalance == "off" else rebalance,  # type: ignore[arg-type]
                              window_s=base.rebalance.window_s)
        try:
            scenario = base.replace(
                zone=zone, fleet=fleet, sfl=sfl.upper(), ridership=ridership, seed=seed,
                dispatcher=dispatcher, day=day,
                requests_file=str(requests) if requests else None, rebalance=reb,
                dispatch=base.dispatch if config else DispatchParams())
        except (TypeError, ValueError) as exc:
            raise InputError(str(exc)) from None
        if zone == "nyc-midtown" and not config:
            scenario = scenario.replace(service_end_s=9 * 3600.0)
        data_path = data_dir(data)
        console = Console(stderr=True)
        start, end = scenario.service_start_s, scenario.service_end_s
        with Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                      TextColumn("{task.fields[clock]}"), TimeElapsedColumn(),
                      console=console, disable=quiet, transient=True) as bar:
            task = bar.add_task(f"{zone} x{ridership} fleet {fleet} SFL {scenario.sfl}",
                                total=end - start, clock="")

            def progress(t: float) -> None:
                bar.update(task, completed=min(t, end) - start, clock=_clock(t))

            result = run_scenario(scenario, data_dir=data_path, out_dir=out, progress=progress)
        print_summary(Console(), result.summary)
        Console().print(f"run written to [bold]{out}[/]")
