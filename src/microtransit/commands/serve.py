"""``microtransit serve``: run the dispatcher as a service (docs/service.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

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
    """Add the ``serve`` command to ``app`` (called by :mod:`microtransit.cli`), with its
    ``token`` subcommands (:mod:`microtransit.commands.serve_token`)."""
    from microtransit.commands.serve_token import register_tokens

    serve_app = typer.Typer(no_args_is_help=False, add_completion=False)
    app.add_typer(serve_app, name="serve")
    register_tokens(serve_app)

    @serve_app.callback(invoke_without_command=True)
    def serve(
        ctx: typer.Context,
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
        lookahead: str | None = typer.Option(
            None, help="epoch (default: each epoch decided as it starts, the vehicle model "
            "one epoch ahead) | none (decided once the clock passes its end, after the "
            "vehicles' reports: no-shows, acknowledgements)"),
        acknowledge: str = typer.Option(
            "off", help="off (drivers respond after the sampled delay) | required (SFL I, "
            "II: a driver given work acts once it posts 'acknowledged'; implies "
            "--lookahead none)"),
        db: str | None = typer.Option(None, help="Store URL: sqlite:///PATH or "
                                      "postgresql://... (default: service.sqlite in --dir)"),
        dir: Path = typer.Option(Path("service"), "--dir",
                                 help="Service directory (the default SQLite store)."),
        host: str = typer.Option("127.0.0.1", help="Address to listen on."),
        port: int = typer.Option(8000, min=0, max=65535, help="Port to listen on."),
        data: Path | None = typer.Option(None, help="Shared data directory."),
        rate: float = typer.Option(50.0, min=0.1, help="Requests a second each token (or "
                                   "client address) may make; past it, 429."),
        burst: int = typer.Option(100, min=1, help="Requests above --rate a token may make "
                                  "at once."),
        wait_time_by: str = typer.Option(
            "insertion", help="Who decides the GOFS wait_time quote: insertion (cheapest "
            "insertion) | dispatcher (the service's own, on a copy of the day)."),
        sqlite_synchronous: str = typer.Option(
            "full", help="A SQLite store's PRAGMA synchronous: full (every commit on disk "
            "before its reply) | normal (WAL synced at checkpoints: survives a crash of the "
            "process, not of the machine)."),
        decisions: str = typer.Option(
            "thread", help="Where the epochs' decisions are made: thread (in the "
            "server's process) | process (a child process of their own: API calls do "
            "not wait for them on the interpreter lock)."),
        decisions_nice: int | None = typer.Option(
            None, min=0, max=19, help="With --decisions process: how much lower the "
            "decision process's scheduling priority is (os.nice), so API calls get the CPU "
            "first; default 0, the server's."),
        commit: str = typer.Option(
            "each", help="each (every input committed alone, in turn) | group (the inputs "
            "of concurrent calls committed together in one transaction, each answered "
            "once it is stored)."),
        switch_interval_ms: float = typer.Option(
            0.5, min=0.05, max=100.0, help="How long a thread may hold Python's interpreter "
            "lock before another waiting for it is let in (sys.setswitchinterval), in ms "
            "(Python's own: 5); shorter, an API call waits less for an epoch's work."),
        ssl_certfile: Path | None = typer.Option(None, help="TLS: the certificate (PEM), "
                                                 "passed to uvicorn."),
        ssl_keyfile: Path | None = typer.Option(None, help="TLS: the private key (PEM), "
                                                "passed to uvicorn."),
    ) -> None:
        """Serve the dispatcher over HTTP (API v1), every input and decision stored.

        'serve token add' issues the access tokens (docs/service.md).
        """
        if ctx.invoked_subcommand is not None:
            return
        import gc
        import signal
        import sys
        import threading

        import uvicorn

        from microtransit.base.paths import data_dir
        from microtransit.errors import InputError
        from microtransit.gofs.wait_time import QUOTE_BY
        from microtransit.service import Service, Store, create_app, sqlite_url
        from microtransit.service.auth import RateLimiter
        from microtransit.service.core import twin_options
        from microtransit.service.decider import DECISIONS, DECISIONS_NICE
        from microtransit.service.journal import COMMITS
        from microtransit.service.store import SQLITE_SYNCHRONOUS

        if wait_time_by not in QUOTE_BY:  # before the store is opened (or made)
            raise InputError(f"unknown wait-time rule {wait_time_by!r}: "
                             f"{' or '.join(QUOTE_BY)}", field="--wait-time-by")
        if sqlite_synchronous not in SQLITE_SYNCHRONOUS:
            raise InputError(f"unknown synchronous {sqlite_synchronous!r}: "
                             f"{' or '.join(SQLITE_SYNCHRONOUS)}", field="--sqlite-synchronous")
        if decisions not in DECISIONS:
            raise InputError(f"unknown place for decisions {decisions!r}: "
                             f"{' or '.join(DECISIONS)}", field="--decisions")
        if commit not in COMMITS:
            raise InputError(f"unknown commit {commit!r}: {' or '.join(COMMITS)}",
                             field="--commit")
        if (ssl_certfile is None) != (ssl_keyfile is None):
            raise InputError("TLS needs both the certificate and the key",
                             field="--ssl-keyfile" if ssl_keyfile is None else "--ssl-certfile")
        from microtransit.fleet import naming_the_scenario_file, vehicle_specs
        from microtransit.zone import load_zone
        from microtransit.zone.custom import is_spec_path

        scenario = build_service_scenario(zone, fleet, sfl, preset, seed, config)
        data_path = data if is_spec_path(scenario.zone) else data_dir(data)
        loaded = load_zone(scenario.zone, data_dir=data_path)
        with naming_the_scenario_file(config):  # the groups' stop ids, before the store opens
            vehicle_specs(scenario.fleet_groups, fleet=scenario.fleet,
                          seats=scenario.dispatch.capacity, stop_index=loaded.stop_index,
                          zone_name=loaded.name)
        twin_options(scenario, lookahead, acknowledge)  # before the store is opened (or made)
        store = Store(db or sqlite_url(dir), synchronous=sqlite_synchronous)
        svc = Service(loaded, scenario, store, clock=clock, decisions=decisions,
                      lookahead=lookahead, acknowledge=acknowledge,
                      wait_time_by=wait_time_by,  # type: ignore[arg-type]
                      decisions_nice=(DECISIONS_NICE if decisions_nice is None
                                      else decisions_nice), commit=commit)
        stop = threading.Event()
        ticker = None
        if clock == "wall":
            ticker = threading.Thread(target=svc.run_wall_clock, args=(stop,), daemon=True)
            ticker.start()
        typer.echo(f"microtransit serve: {scenario.zone}, {scenario.fleet} shuttles, SFL "
                   f"{scenario.sfl}, {clock} clock, lookahead {svc.lookahead}, acknowledgements "
                   f"{svc.acknowledge}, store {store.url} (commit {commit}); {svc.restored} "
                   f"stored inputs replayed; http://{host}:{port}/v1/health", err=True)
        signalled: list[int] = []
        try:
            tls = {} if ssl_certfile is None else {"ssl_certfile": str(ssl_certfile),
                                                   "ssl_keyfile": str(ssl_keyfile)}
            served = uvicorn.Config(create_app(svc, limiter=RateLimiter(rate, burst)),
                                    host=host, port=port, log_level="warning",
                                    **tls)  # type: ignore[arg-type]
            # uvicorn answers the calls under way, then raises the signal again: this
            # handler then ends the command through the clean-up below, exit code 0
            previous = signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
            server = _stopping_server_class()(served, svc, signalled)
            # what start-up built (the zone, its tables, the state replayed) lives all day:
            # kept out of the collector's full passes, each of which stopped every call
            # for 250 ms at the load target (docs/service.md "Load")
            gc.collect()
            gc.freeze()
            # an API call gives up the interpreter lock at every wait on its socket or the
            # store, and gets it back only when the thread holding it (an epoch's engine
            # work) lets go: at most this long each time (docs/service.md "Load")
            sys.setswitchinterval(switch_interval_ms / 1000.0)
            try:
                server.run()
            except KeyboardInterrupt:  # SIGINT, raised again the same way
                pass
            finally:
                signal.signal(signal.SIGTERM, previous)
            if not server.started and not signalled:
                sys.exit(3)  # as uvicorn.run: it could not start (the port is taken, say)
        finally:
            stop.set()
            svc.close()  # ends the decision process; what is queued is committed
            if ticker is not None:
                ticker.join(timeout=5)
            store.close()
            if signalled:
                typer.echo(f"microtransit serve: stopped ({signal.Signals(signalled[0]).name}"
                           f"); {svc.journal.committed} inputs stored since the start, store "
                           "closed", err=True)


def _stopping_server_class() -> type:
    """:class:`uvicorn.Server` that, on SIGTERM or SIGINT, tells the service at once
    (it refuses new inputs, and an epoch's decision under way in the decision process
    ends: docs/service.md "Stopping") before uvicorn's own graceful shutdown."""
    import uvicorn

    class StoppingServer(uvicorn.Server):
        def __init__(self, config: uvicorn.Config, svc: Any, signalled: list[int]) -> None:
            super().__init__(config)
            self.svc = svc
            self.signalled = signalled

        def handle_exit(self, sig: int, frame: Any) -> None:
            self.signalled.append(sig)
            self.svc.begin_stop()
            super().handle_exit(sig, frame)

    return StoppingServer
