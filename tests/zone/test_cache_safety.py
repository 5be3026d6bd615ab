"""The zone cache trusts only its own bundle, and an unusable cache never fails a run."""

from __future__ import annotations

import logging
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from microtransit.zone import ZoneParams, cache_path, load_zone
from microtransit.zone.cache import bundle_key


def test_a_bundle_copied_over_another_is_rebuilt(synth_data: Path, cache_tmp: Path,
                                                 caplog: pytest.LogCaptureFixture) -> None:
    base = load_zone("west-atlanta", data_dir=synth_data)
    slow_params = ZoneParams(congestion_b=2.6)
    slow = load_zone("west-atlanta", data_dir=synth_data, params=slow_params)
    path = cache_path("west-atlanta", data_dir=synth_data)
    other = cache_path("west-atlanta", data_dir=synth_data, params=slow_params)
    assert bundle_key(path) != bundle_key(other) != ""
    shutil.copyfile(other, path)  # someone's copy of another bundle under this name
    with caplog.at_level(logging.WARNING, logger="microtransit"):
        again = load_zone("west-atlanta", data_dir=synth_data)
    assert "not a bundle of these inputs" in caplog.text
    np.testing.assert_array_equal(again.time_s, base.time_s)
    assert not np.array_equal(again.time_s, slow.time_s)
    assert bundle_key(path) == bundle_key(cache_path("west-atlanta", data_dir=synth_data))


@pytest.mark.parametrize("damage", ["cache is a file", "bundle path is a directory",
                                    "cache under a file"])
def test_an_unusable_cache_degrades_to_no_cache(synth_data: Path, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch,
                                                caplog: pytest.LogCaptureFixture,
                                                damage: str) -> None:
    cache = tmp_path / "cache"
    monkeypatch.setenv("MICROTRANSIT_CACHE", str(cache))
    if damage == "cache is a file":
        cache.write_text("not a directory")
    elif damage == "cache under a file":
        (tmp_path / "f").write_text("x")
        monkeypatch.setenv("MICROTRANSIT_CACHE", str(tmp_path / "f" / "cache"))
    else:
        cache_path("west-atlanta", data_dir=synth_data).mkdir(parents=True)
    with caplog.at_level(logging.WARNING, logger="microtransit"):
        zone = load_zone("west-atlanta", data_dir=synth_data)
    assert zone.n_stops == 12
    assert caplog.records, "the degraded cache is reported"
    if damage == "cache is a file":
        assert cache.read_text() == "not a directory"  # not the tool's: left alone


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes through read-only modes")
def test_a_read_only_cache_degrades_to_no_cache(synth_data: Path, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    cache = tmp_path / "cache"
    cache.mkdir()
    cache.chmod(0o500)
    monkeypatch.setenv("MICROTRANSIT_CACHE", str(cache))
    try:
        assert load_zone("west-atlanta", data_dir=synth_data).n_stops == 12
    finally:
        cache.chmod(0o700)


def test_a_full_disk_while_caching_is_not_a_failed_run(synth_data: Path, cache_tmp: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    import microtransit.zone.cache as cache_module

    def full(*args: object, **kwargs: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(cache_module, "atomic_write", full)
    zone = load_zone("west-atlanta", data_dir=synth_data)
    assert zone.n_stops == 12
    assert not list(cache_tmp.glob("*.npz"))
