"""``microtransit map RUN --out F.html``: one run's vehicle tracks on its zone's roads."""

from __future__ import annotations

import logging
from pathlib import Path

import typer
from rich.console import Console

log = logging.getLogger("microtransit")


def register(app: typer.Typer) -> None:
    """Add the ``map`` command to ``app``."""

    @app.command("map")
    def map_(
        run: Path = typer.Argument(..., help="A run directory (microtransit run --out)."),
        out: Path = typer.Option(..., "--out", help="HTML file to write."),
        force: bool = typer.Option(False, help="Replace an existing file at --out."),
        data: Path | None = typer.Option(None, help="Shared data directory (for the zone)."),
        tiles: bool = typer.Option(True, help="Add OpenStreetMap tiles (they need the "
                                              "network; the map reads without them)."),
    ) -> None:
        """Draw one run's vehicle tracks on a map with a time slider.

        Legs follow their road paths over the zone's roads and stops; the HTML file is
        self-contained and renders offline.
        """
        from microtransit.base.outputs import check_output_file
        from microtransit.config import Scenario
        from microtransit.errors import InputError, MicrotransitError
        from microtransit.report import write_tracks_map
        from microtransit.zone import load_zone

        if not (run / "legs.parquet").is_file():
            raise InputError("not a run directory (no legs.parquet)", file=run)
        check_output_file(out, force=force, flag="--out")
        zone = None
        try:
            zone = load_zone(Scenario.from_toml(run / "config.toml").zone, data_dir=data)
        except MicrotransitError as exc:
            log.warning("tracks drawn as straight segments between stops: %s", exc)
        write_tracks_map(run, out, title=f"vehicle tracks: {run.name}", zone=zone,
                         tiles=tiles)
        Console().print(f"wrote {out}", highlight=False, markup=False)
