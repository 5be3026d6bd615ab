"""``microtransit demand`` writes the file and prints the summary."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

import microtransit.zone
from microtransit.cli import app
from microtransit.demand import read_requests
from microtransit.zone import Zone

from .conftest import station_grid


@pytest.fixture
def fake_zones(monkeypatch: pytest.MonkeyPatch) -> None:
    def load_zone(name: str, *, data_dir: object = None) -> Zone:
        return station_grid(name)

    monkeypatch.setattr(microtransit.zone, "load_zone", load_zone, raising=False)


def test_demand_command(fake_zones: None, tmp_path: Path) -> None:
    out = tmp_path / "req.csv"
    res = CliRunner().invoke(app, ["demand", "belvedere", "--ridership", "2", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "78" in res.output
    assert "trips per hour" in res.output
    d = read_requests(out, station_grid("belvedere"))
    assert d.n_requests == 78
    assert d.day == "2022-08-31"


def test_demand_command_rejects_bad_level(fake_zones: None, tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["demand", "belvedere", "--ridership", "4",
                                   "--out", str(tmp_path / "x.csv")])
    assert res.exit_code != 0
