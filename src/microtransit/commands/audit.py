"""``microtransit audit RUN``: check a run directory and print every violation."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape


def register(app: typer.Typer) -> None:
    """Add the ``audit`` command to ``app`` (called by :mod:`microtransit.cli`)."""

    @app.command()
    def audit(
        run: Path = typer.Argument(..., help="A run directory (microtransit run --out)."),
        data: Path | None = typer.Option(None, help="Shared data directory."),
    ) -> None:
        """Audit a run directory again and print each violation (exit 0 sound, 1 not)."""
        from microtransit.audit.run_dir import audit_run_dir

        problems = audit_run_dir(run, data_dir=data)
        console = Console(highlight=False, soft_wrap=True)
        if not problems:
            console.print(f"{escape(str(run))}: sound")
            return
        for p in problems:
            console.print(escape(p))
        console.print(f"{escape(str(run))}: {len(problems)} violation(s)")
        raise typer.Exit(1)
