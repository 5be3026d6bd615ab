"""``microtransit report``: tables, figures, map and report.html from a sweep directory."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console


def register(app: typer.Typer) -> None:
    """Add the ``report`` command to ``app`` (called by :mod:`microtransit.cli`)."""

    @app.command()
    def report(
        sweep_dir: Path = typer.Argument(..., help="A directory written by 'microtransit sweep'."),
        out: Path | None = typer.Option(None, help="Output directory (default: SWEEP_DIR/report)."),
        map_run: str | None = typer.Option(
            None, help="Run to map (its directory name under runs/)."),
    ) -> None:
        """Build the paper's tables and figures, a vehicle-track map and report.html."""
        from microtransit.report import build_report  # matplotlib and scipy: import on use

        rep = build_report(sweep_dir, out_dir=out, map_run=map_run)
        console = Console()
        console.print(f"{len(rep.figures)} figures, {len(rep.tables)} tables"
                      + (", map" if rep.map else "") + f": {rep.html}")
        counts: dict[str, int] = {}
        for f in rep.findings:
            counts[f.verdict] = counts.get(f.verdict, 0) + 1
        console.print("findings: " + ", ".join(f"{n} {v}" for v, n in sorted(counts.items())))
