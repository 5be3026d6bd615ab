"""``microtransit sweep``: run a grid of scenarios into a resumable sweep directory."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from microtransit.base.outputs import check_output_dir
from microtransit.errors import InputError
from microtransit.experiments import (
    SweepProgress,
    grid_from_toml,
    make_executor,
    paper_grid,
    run_sweep,
)
from microtransit.experiments.executors import workers_label
from microtransit.experiments.grids import DEFAULT_SEEDS, MAX_SEEDS, describe


def _eta(p: SweepProgress) -> str:
    eta = p.eta_s
    if eta is None:
        return "ETA -"
    m, s = divmod(int(eta), 60)
    return f"ETA {m}:{s:02d}"


def register(app: typer.Typer) -> None:
    """Add the ``sweep`` command to ``app`` (called by :mod:`microtransit.cli`)."""

    @app.command()
    def sweep(
        grid: str = typer.Argument(..., help="'paper' (the 72 scenarios) or a grid TOML file."),
        out: Path = typer.Option(..., "--out", help="Sweep directory (created; reruns resume)."),
        executor: str = typer.Option("process", help="serial | process | dask"),
        workers: int | None = typer.Option(
            None, min=1, help="Worker processes (default: CPU count)."),
        seeds: int | None = typer.Option(
            None, min=1, help=f"Seeds for SFL I (paper: {DEFAULT_SEEDS}; TOML: its own)."),
        scheduler: str | None = typer.Option(
            None, help="Address tcp://HOST:PORT of a running Dask cluster (`dask scheduler`, "
                       "`dask worker`; with --executor dask). Its workers must see OUT at the "
                       "same path."),
        data: Path | None = typer.Option(None, help="Shared data directory."),
    ) -> None:
        """Run every scenario of GRID not yet finished in OUT (failed runs are retried)."""
        if seeds is not None and seeds > MAX_SEEDS:
            raise InputError(f"must be an integer from 1 to {MAX_SEEDS}, not {seeds}",
                             field="--seeds")
        check_output_dir(out, "sweep")  # before reading the grid or starting workers
        scenarios = (paper_grid(seeds or DEFAULT_SEEDS) if grid == "paper"
                     else grid_from_toml(grid, seeds=seeds))
        ex = make_executor(executor, workers=workers, scheduler=scheduler)
        console = Console(stderr=True)
        where = (f"the Dask cluster at {scheduler}" if scheduler else
                 f"the {ex.name} executor ({workers_label(ex.workers)})")
        console.print(f"{describe(scenarios)} on {where} into {out}")
        with Progress(
            TextColumn("[bold]sweep"), BarColumn(), MofNCompleteColumn(),
            TextColumn("{task.fields[failed]} failed"), TimeElapsedColumn(),
            TextColumn("{task.fields[eta]}"), console=console, transient=False,
        ) as bar:
            task = bar.add_task("sweep", total=None, failed=0, eta="ETA -")

            def on_progress(p: SweepProgress) -> None:
                if p.finished == 0 and p.skipped:
                    console.print(f"{p.skipped} runs already finished, skipped")
                bar.update(task, total=p.total, completed=p.finished, failed=p.failed,
                           eta=_eta(p))

            result = run_sweep(scenarios, out, executor=ex, data_dir=data, progress=on_progress)
        console.print(f"{result.done} done, {result.failed} failed, {result.skipped} skipped "
                      f"in {result.wall_s:.1f} s")
        for f in result.failures[:10]:
            console.print(f"[red]failed[/] {f.key}: {f.error}", highlight=False)
        if result.failed:
            console.print(f"failure records in {Path(out) / 'failed'}; rerun to retry")
            raise typer.Exit(1)
