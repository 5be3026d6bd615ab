"""``microtransit map RUN --out F.html``: one run's tracks over its zone's roads."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from microtransit.cli import app

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "my-zone"


def test_map_draws_every_leg_of_one_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MICROTRANSIT_CACHE", str(tmp_path / "cache"))
    run = tmp_path / "run"
    res = CliRunner().invoke(app, [
        "run", "--zone", str(EXAMPLE / "my-zone.toml"), "--requests",
        str(EXAMPLE / "my-day.csv"), "--fleet", "2", "--sfl", "III", "--out", str(run),
        "--quiet"])
    assert res.exit_code == 0, res.output
    out = tmp_path / "tracks.html"
    res = CliRunner().invoke(app, ["map", str(run), "--out", str(out), "--no-tiles"])
    assert res.exit_code == 0, res.output
    text = out.read_text()
    legs = pd.read_parquet(run / "legs.parquet").dropna(
        subset=["from_lat", "from_lon", "to_lat", "to_lon"])
    found = re.search(r"var D = (\{.*\}), TRAIL = ", text, re.S)
    assert found is not None
    data = json.loads(found.group(1))
    assert len(data["legs"]) == len(legs) > 0
    assert data["vehicles"] == sorted(str(v) for v in legs["vehicle_id"].unique())
    assert "tile.openstreetmap.org" not in text  # --no-tiles: nothing from the network
    # an existing file is kept without --force; a directory that is no run is refused
    again = CliRunner().invoke(app, ["map", str(run), "--out", str(out)])
    assert again.exit_code != 0
    assert "exists; pass --force" in str(again.exception)
    bad = CliRunner().invoke(app, ["map", str(tmp_path), "--out", str(tmp_path / "x.html")])
    assert bad.exit_code != 0
    assert "not a run directory" in str(bad.exception)
    assert not (tmp_path / "x.html").exists()
