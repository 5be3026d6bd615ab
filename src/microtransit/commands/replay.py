"""``microtransit replay``: drive a service through a day of requests (docs/service.md)."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    """Add the ``replay`` command to ``app`` (called by :mod:`microtransit.cli`)."""

    @app.command()
    def replay(
        requests: Path = typer.Option(..., help="The day's request file (CSV or Parquet)."),
        url: str = typer.Option(..., help="The service, e.g. http://127.0.0.1:8000 "
                                "(--clock virtual, no other requests yet)."),
        out: Path = typer.Option(Path("runs/replay"), help="Run directory to write (new, "
                                 "empty, or an earlier run with --force)."),
        force: bool = typer.Option(False, help="Replace an earlier run directory at --out."),
        data: Path | None = typer.Option(None, help="Shared data directory."),
        token: str | None = typer.Option(None, envvar="MICROTRANSIT_TOKEN",
                                         help="An operator token, when the service has "
                                         "tokens (default $MICROTRANSIT_TOKEN)."),
    ) -> None:
        """Submit every request at its time, play every vehicle through the API, and
        write the run directory of what the service did."""
        import httpx
        from rich.console import Console

        from microtransit.base.outputs import check_output_dir
        from microtransit.base.paths import data_dir
        from microtransit.commands.run import print_summary
        from microtransit.service.replay import replay as run_replay

        check_output_dir(out, "run", force=force)  # before any work
        auth = {} if token is None else {"Authorization": f"Bearer {token}"}
        with httpx.Client(base_url=url, timeout=600.0, headers=auth) as http:
            outcome = run_replay(requests, http, out_dir=out, force=force,
                                 data_dir=data_dir(data))
        print_summary(Console(), outcome.result.summary, outcome.result.scenario)
        for kind, lat in outcome.latencies.items():
            Console().print(f"{kind}: {lat['count']} calls, p50 {lat['p50_ms']:.1f} ms, "
                            f"p99 {lat['p99_ms']:.1f} ms", highlight=False)
        Console().print(f"replay written to [bold]{out}[/] ({outcome.events} vehicle events, "
                        f"{outcome.retries} retried calls)")
