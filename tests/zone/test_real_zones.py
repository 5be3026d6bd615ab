"""The three built-in zones, on the raw data where it is beside the checkout, else on the
shipped inputs (the same zones: tests/zone/test_shipped.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely

from microtransit.zone import load_zone


@pytest.mark.parametrize(("name", "total", "idle", "stations"),
                         [("belvedere", 465, 4, 4), ("west-atlanta", 485, 3, 3)])
def test_atlanta_zone_counts(data_dir: Path, name: str, total: int, idle: int,
                             stations: int) -> None:
    z = load_zone(name, data_dir=data_dir)
    kinds = np.asarray(z.stop_kind)
    assert z.n_stops == total
    assert len(z.idle_stops) == idle
    assert int(np.sum(kinds == "station")) == stations
    assert int(np.sum(kinds == "new")) == total - int(np.sum(kinds != "new"))
    # every idle hint is a rail station except Belvedere's plaza hint
    assert int(np.sum(kinds[z.idle_stops] == "station")) == 3
    # no unreachable stop pair, no zero-time pair of distinct stops
    off = ~np.eye(z.n_stops, dtype=bool)
    assert np.all(np.isfinite(z.time_s))
    assert np.all(z.time_s[off] > 0)
    # stops inside the polygon (on-street stops may sit up to the snap tolerance outside)
    buffered = z.polygon.buffer(30 / 111_000)
    assert shapely.contains_xy(buffered, z.stop_lon, z.stop_lat).all()
    assert shapely.contains_xy(z.polygon, z.stop_lon[kinds == "new"],
                               z.stop_lat[kinds == "new"]).all()
    # a leg starts and ends at its stops and follows graph nodes
    leg = z.leg(int(z.idle_stops[0]), z.n_stops - 1)
    assert (leg.lat[0], leg.lon[0]) == (z.stop_lat[z.idle_stops[0]], z.stop_lon[z.idle_stops[0]])
    assert (leg.lat[-1], leg.lon[-1]) == (z.stop_lat[-1], z.stop_lon[-1])
    assert np.all(np.diff(leg.cum_s) >= 0)


def test_nyc_midtown(data_dir: Path) -> None:
    z = load_zone("nyc-midtown", data_dir=data_dir)
    assert z.n_stops == 168
    assert z.graph is None
    assert np.all(np.isfinite(z.time_s))
    assert np.all(z.time_s[~np.eye(168, dtype=bool)] > 0)
    assert len(z.idle_stops) == 4
