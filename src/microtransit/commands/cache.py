"""``microtransit cache list|clear``: the zone bundles the tool keeps in its cache."""

from __future__ import annotations

import datetime as dt

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table


def register(app: typer.Typer) -> None:
    """Add the ``cache`` group (``list``, ``clear``) to ``app``."""
    cache_app = typer.Typer(
        help="List or clear the built zones cached in the user cache directory "
             "($MICROTRANSIT_CACHE to move it).", no_args_is_help=True)

    @cache_app.command("list")
    def list_() -> None:
        """List the cached zone bundles: file, zone, size, when written."""
        from microtransit.base.paths import cache_dir
        from microtransit.zone.cache import cache_entries

        root = cache_dir(create=False)
        entries = cache_entries(root)
        table = Table(title=f"zone cache {escape(str(root))}")
        for col in ("file", "zone", "MB", "written (UTC)"):
            table.add_column(col, justify="right" if col == "MB" else "left")
        for e in entries:
            when = dt.datetime.fromtimestamp(e.modified, dt.UTC).strftime("%Y-%m-%d %H:%M")
            table.add_row(escape(e.path.name), escape(e.zone), f"{e.bytes / 1e6:.1f}", when)
        console = Console()
        console.print(table)
        total = sum(e.bytes for e in entries)
        console.print(f"{len(entries)} bundle{'' if len(entries) == 1 else 's'}, "
                      f"{total / 1e6:.1f} MB", highlight=False, markup=False)

    @cache_app.command("clear")
    def clear(
        zone: str | None = typer.Option(None, help="Only the bundles of this zone "
                                                   "(its name, e.g. belvedere or my-town)."),
    ) -> None:
        """Remove the cached zone bundles (only files the tool wrote; zones rebuild when
        next used)."""
        from microtransit.base.paths import cache_dir
        from microtransit.zone.cache import clear_cache

        root = cache_dir(create=False)
        removed = clear_cache(root, zone=zone)
        total = sum(e.bytes for e in removed)
        Console().print(f"removed {len(removed)} zone bundle{'' if len(removed) == 1 else 's'}"
                        f" ({total / 1e6:.1f} MB) from {root}", highlight=False, markup=False)

    app.add_typer(cache_app, name="cache")
