"""The shipped inputs: a clone or a wheel runs the built-in zones with no raw data, and
what it ships is what the raw data builds (docs/zones.md, "Shipped inputs")."""

from __future__ import annotations

import fnmatch
import hashlib
import json
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

from microtransit.base import paths
from microtransit.base.paths import SHIPPED_DATA, SHIPPED_MANIFEST
from microtransit.config import Scenario
from microtransit.demand import load_demand, nyc_trip_files
from microtransit.demand.nyc import shipped_mornings
from microtransit.errors import InputError
from microtransit.sim.run import run_scenario
from microtransit.zone import (
    ZONE_NAMES,
    Zone,
    ZoneParams,
    build_zone,
    grid_zone,
    load_zone,
)
from microtransit.zone import cache as zone_cache
from microtransit.zone.cache import read_zone, save_zone
from microtransit.zone.shipped import DERIVATION, SHIPPED_FORMAT

REPO = Path(__file__).resolve().parents[2]
TIMING = {"wall_s", "dispatch_s_mean", "dispatch_s_p95", "dispatch_s_max"}


def zone_arrays(zone: Zone) -> dict[str, np.ndarray]:
    out = {"stop_lat": zone.stop_lat, "stop_lon": zone.stop_lon, "ff_s": zone.ff_s,
           "dist_m": zone.dist_m, "idle_stops": zone.idle_stops}
    for owner, prefix in ((zone.graph, "graph"), (zone.tables, "tables")):
        if owner is not None:
            out.update({f"{prefix}.{f}": v for f, v in vars(owner).items()})
    for f in ("stop_node", "access_m"):
        if getattr(zone, f) is not None:
            out[f] = getattr(zone, f)
    out.update({f"meta.{k}": v for k, v in zone.meta.items() if isinstance(v, np.ndarray)})
    return out


def assert_same_zone(got: Zone, want: Zone) -> None:
    """Bit-identical: every array (values and dtype), ids, names, kinds, polygon, meta."""
    a, b = zone_arrays(got), zone_arrays(want)
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].dtype == b[k].dtype, k
        np.testing.assert_array_equal(a[k], b[k], err_msg=k, strict=True)
    assert (got.name, got.stop_id, got.stop_name, got.stop_kind) == \
        (want.name, want.stop_id, want.stop_name, want.stop_kind)
    assert (got.congestion_a_s, got.congestion_b) == (want.congestion_a_s, want.congestion_b)
    assert (got.polygon is None) == (want.polygon is None)
    if got.polygon is not None:
        assert got.polygon.wkb == want.polygon.wkb
    plain = [{k: v for k, v in z.meta.items() if not isinstance(v, np.ndarray)}
             for z in (got, want)]
    assert json.dumps(plain[0], sort_keys=True) == json.dumps(plain[1], sort_keys=True)


