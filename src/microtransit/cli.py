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

from microtransit.errors import MicrotransitError

app = typer.Typer(
    name="microtransit",
    help="Simulate and optimize on-demand shuttle fleets (microtransit).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

COMMAND_MODULES = ("zone", "demand", "run", "sweep", "report")

for _name in COMMAND_MODULES:
    try:
        _module = importlib.import_module(f"microtransit.commands.{_name}")
    except ModuleNotFoundError as exc:  # a command group not built yet
        if exc.name != f"microtransit.commands.{_name}":
            raise
        continue
    _module.register(app)


def main() -> None:
    """Console-script entry point."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        app()
    except MicrotransitError as exc:
        Console(stderr=True).print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
