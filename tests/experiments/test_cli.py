from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from microtransit.cli import app


def test_sweep_cli_reports_bad_grid_file(tmp_path: Path) -> None:
    grid = tmp_path / "g.toml"
    grid.write_text("[[product]]\nfleet = [0]\n")
    res = CliRunner().invoke(app, ["sweep", str(grid), "--out", str(tmp_path / "o")])
    assert res.exit_code != 0
    assert "product[1].fleet" in str(res.exception)


def test_sweep_cli_rejects_scheduler_without_dask(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["sweep", "paper", "--out", str(tmp_path / "o"),
                                   "--executor", "serial", "--scheduler", "tcp://x:1"])
    assert res.exit_code != 0
    assert "scheduler" in str(res.exception)


def test_report_cli_on_empty_dir(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["report", str(tmp_path)])
    assert res.exit_code != 0
    assert "not a sweep directory" in str(res.exception)
    assert list(tmp_path.iterdir()) == []  # nothing created
