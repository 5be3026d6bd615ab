"""``microtransit zone stops``: every stop's id, name, kind, coordinates and idle flag."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from microtransit.cli import app
from microtransit.zone import load_zone

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "my-zone" / "my-zone.toml"


def test_zone_stops_lists_every_stop_with_the_virtual_ones(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MICROTRANSIT_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("COLUMNS", "160")
    out = tmp_path / "stops.csv"
    res = CliRunner().invoke(app, ["zone", "stops", str(EXAMPLE), "--csv", str(out)])
    assert res.exit_code == 0, res.output
    zone = load_zone(EXAMPLE)
    df = pd.read_csv(out, dtype=str, keep_default_na=False)
    assert list(df.columns) == ["stop_id", "stop_name", "kind", "lat", "lon", "idle"]
    assert tuple(df.stop_id) == zone.stop_id  # zone order, 24 stops
    assert list(df.kind).count("new") == 15
    assert [s for s in df.stop_id if s.startswith("new-")] == [f"new-{k:03d}"
                                                               for k in range(1, 16)]
    assert sorted(df.stop_id[df.idle == "yes"]) == sorted(zone.stop_id[int(i)]
                                                         for i in zone.idle_stops)
    assert df.lat.astype(float).to_numpy() == pytest.approx(zone.stop_lat, abs=1e-6)
    assert df.lon.astype(float).to_numpy() == pytest.approx(zone.stop_lon, abs=1e-6)
    assert "new-015" in res.output
    assert "Central Station" in res.output
    # an existing file is not replaced without --force
    again = CliRunner().invoke(app, ["zone", "stops", str(EXAMPLE), "--csv", str(out)])
    assert again.exit_code != 0
    assert "exists; pass --force" in str(again.exception)
