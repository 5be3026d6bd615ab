"""A run's config.toml reruns from any directory: file paths are stored absolute."""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from microtransit.cli import app
from microtransit.config import Scenario

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "my-zone"


def test_a_runs_config_reruns_from_another_directory(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MICROTRANSIT_CACHE", str(tmp_path / "cache"))
    town = tmp_path / "town"
    shutil.copytree(EXAMPLE, town)
    monkeypatch.chdir(town)  # relative paths, as a user types them
    res = CliRunner().invoke(app, ["run", "--zone", "my-zone.toml", "--requests", "my-day.csv",
                                   "--fleet", "2", "--sfl", "III", "--out", "runs/a", "--quiet"])
    assert res.exit_code == 0, res.output
    first = Scenario.from_toml(town / "runs/a/config.toml")
    assert first.zone == str(town / "my-zone.toml")
    assert first.requests_file == str(town / "my-day.csv")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    res = CliRunner().invoke(app, ["run", "--config", str(town / "runs/a/config.toml"),
                                   "--out", "b", "--quiet"])
    assert res.exit_code == 0, res.output
    for table in ("trips.parquet", "legs.parquet"):  # the same day, bit for bit
        pd.testing.assert_frame_equal(pd.read_parquet(elsewhere / "b" / table),
                                      pd.read_parquet(town / "runs/a" / table))
