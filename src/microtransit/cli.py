"""The ``microtransit`` command line: thin commands over the public API.

Each command group lives in ``microtransit.commands.<name>`` and registers itself on
``app``; errors the package raises on purpose become one line on stderr and exit code 2.
"""

from __future__ import annotations

import importlib
import logging
import sys

import typer
from rich.console import Console
from rich.markup import escape

from microtransit.errors import AuditError, MicrotransitError

app = typer.Typer(
    name="microtransit",
    help="Simulate and optimize on-demand shuttle fleets (microtransit).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

COMMAND_MODULES = ("zone", "demand", "run", "sweep", "report", "plan", "cache", "map",
                   "audit", "gofs", "serve", "replay")


def _print_version(value: bool) -> None:
    if value:
        from importlib.metadata import version

        typer.echo(f"microtransit {version('microtransit')}")
        raise typer.Exit()


@app.callback()
def _options(
    version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                                 help="Print the version and exit."),
) -> None:
    """Simulate and optimize on-demand shuttle fleets (microtransit)."""

for _name in COMMAND_MODULES:
    importlib.import_module(f"microtransit.commands.{_name}").register(app)


# typer may ship its own copy of click: take the exception classes from typer itself
_USAGE_ERROR: type[Exception] = next(
    c for c in typer.BadParameter.__mro__ if c.__name__ == "UsageError")
_CLICK_ERROR: type[Exception] = next(
    c for c in typer.BadParameter.__mro__ if c.__name__ == "ClickException")


def _error(message: str) -> None:
    Console(stderr=True).print(f"[bold red]error:[/] {message}", highlight=False,
                               soft_wrap=True, markup=True)


def main() -> None:
    """Console-script entry point: a usage or input error is one line and exit code 2; a
    run that fails its audit, exit code 1."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        code = app(standalone_mode=False)
    except AuditError as exc:  # a run that broke a rule: not bad input
        _error(escape(str(exc)))
        sys.exit(1)
    except MicrotransitError as exc:
        _error(escape(str(exc)))
        sys.exit(2)
    except _USAGE_ERROR as exc:  # a bad flag or value, found by typer's own checks
        ctx = getattr(exc, "ctx", None)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        # a group given no command: typer has printed its help and left the message empty
        message = exc.format_message() or "missing command"  # type: ignore[attr-defined]
        _error(escape(message) + hint)
        sys.exit(2)
    except _CLICK_ERROR as exc:
        _error(escape(exc.format_message()))  # type: ignore[attr-defined]
        sys.exit(exc.exit_code)  # type: ignore[attr-defined]
    except OSError as exc:  # the system refused (disk full, permission): no traceback
        where = f"{exc.filename}: " if exc.filename else ""
        _error(escape(f"{where}{exc.strerror or exc}"))
        sys.exit(1)
    except typer.Abort:
        _error("interrupted")
        sys.exit(130)
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
