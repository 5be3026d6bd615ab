"""``microtransit serve``: run the dispatcher as a service (docs/service.md)."""

from __future__ import annotations

from pathlib import Path

import typer

from microtransit.commands.run import FLAGS
from microtransit.config import Scenario


def build_service_scenario(zone: str | None, fleet: int | None, sfl: str | None,
                           preset: str | None, seed: int | None,
                           config: Path | None) -> Scenario:
    """The service's scenario: ``--config`` (or the defaults), then the flags given."""
    base = Scenario.from_toml(config) if config else Scenario()
    given = {"zone": zone, "fleet": fleet, "seed": seed,
             "sfl": None if sfl is None else sfl.upper(), "dispatch.preset": preset}
    return base.with_overrides({k: v for k, v in given.items() if v is not None},
                               names=FLAGS)


def register(app: typer.Typer) -> None:
    """Add the ``serve`` command to ``app`` (called by :mod:`microtransit.cli`)."""

    @app.command()
    def serve(
        zone: str | None = typer.Option(
            None, help="belvedere (default) | west-atlanta | nyc-midtown | SPEC.toml"),
        fleet: int | None = typer.Option(None, min=1, help="Number of shuttles (default 4)."),
        sfl: str | None = typer.Option(
            None, help="Shuttle functionality level I, II, III, IV (default I)."),
        preset: str | None = typer.Option(None, help="Dispatch preset: paper | service."),
        seed: int | None = typer.Option(None, help="Seed (driver response delays)."),
        config: Path | None = typer.Option(None, help="A scenario TOML; flags override it."),
        clock: str = typer.Option("virtual", help="virtual (time moves by POST "
                                  "/v1/clock/advance) | wall (the time of day)"),
        db: str | None = typer.Option(None, help="Store URL: sqlite:///PATH or "
                                      "postgresql://... (default: service.sqlite in --dir)"),
        dir: Path = typer.Option(Path("service"), "--dir",
                                 help="Service directory (the default SQLite store)."),
        host: str = typer.Option("127.0.0.1", help="Address to listen on."),
        port: int = typer.Option(8000, min=0, max=65535, help="Port to listen on."),
        data: Path | None = typer.Option(None, help="Shared data directory."),
    ) -> None:
        """Serve the dispatcher over HTTP (API v1), every input and decision stored."""
        import threading

        import uvicorn

        from microtransit.base.paths import data_dir
        from microtransit.service import Service, Store, create_app, sqlite_url
        from microtransit.zone import load_zone
        from microtransit.zone.custom import is_spec_path

        scenario = build_service_scenario(zone, fleet, sfl, preset, seed, config)
        data_path = data if is_spec_path(scenario.zone) else data_dir(data)
        loaded = load_zone(scenario.zone, data_dir=data_path)
        store = Store(db or sqlite_url(dir))
        svc = Service(loaded, scenario, store, clock=clock)
        stop = threading.Event()
        ticker = None
        if clock == "wall":
            ticker = threading.Thread(target=svc.run_wall_clock, args=(stop,), daemon=True)
            ticker.start()
        typer.echo(f"microtransit serve: {scenario.zone}, {scenario.fleet} shuttles, SFL "
                   f"{scenario.sfl}, {clock} clock, store {store.url}; {svc.restored} stored "
                   f"inputs replayed; http://{host}:{port}/v1/health", err=True)
        try:
            uvicorn.run(create_app(svc), host=host, port=port, log_level="warning")
        finally:
            stop.set()
            if ticker is not None:
                ticker.join(timeout=5)
            store.close()
