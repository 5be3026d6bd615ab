"""``microtransit serve token add``: issue an access token of the service (docs/service.md
"Tokens and roles")."""

from __future__ import annotations

import time
from pathlib import Path

import typer


def register_tokens(serve_app: typer.Typer) -> None:
    """Add ``token add`` to the ``serve`` group."""
    token_app = typer.Typer(no_args_is_help=True, add_completion=False,
                            help="Access tokens of a service's store.")
    serve_app.add_typer(token_app, name="token")

    @token_app.command("add")
    def add(
        role: str = typer.Option(..., help="rider | vehicle | operator"),
        vehicle: int | None = typer.Option(None, help="The vehicle of a vehicle token."),
        db: str | None = typer.Option(None, help="Store URL: sqlite:///PATH or "
                                      "postgresql://... (default: service.sqlite in --dir)"),
        dir: Path = typer.Option(Path("service"), "--dir",
                                 help="Service directory (the default SQLite store)."),
        expires_in: float | None = typer.Option(None, min=1.0, help="Seconds the token is "
                                                "valid (default: until the store is gone)."),
        label: str | None = typer.Option(None, help="A note kept with the token (who has it)."),
    ) -> None:
        """Issue a token and print it, alone on the last line (the store keeps only its
        hash: it cannot be shown again)."""
        import tomllib

        from microtransit.service.auth import Tokens
        from microtransit.service.store import Store, sqlite_url

        store = Store(db or sqlite_url(dir))
        try:
            scenario = store.get_meta("scenario")
            fleet = None if scenario is None else int(tomllib.loads(scenario).get("fleet", 4))
            expires = None if expires_in is None else time.time() + expires_in
            tid, token = Tokens(store).add(role, vehicle=vehicle, expires_at=expires,
                                           label=label, fleet=fleet)
        finally:
            store.close()
        what = f"vehicle {vehicle}" if role == "vehicle" else role
        typer.echo(f"token {tid}: {what}"
                   + ("" if expires_in is None else f", valid {expires_in:g} s"), err=True)
        typer.echo(token)
