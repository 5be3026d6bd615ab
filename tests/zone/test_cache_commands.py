"""The zone cache stays bounded: one bundle per zone, inputs and parameters (a new code
version replaces it), integers deflated, and ``cache list|clear`` touching only bundles
the tool wrote."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from microtransit.cli import app
from microtransit.zone import ZoneParams, cache_path, load_zone
from microtransit.zone import cache as zone_cache
from microtransit.zone.cache import cache_entries, clear_cache, read_zone


def test_a_new_code_version_replaces_the_bundle(synth_data: Path, cache_tmp: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    first = load_zone("west-atlanta", data_dir=synth_data)
    path = cache_path("west-atlanta", data_dir=synth_data)
    key = zone_cache.bundle_key(path)
    monkeypatch.setattr(zone_cache, "_code_digest", lambda: "another version")
    assert cache_path("west-atlanta", data_dir=synth_data) == path  # same file name
    again = load_zone("west-atlanta", data_dir=synth_data)  # rebuilt into it
    assert zone_cache.bundle_key(path) not in ("", key)
    np.testing.assert_array_equal(again.time_s, first.time_s)
    slow = ZoneParams(congestion_b=2.6)
    load_zone("west-atlanta", data_dir=synth_data, params=slow)  # other parameters: own file
    assert sorted(p.name for p in cache_tmp.iterdir()) == sorted(
        [path.name, cache_path("west-atlanta", data_dir=synth_data, params=slow).name])


def test_bundles_deflate_integers_and_read_back_bit_identical(synth_data: Path,
                                                              cache_tmp: Path) -> None:
    zone = load_zone("west-atlanta", data_dir=synth_data)
    path = cache_path("west-atlanta", data_dir=synth_data)
    with zipfile.ZipFile(path) as zf:
        kinds = {i.filename: i.compress_type for i in zf.infolist()}
    assert kinds["tables.next_hop.npy"] == zipfile.ZIP_DEFLATED
    assert kinds["graph.tail.npy"] == zipfile.ZIP_DEFLATED
    assert kinds["tables.ff_to_stop.npy"] == zipfile.ZIP_STORED
    back = read_zone(path)
    assert zone.tables is not None
    assert back.tables is not None
    assert back.tables.next_hop.dtype == zone.tables.next_hop.dtype
    for a, b in [(zone.tables.next_hop, back.tables.next_hop), (zone.time_s, back.time_s),
                 (zone.stop_node, back.stop_node), (zone.meta["edge_class"],
                                                    back.meta["edge_class"])]:
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)


def test_list_and_clear_touch_only_the_tools_bundles(synth_data: Path, cache_tmp: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    load_zone("west-atlanta", data_dir=synth_data)
    load_zone("belvedere", data_dir=synth_data)
    ours = sorted(p.name for p in cache_tmp.iterdir())
    # files that are not the tool's, some named like its bundles
    (cache_tmp / "zone-fake-000000000000.npz").write_bytes(b"not a zip")
    np.savez(cache_tmp / "zone-other-111111111111.npz", x=np.arange(3))  # an npz, no doc
    (cache_tmp / "notes.txt").write_text("keep me")
    outside = cache_tmp.parent / "elsewhere.npz"
    os.link(cache_tmp / ours[0], outside)  # the same bundle elsewhere is not in the cache
    (cache_tmp / "zone-link-222222222222.npz").symlink_to(outside)
    foreign = {"zone-fake-000000000000.npz", "zone-other-111111111111.npz", "notes.txt",
               "zone-link-222222222222.npz"}
    assert [e.path.name for e in cache_entries(cache_tmp)] == ours
    assert {e.zone for e in cache_entries(cache_tmp)} == {"west-atlanta", "belvedere"}
    monkeypatch.setenv("COLUMNS", "200")
    res = CliRunner().invoke(app, ["cache", "list"])
    assert res.exit_code == 0, res.output
    assert all(name in res.output for name in ours)
    assert "2 bundles" in res.output
    assert "zone-fake" not in res.output
    removed = clear_cache(cache_tmp, zone="belvedere")
    assert [e.zone for e in removed] == ["belvedere"]
    res = CliRunner().invoke(app, ["cache", "clear"])
    assert res.exit_code == 0, res.output
    assert "removed 1 zone bundle" in res.output
    assert {p.name for p in cache_tmp.iterdir()} == foreign
    assert (cache_tmp / "notes.txt").read_text() == "keep me"
    assert outside.is_file()
    assert clear_cache(cache_tmp / "missing") == []