@pytest.fixture
def no_raw(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """As in a clone with nothing beside it: no --data, no $MICROTRANSIT_DATA, no ../shared."""
    monkeypatch.delenv(paths.DATA_ENV, raising=False)
    monkeypatch.setattr(paths, "raw_data_candidates", lambda: [tmp_path / "no-shared"])
    monkeypatch.setenv(paths.CACHE_ENV, str(tmp_path / "cache"))


# --------------------------------------------------------------------------------------
# Always run: the shipped files are in the repository (and so in the wheel)
def test_without_raw_data_the_shipped_inputs_are_used(no_raw: None, tmp_path: Path) -> None:
    assert paths.data_dir() == SHIPPED_DATA
    # an explicit directory or $MICROTRANSIT_DATA still wins, and must exist
    with pytest.raises(InputError, match="data directory not found"):
        paths.data_dir(tmp_path / "missing")
    z = load_zone("nyc-midtown")
    assert (z.n_stops, len(z.idle_stops), z.graph) == (168, 4, None)
    mornings = shipped_mornings(paths.data_dir())
    assert list(mornings) == ["2013-01-02", "2013-01-03", "2013-01-04"]
    # a morning is found by its date, or by the taxi file it was derived from
    by_name = load_demand(z, day="taxiDataDAR_manhattan_midtown_2_0")
    d = load_demand(z, day="2013-01-03")
    assert by_name.request_id == d.request_id
    assert d.day == "2013-01-03"
    assert d.n_requests > 2500
    assert 6 * 3600 <= d.t_request.min() <= d.t_request.max() <= 9 * 3600


def test_shipped_road_zone_recomputes_its_tables(no_raw: None, tmp_path: Path) -> None:
    z = load_zone("belvedere")
    assert z.n_stops == 465
    assert z.graph is not None
    assert z.tables is not None
    assert z.stop_node is not None
    # the recomputed tables agree with the stops' matrices and their coordinates:
    # ff_s[i, j] is the time from stop i's node to stop j
    want = z.tables.ff_to_stop[:, z.stop_node].T.copy()
    np.fill_diagonal(want, 0.0)
    np.testing.assert_array_equal(z.ff_s, want)
    np.testing.assert_array_equal(z.stop_lat, z.graph.node_lat[z.stop_node])
    # the second load is the cache's full bundle, equal to the first
    assert_same_zone(load_zone("belvedere"), z)


def test_shipped_inputs_survive_an_unrelated_code_edit(no_raw: None,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """The cache key hashes the zone code; the shipped bundles are not keyed by it."""
    first = load_zone("west-atlanta")
    monkeypatch.setattr(zone_cache, "_code_digest", lambda: "edited")
    assert_same_zone(load_zone("west-atlanta"), first)


def test_shipped_inputs_refuse_what_they_cannot_give(no_raw: None) -> None:
    with pytest.raises(InputError, match="need the raw data") as info:
        load_zone("belvedere", params=ZoneParams(congestion_b=2.0))
    assert info.value.field == "congestion_b"
    with pytest.raises(InputError, match="building zone 'belvedere' needs the raw data"):
        build_zone("belvedere")


@pytest.mark.parametrize(("key", "value"), [("derivation", DERIVATION + 1),
                                            ("format", SHIPPED_FORMAT + 1)])
def test_a_stale_manifest_is_one_clear_error(tmp_path: Path, key: str, value: int,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(paths.CACHE_ENV, str(tmp_path / "cache"))
    copy = tmp_path / "shipped"
    shutil.copytree(SHIPPED_DATA, copy)
    doc = json.loads((copy / SHIPPED_MANIFEST).read_text())
    doc[key] = value
    (copy / SHIPPED_MANIFEST).write_text(json.dumps(doc))
    with pytest.raises(InputError, match=r"derive_zone_inputs\.py") as info:
        load_zone("nyc-midtown", data_dir=copy)
    assert info.value.field == key


def test_manifest_matches_the_shipped_files() -> None:
    doc = json.loads((SHIPPED_DATA / SHIPPED_MANIFEST).read_text())
    assert (doc["format"], doc["derivation"]) == (SHIPPED_FORMAT, DERIVATION)
    assert sorted(doc["zones"]) == sorted(ZONE_NAMES)
    shipped = {str(p.relative_to(SHIPPED_DATA)) for p in SHIPPED_DATA.rglob("*") if p.is_file()}
    assert shipped == {*doc["outputs"], SHIPPED_MANIFEST, "PROVENANCE.md"}
    for rel, info in doc["outputs"].items():
        blob = (SHIPPED_DATA / rel).read_bytes()
        assert (len(blob), hashlib.sha256(blob).hexdigest()) == (info["bytes"], info["sha256"])
    assert sum(v["bytes"] for v in doc["outputs"].values()) < 3_000_000  # a few MB at most
    text = (SHIPPED_DATA / "PROVENANCE.md").read_text()
    for source in doc["sources"]:
        assert f"`{source}`" in text
    for credit in ("© OpenStreetMap contributors", "ODbL", "Atlanta Regional Commission",
                   "MARTA", "martiniradi/DeviatedFixedRouteMicrotransit"):
        assert credit in text


def test_package_data_globs_cover_every_shipped_file() -> None:
    """The wheel carries what the checkout has (pyproject package-data)."""
    conf = tomllib.loads((REPO / "pyproject.toml").read_text())
    globs = conf["tool"]["setuptools"]["package-data"]["microtransit"]
    for p in SHIPPED_DATA.rglob("*"):
        if p.is_file():
            rel = str(p.relative_to(SHIPPED_DATA.parent))
            assert any(fnmatch.fnmatch(rel, g) and rel.count("/") == g.count("/")
                       for g in globs), rel


def test_compact_bundle_reads_back_bit_identical(tmp_path: Path) -> None:
    z = grid_zone(4, 5, spacing_m=330.0, speed_mps=9.0, idle_stops=(0, 19))
    z = Zone(**{**vars(z), "meta": {"edge_class": np.arange(z.graph.n_edges) % 8,  # type: ignore[union-attr]
                                    "note": "x"}})
    full = read_zone(save_zone(z, tmp_path / "full.npz"))
    compact_path = save_zone(z, tmp_path / "compact.npz", compact=True)
    with np.load(compact_path) as npz:
        stored = set(npz.files)
        assert npz["graph.tail"].dtype == np.int8  # narrowed, restored on reading
    assert not stored & {"ff_s", "dist_m", "tables.ff_to_stop", "stop_lat"}
    assert_same_zone(read_zone(compact_path), full)


# --------------------------------------------------------------------------------------
# With the raw data (CI): the shipped inputs are what the raw data builds
@pytest.mark.data
@pytest.mark.parametrize("name", ZONE_NAMES)
def test_shipped_zone_is_the_raw_build(raw_data: Path, name: str) -> None:
    """Fails when zone building changed without re-deriving the shipped inputs: run
    ``python scripts/derive_zone_inputs.py --data ../shared/data`` (and bump
    ``microtransit.zone.shipped.DERIVATION``)."""
    raw = load_zone(name, data_dir=raw_data)  # cached: keyed by the inputs and the code
    assert_same_zone(read_zone(SHIPPED_DATA / "zones" / f"{name}.npz"), raw)


@pytest.mark.data
def test_shipped_mornings_are_the_raw_demand(raw_data: Path) -> None:
    zone = read_zone(SHIPPED_DATA / "zones" / "nyc-midtown.npz")
    assert list(shipped_mornings(SHIPPED_DATA)) == list(nyc_trip_files(raw_data))
    for day in nyc_trip_files(raw_data):
        a = load_demand(zone, day=day, data_dir=raw_data)
        b = load_demand(zone, day=day, data_dir=SHIPPED_DATA)
        for f in ("request_id", "user_id", "passengers", "pickup", "dropoff", "t_request",
                  "kind", "day"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f,
                                          strict=True)


@pytest.mark.data
def test_main_job_on_shipped_inputs_matches_the_raw_data(raw_data: Path, tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    sc = Scenario(zone="belvedere", fleet=4, sfl="I")
    a = run_scenario(sc, data_dir=raw_data).summary  # the zone from the user cache
    monkeypatch.setenv(paths.CACHE_ENV, str(tmp_path / "cache"))
    b = run_scenario(sc, data_dir=SHIPPED_DATA).summary
    assert {k: v for k, v in a.items() if k not in TIMING} == \
        {k: v for k, v in b.items() if k not in TIMING}


# --------------------------------------------------------------------------------------
# Shipped files are checked against the manifest's sums before use


@pytest.fixture
def shipped_copy(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv(paths.CACHE_ENV, str(tmp_path / "cache"))
    copy = tmp_path / "shipped"
    shutil.copytree(SHIPPED_DATA, copy)
    return copy


def test_a_bundle_copied_over_another_is_refused(shipped_copy: Path) -> None:
    """West Atlanta's bundle under belvedere's name must not run as belvedere."""
    zones = shipped_copy / "zones"
    shutil.copy(zones / "west-atlanta.npz", zones / "belvedere.npz")
    with pytest.raises(InputError, match="differs from what was shipped") as info:
        load_zone("belvedere", data_dir=shipped_copy)
    assert info.value.file is not None
    assert str(info.value.file).endswith("belvedere.npz")


def test_garbage_inside_a_bundle_is_one_clear_error(shipped_copy: Path) -> None:
    path = shipped_copy / "zones" / "nyc-midtown.npz"
    data = bytearray(path.read_bytes())
    data[1000:5096] = bytes(range(256)) * 16  # 4 kB of garbage inside the zip
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match="differs from what was shipped"):
        load_zone("nyc-midtown", data_dir=shipped_copy)


def test_an_edited_morning_is_refused(shipped_copy: Path) -> None:
    """A swapped morning (2013-01-04's requests under 2013-01-03's name) is caught."""
    mornings = shipped_copy / "nyc_midtown_mornings"
    shutil.copy(mornings / "2013-01-04.csv.gz", mornings / "2013-01-03.csv.gz")
    zone = load_zone("nyc-midtown", data_dir=shipped_copy)
    with pytest.raises(InputError, match="differs from what was shipped") as info:
        load_demand(zone, day="2013-01-03", data_dir=shipped_copy)
    assert str(info.value.file).endswith("2013-01-03.csv.gz")
    load_demand(zone, day="2013-01-02", data_dir=shipped_copy)  # the others still load


def test_a_damaged_cache_bundle_is_rebuilt_not_a_traceback(tmp_path: Path) -> None:
    path = tmp_path / "z.npz"
    save_zone(grid_zone(3, 3), path)
    data = bytearray(path.read_bytes())
    data[200:4296] = b"\x00" * 4096
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match="not a zone bundle"):
        read_zone(path)


def test_an_edited_morning_is_refused_by_the_scaled_morning(shipped_copy: Path) -> None:
    """`demand --scale` reads all three mornings; each is checked like the one `run` reads."""
    from microtransit.demand.city_scale import nyc_scaled_morning

    mornings = shipped_copy / "nyc_midtown_mornings"
    shutil.copy(mornings / "2013-01-02.csv.gz", mornings / "2013-01-04.csv.gz")
    zone = load_zone("nyc-midtown", data_dir=shipped_copy)
    with pytest.raises(InputError, match="differs from what was shipped") as info:
        nyc_scaled_morning(zone, 2, data_dir=shipped_copy)
    assert str(info.value.file).endswith("2013-01-04.csv.gz")
