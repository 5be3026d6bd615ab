"""``microtransit demand``: write a scenario day's requests and print what it holds."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from microtransit.zone.model import Zone


def _load_zone(name: str, data: Path | None) -> Zone:
    from microtransit.zone import load_zone

    return load_zone(name, data_dir=data)


def register(app: typer.Typer) -> None:
    """Add the ``demand`` command to ``app`` (called by :mod:`microtransit.cli`)."""

    @app.command()
    def demand(
        zone: str = typer.Argument(..., help="belvedere | west-atlanta | nyc-midtown"),
        ridership: int = typer.Option(1, min=1, max=3, help="Base day x 1, 2 or 3."),
        scale: int | None = typer.Option(
            None, min=1, help="nyc-midtown only: K x the 2013-01-03 morning's trips, drawn "
            "from all mornings with replacement and jittered up to 5 min (docs/demand.md)."),
        day: str | None = typer.Option(
            None, help="A day of the history (YYYY-MM-DD; nyc-midtown: a morning's date)."),
        seed: int = typer.Option(0, help="Seed of the synthetic history and of sampling."),
        history: Path | None = typer.Option(
            None, help="A real trip history (CSV/Parquet, request schema + day) to scale."),
        data: Path | None = typer.Option(None, help="Shared data directory."),
        out: Path = typer.Option(..., help="Request file to write (.csv or .parquet)."),
        force: bool = typer.Option(False, help="Replace an existing file at --out."),
    ) -> None:
        """Write the requests of a scenario's day and print a summary."""
        from microtransit.base.outputs import check_output_file
        from microtransit.config import Scenario
        from microtransit.demand import load_demand, read_history, write_requests
        from microtransit.demand.city_scale import MAX_SCALE, NYC_ZONE, nyc_scaled_morning
        from microtransit.errors import InputError
        from microtransit.schema import SettingError, rule_of, toml_repr

        seed_rule = rule_of(Scenario, "seed")  # the scenario's own: what numpy's generators take
        assert seed_rule is not None
        try:
            seed_rule.check("--seed", seed)
        except SettingError as exc:
            raise InputError(f"expected {exc.expected}, got {toml_repr(exc.value)}",
                             field="--seed") from None
        if scale is not None:
            if scale > MAX_SCALE:
                raise InputError(f"must be from 1 to {MAX_SCALE}, not {scale}", field="--scale")
            if zone != NYC_ZONE:
                raise InputError(f"--scale applies to {NYC_ZONE} only (the Atlanta zones "
                                 "scale with --ridership)", field="--scale")
            if history is not None or ridership != 1:
                raise InputError("--scale cannot be given with --history or --ridership",
                                 field="--scale")
        check_output_file(out, force=force)  # before any work

        z = _load_zone(zone, data)
        if scale is not None:
            d = nyc_scaled_morning(z, scale, seed=seed, day=day, data_dir=data)
        else:
            hist = read_history(history, z) if history is not None else None
            d = load_demand(z, ridership=ridership, day=day, data_dir=data, seed=seed,
                            history=hist)
        write_requests(d, z, out)
        s = d.summary()
        console = Console()
        level = f"x{scale} (scaled)" if scale is not None else f"x{ridership}"
        table = Table(title=f"{zone} {s['day'] or ''} {level}", show_header=False)
        table.add_row("trips", str(s["trips"]))
        table.add_row("users (persons)", str(s["users"]))
        table.add_row("station / direct trips",
                      f"{s['station_trips']} / {s['direct_trips']}"
                      + (f" (+{s['unknown_kind_trips']} untyped)" if s["unknown_kind_trips"]
                         else ""))
        table.add_row("distinct riders", str(s["distinct_riders"]))
        console.print(table)
        hours = Table(title="trips per hour")
        per_hour = s["trips_per_hour"]
        assert isinstance(per_hour, dict)
        for h in per_hour:
            hours.add_column(h[:2], justify="right")
        hours.add_row(*(str(c) for c in per_hour.values()))
        console.print(hours)
        console.print(f"wrote {out}")
