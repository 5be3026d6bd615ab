"""Help texts say what they were written to say (rich markup must not eat them)."""

from __future__ import annotations

from importlib.metadata import version
from typing import Any

import click
import typer
from typer.testing import CliRunner

from microtransit.cli import app


def _commands(cmd: Any, path: str = "microtransit") -> list[tuple[str, Any]]:
    out = [(path, cmd)]
    if isinstance(cmd, click.Group):
        for name, sub in cmd.commands.items():
            out += _commands(sub, f"{path} {name}")
    return out


def test_no_help_text_holds_markup_that_rich_would_swallow() -> None:
    # "[default: 4]" in a help string is read as a rich markup tag and vanishes
    bad = []
    for path, cmd in _commands(typer.main.get_command(app)):
        texts = [cmd.help or ""] + [getattr(p, "help", None) or "" for p in cmd.params]
        bad += [f"{path}: {t!r}" for t in texts if "[" in t.replace("\\[", "")]
    assert bad == []


def test_run_help_shows_the_defaults() -> None:
    res = CliRunner().invoke(app, ["run", "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0
    for text in ("Number of shuttles (default 4).", "I, II, III, IV (default I).",
                 "Base day x 1, 2 or 3 (default 1).", "random generator (default 0).",
                 "waiting time (paper: 1).", "driving time (paper: 0)."):
        assert text in res.output


def test_version() -> None:
    res = CliRunner().invoke(app, ["--version"])
    assert res.exit_code == 0
    assert res.output.strip() == f"microtransit {version('microtransit')}"


def test_one_worker_is_singular() -> None:
    from microtransit.experiments.executors import workers_label

    assert (workers_label(1), workers_label(2)) == ("1 worker", "2 workers")
