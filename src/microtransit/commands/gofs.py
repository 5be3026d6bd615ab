"""``microtransit gofs --zone Z --out DIR``: a zone's GOFS feed files, without a server."""

from __future__ import annotations

import datetime as dt
import os
import time
from pathlib import Path

import typer
from rich.console import Console

from microtransit.errors import InputError

#: The reproducible-builds variable: when set, the feed's ``last_updated``.
SOURCE_DATE_EPOCH = "SOURCE_DATE_EPOCH"


def _date(text: str | None, flag: str) -> dt.date | None:
    if text is None:
        return None
    try:
        return dt.datetime.strptime(text, "%Y-%m-%d").date()
    except ValueError:
        raise InputError(f"expected a date YYYY-MM-DD, got {text!r}", field=flag) from None


def _last_updated(given: int | None) -> int:
    """``--last-updated``, else ``$SOURCE_DATE_EPOCH``, else now."""
    if given is not None:
        return given
    env = os.environ.get(SOURCE_DATE_EPOCH)
    if env is not None:
        try:
            return int(env)
        except ValueError:
            raise InputError(f"expected POSIX seconds, got {env!r}",
                             field=SOURCE_DATE_EPOCH) from None
    return int(time.time())


#: The flag of each feed setting: errors name the flag.
FLAGS = {"timezone": "--timezone", "start_date": "--start-date", "end_date": "--end-date",
         "days": "--days", "base_url": "--base-url", "last_updated": "--last-updated",
         "name": "--name"}


def register(app: typer.Typer) -> None:
    """Add the ``gofs`` command to ``app`` (called by :mod:`microtransit.cli`)."""

    @app.command("gofs")
    def gofs(
        zone: str | None = typer.Option(
            None, help="belvedere (default) | west-atlanta | nyc-midtown | SPEC.toml"),
        out: Path = typer.Option(..., "--out", help="Feed directory to write (new, empty, "
                                 "or an earlier feed with --force)."),
        config: Path | None = typer.Option(None, help="A scenario TOML (seats, service "
                                           "hours); --zone overrides its zone."),
        base_url: str = typer.Option("http://127.0.0.1:8000/gofs/1/en/",
                                     help="Where the files will be served (gofs.json "
                                     "links there)."),
        name: str | None = typer.Option(None, help="The service's name for riders."),
        timezone: str | None = typer.Option(None, help="IANA time zone (built-in zones: "
                                            "America/New_York)."),
        start_date: str | None = typer.Option(None, help="First service day, YYYY-MM-DD."),
        end_date: str | None = typer.Option(None, help="Last service day, YYYY-MM-DD."),
        days: str | None = typer.Option(None, help="Service weekdays, e.g. mon,tue,wed,"
                                        "thu,fri (the default)."),
        last_updated: int | None = typer.Option(
            None, help="The feed's last_updated, POSIX seconds (default "
            "$SOURCE_DATE_EPOCH, else now)."),
        force: bool = typer.Option(False, help="Replace an earlier feed directory at --out."),
        data: Path | None = typer.Option(None, help="Shared data directory (for the zone)."),
    ) -> None:
        """Write a zone's GOFS v1.0 feed: gofs.json and the static files it lists.

        The files are those `microtransit serve` publishes at /gofs/1/en/; the dynamic
        wait_time query needs the running service.
        """
        from microtransit.base.outputs import check_output_dir, output_dir
        from microtransit.config import Scenario
        from microtransit.gofs import build_feed, feed_settings, write_feed
        from microtransit.zone import load_zone
        from microtransit.zone.catalog import check_zone_name

        base = Scenario.from_toml(config) if config else Scenario()
        scenario = base.with_overrides({"zone": zone} if zone else {}, names={"zone": "--zone"})
        try:
            check_zone_name(scenario.zone)
        except InputError as exc:
            raise InputError(exc.reason, field="--zone") from None
        try:
            settings = feed_settings(
                scenario.zone, last_updated=_last_updated(last_updated), name=name,
                timezone=timezone, start_date=_date(start_date, "--start-date"),
                end_date=_date(end_date, "--end-date"), base_url=base_url,
                days=None if days is None else tuple(d.strip().lower()
                                                     for d in days.split(",") if d.strip()))
        except InputError as exc:
            raise InputError(exc.reason, field=FLAGS.get(exc.field or "", exc.field)) from None
        check_output_dir(out, "gofs", force=force)  # before any work
        docs = build_feed(load_zone(scenario.zone, data_dir=data), scenario, settings)
        with output_dir(out, "gofs", force=force) as tmp:
            write_feed(docs, tmp)
        Console().print(f"wrote {len(docs)} GOFS files to {out}", highlight=False,
                        markup=False)
