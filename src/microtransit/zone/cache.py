"""Zone bundles on disk: save, load, and the cache :func:`load_zone` keeps.

A bundle is one ``.npz`` file: every array of the zone (stops, matrices, road graph,
stop tables, array-valued meta) plus one JSON document for the rest (ids, names, kinds,
congestion, polygon as WKT, meta). No pickles. Integer arrays are stored in the smallest
type that holds them exactly and deflated; float arrays (travel times, distances) are
stored as they are, since they barely compress. A compact bundle (the shipped
inputs, :mod:`microtransit.zone.shipped`) is compressed, stores integer arrays in the
smallest type that holds them exactly, and leaves out what a road-network zone's graph
determines (the stop tables, matrices and stop coordinates), which reading recomputes.

Cache key: SHA-256 of the zone name, the bundle format, the parameters, the size and
modification time of every input file, and the source code of ``microtransit.zone``
(so a changed builder rebuilds); a zone spec file (``.toml``) counts by its content, the
files it references by size and modification time. The file name,
``zone-<name>-<12 hex>.npz``, keys the same minus the code, so a new code version
replaces its zone's bundle instead of adding one. :func:`cache_entries` lists the bundles
the tool wrote and :func:`clear_cache` removes them (``microtransit cache list|clear``).
Writes go to a temporary file in the cache directory and are moved into place with
:func:`os.replace`, so a reader never sees half a bundle.
"""

from __future__ import annotations

import hashlib
import json
import logging
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from microtransit.base._atomic import atomic_write
from microtransit.base.outputs import probe_writable
from microtransit.base.paths import CACHE_ENV, cache_dir, is_shipped
from microtransit.base.paths import data_dir as resolve_data_dir
from microtransit.errors import InputError
from microtransit.zone import shipped
from microtransit.zone.assemble import zone_from_graph
from microtransit.zone.catalog import build_zone, check_zone_name, input_files
from microtransit.zone.custom import is_spec_path, read_custom_spec
from microtransit.zone.model import Zone
from microtransit.zone.network import RoadGraph, StopTables
from microtransit.zone.params import ZoneParams

log = logging.getLogger("microtransit")

FORMAT = 1
_GRAPH_FIELDS = ("node_lat", "node_lon", "tail", "head", "length_m", "time_s")
_TABLE_FIELDS = ("ff_to_stop", "dist_to_stop", "next_hop")


def _narrow(a: np.ndarray) -> np.ndarray:
    """An integer array in the smallest signed type that holds its values exactly."""
    if a.dtype.kind not in "iu" or a.size == 0:
        return a
    for t in (np.int8, np.int16, np.int32):
        info = np.iinfo(t)
        if info.min <= a.min() and a.max() <= info.max:
            return a.astype(t)
    return a


def save_zone(zone: Zone, path: str | Path, *, cache_key: str = "", compact: bool = False,
              extra: dict[str, Any] | None = None) -> Path:
    """Write ``zone`` to ``path`` (``.npz``) atomically.

    ``cache_key`` (see :func:`cache_key`) is recorded in the bundle, so the cache can
    tell a bundle built from other inputs (a file copied over it) and rebuild.
    ``compact`` writes the compact form (module docstring); ``extra`` is recorded in the
    document as is (the shipped inputs' derivation).
    """
    import shapely

    path = Path(path)
    arrays: dict[str, np.ndarray] = {
        "stop_lat": zone.stop_lat, "stop_lon": zone.stop_lon,
        "idle_stops": zone.idle_stops, "ff_s": zone.ff_s, "dist_m": zone.dist_m,
    }
    if zone.graph is not None:
        for f in _GRAPH_FIELDS:
            arrays[f"graph.{f}"] = getattr(zone.graph, f)
    if zone.tables is not None:
        for f in _TABLE_FIELDS:
            arrays[f"tables.{f}"] = getattr(zone.tables, f)
    if zone.stop_node is not None:
        arrays["stop_node"] = zone.stop_node
    if zone.access_m is not None:
        arrays["access_m"] = zone.access_m
    meta: dict[str, Any] = {}
    for key, value in zone.meta.items():
        if isinstance(value, np.ndarray):
            arrays[f"meta.{key}"] = value
        else:
            meta[key] = value
    doc = {
        "format": FORMAT,
        "name": zone.name,
        "stop_id": list(zone.stop_id),
        "stop_name": list(zone.stop_name),
        "stop_kind": list(zone.stop_kind),
        "congestion_a_s": zone.congestion_a_s,
        "congestion_b": zone.congestion_b,
        "polygon_wkt": None if zone.polygon is None else
        shapely.to_wkt(zone.polygon, rounding_precision=-1),
        "meta": meta,
        "cache_key": cache_key,
    }
    if extra:
        doc["extra"] = extra
    if compact:
        if zone.graph is not None and zone.stop_node is not None:
            for key in ("stop_lat", "stop_lon", "ff_s", "dist_m", *(
                    f"tables.{f}" for f in _TABLE_FIELDS)):
                arrays.pop(key, None)
        dtypes = {k: str(a.dtype) for k, a in arrays.items() if _narrow(a).dtype != a.dtype}
        arrays = {k: _narrow(a) for k, a in arrays.items()}
        doc["compact"] = {"dtypes": dtypes}
    else:
        # lossless: integers in their smallest type, deflated; floats stored as they are
        # (travel times and distances do not compress: 18.4 -> 17.4 MB with zlib)
        dtypes = {k: str(a.dtype) for k, a in arrays.items() if _narrow(a).dtype != a.dtype}
        arrays = {k: _narrow(a) for k, a in arrays.items()}
        doc["dtypes"] = dtypes
    arrays["doc"] = np.array(json.dumps(doc))

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:  # a handle: np.savez would append ".npz" to a name
            if compact:
                np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]
            else:
                _write_npz(fh, arrays)

    return atomic_write(path, write)


def _write_npz(fh: Any, arrays: dict[str, np.ndarray]) -> None:
    """An ``.npz`` that :func:`numpy.load` reads: non-float members deflated, floats stored
    (deflating them costs seconds and saves about 5 %)."""
    with zipfile.ZipFile(fh, "w", allowZip64=True) as zf:
        for name, arr in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = (zipfile.ZIP_STORED if arr.dtype.kind == "f"
                                  else zipfile.ZIP_DEFLATED)
            with zf.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(arr), allow_pickle=False)


def read_zone(path: str | Path) -> Zone:
    """Read a bundle written by :func:`save_zone`."""
    import shapely

    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, zlib.error) as exc:
        raise InputError(f"not a zone bundle: {exc}", file=path) from None
    try:
        doc = json.loads(str(arrays.pop("doc")))
    except (KeyError, json.JSONDecodeError):
        raise InputError("not a zone bundle (no document)", file=path) from None
    if doc.get("format") != FORMAT:
        raise InputError(f"zone bundle format {doc.get('format')} is not {FORMAT}", file=path)
    compact = doc.get("compact")
    dtypes = compact.get("dtypes", {}) if isinstance(compact, dict) else doc.get("dtypes", {})
    for key, dtype in dtypes.items():  # integers narrowed on writing
        arrays[key] = arrays[key].astype(dtype)
    graph = None
    if "graph.tail" in arrays:
        graph = RoadGraph(**{f: arrays[f"graph.{f}"] for f in _GRAPH_FIELDS})
    tables = None
    if "tables.next_hop" in arrays:
        tables = StopTables(**{f: arrays[f"tables.{f}"] for f in _TABLE_FIELDS})
    meta = dict(doc["meta"])
    for key in list(arrays):
        if key.startswith("meta."):
            meta[key[5:]] = arrays[key]
    wkt = doc.get("polygon_wkt")
    polygon = None if wkt is None else shapely.from_wkt(wkt)
    if compact and graph is not None and "ff_s" not in arrays:
        # the same last step as building the zone (docs/zones.md, "Shipped inputs")
        return zone_from_graph(
            doc["name"], graph, arrays["stop_node"], stop_ids=doc["stop_id"],
            idle_stops=arrays["idle_stops"], stop_names=doc["stop_name"],
            stop_kinds=doc["stop_kind"], congestion_a_s=float(doc["congestion_a_s"]),
            congestion_b=float(doc["congestion_b"]), access_m=arrays.get("access_m"),
            polygon=polygon, meta=meta)
    return Zone(
        name=doc["name"],
        stop_id=tuple(doc["stop_id"]),
        stop_name=tuple(doc["stop_name"]),
        stop_lat=arrays["stop_lat"],
        stop_lon=arrays["stop_lon"],
        stop_kind=tuple(doc["stop_kind"]),
        idle_stops=arrays["idle_stops"],
        ff_s=arrays["ff_s"],
        dist_m=arrays["dist_m"],
        congestion_a_s=float(doc["congestion_a_s"]),
        congestion_b=float(doc["congestion_b"]),
        graph=graph,
        tables=tables,
        stop_node=arrays.get("stop_node"),
        access_m=arrays.get("access_m"),
        polygon=polygon,
        meta=meta,
    )


def bundle_key(path: str | Path) -> str:
    """The cache key a bundle records ("" for none, or for a file that is no bundle)."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            doc = json.loads(str(npz["doc"]))
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError):
        return ""
    key = doc.get("cache_key", "") if isinstance(doc, dict) else ""
    return key if isinstance(key, str) else ""


def _code_digest() -> str:
    h = hashlib.sha256()
    for p in sorted(Path(__file__).parent.glob("*.py")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def cache_key(name: str, files: list[Path], params: ZoneParams, *, content: str = "",
              code: str | None = None) -> str:
    """The cache key of zone ``name`` built from ``files`` with ``params``.

    ``content`` is a digest of an input keyed by its content (a zone spec file); ``code``
    the digest of the zone code (default: this code's; ``""`` leaves it out).
    """
    stamp = []
    for f in files:
        try:
            st = f.stat()
        except FileNotFoundError:
            raise InputError("file not found", file=f) from None
        stamp.append([str(f.resolve()), st.st_size, st.st_mtime_ns])
    doc: dict[str, Any] = {"format": FORMAT, "zone": name, "params": params.to_dict(),
                           "files": stamp, "code": _code_digest() if code is None else code}
    if content:
        doc["content"] = content
    payload = json.dumps(doc, sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()


def _zone_cache_name(name: str, data_dir: str | Path | None,
                     params: ZoneParams | None) -> tuple[str, str]:
    """(file name, cache key) of zone ``name`` for these inputs and parameters.

    The file name keys the zone, its inputs and parameters but not the code, so a new
    version of the code rebuilds the zone into the same file instead of a new one (the
    key inside, which covers the code, tells the two apart).
    """
    check_zone_name(name)
    if is_spec_path(name):  # keyed by the spec's content, its files and the parameters
        spec = read_custom_spec(name)
        p = spec.zone_params(params)
        key = cache_key(f"spec:{spec.name}", spec.files, p, content=spec.digest)
        slot = cache_key(f"spec:{spec.name}", spec.files, p, content=spec.digest, code="")
        return f"zone-{spec.name}-{slot[:12]}.npz", key
    root = resolve_data_dir(data_dir)
    # shipped inputs: keyed by the shipped bundle, checked for these parameters
    files = [shipped.zone_file(root, name, params)] if is_shipped(root) else \
        input_files(name, root)
    key = cache_key(name, files, params or ZoneParams())
    slot = cache_key(name, files, params or ZoneParams(), code="")
    return f"zone-{name}-{slot[:12]}.npz", key


def cache_path(name: str, *, data_dir: str | Path | None = None,
               params: ZoneParams | None = None) -> Path:
    """Where :func:`load_zone` keeps zone ``name`` for these inputs and parameters."""
    file_name, _ = _zone_cache_name(name, data_dir, params)
    return cache_dir(create=False) / file_name


def _usable_cache_dir() -> Path | None:
    """The cache directory, created if needed, or None (with a warning) if unusable."""
    path = cache_dir(create=False)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe_writable(path, flag=CACHE_ENV)
    except (OSError, InputError) as exc:
        log.warning("zone cache %s is not usable (%s); working without a cache", path, exc)
        return None
    return path


def load_zone(name: str, *, data_dir: str | Path | None = None,
              params: ZoneParams | None = None, rebuild: bool = False) -> Zone:
    """The built zone ``name``, from the on-disk cache when its inputs are unchanged.

    A cached bundle is used only if it records the same cache key (zone, inputs,
    parameters, code); any other is rebuilt. Without raw data (see
    :func:`microtransit.base.paths.data_dir`) a built-in zone is read from the package's
    shipped inputs instead of built (:mod:`microtransit.zone.shipped`; default parameters
    only). A cache directory that cannot be created or written (a file in its place,
    read-only, a full disk) degrades to building the zone without a cache, with a
    warning: never a failed run.

    Parameters
    ----------
    name
        One of ``"belvedere"``, ``"west-atlanta"``, ``"nyc-midtown"``, or a zone spec
        file ending in ``.toml`` (docs/zones.md, "Your own zone").
    data_dir
        The shared data directory (default: ``$MICROTRANSIT_DATA``, else ``../shared/data``,
        else the shipped inputs).
    params
        Zone-building parameters; a change rebuilds.
    rebuild
        Build even if a cached bundle exists.

    Raises
    ------
    InputError
        Unknown zone, missing or malformed input, polygon without stops.
    """
    params = params or ZoneParams()
    file_name, key = _zone_cache_name(name, data_dir, params)
    directory = _usable_cache_dir()
    path = None if directory is None else directory / file_name
    if path is not None and path.exists() and not rebuild:
        if bundle_key(path) != key:
            log.warning("cached zone %s is not a bundle of these inputs; rebuilding", path)
        else:
            try:
                return read_zone(path)
            except (InputError, KeyError, ValueError, OSError) as exc:
                log.warning("cached zone %s unreadable (%s); rebuilding", path, exc)
    root = None if is_spec_path(name) else resolve_data_dir(data_dir)
    if root is not None and is_shipped(root):
        zone = read_zone(shipped.zone_file(root, name, params))
    else:
        zone = build_zone(name, data_dir=data_dir, params=params)
    if path is not None:
        try:
            save_zone(zone, path, cache_key=key)
        except OSError as exc:
            log.warning("could not cache zone %s at %s (%s); continuing without", name, path,
                        exc.strerror or exc)
        else:
            log.info("cached zone %s at %s", name, path)
    return zone


@dataclass(frozen=True)
class CacheEntry:
    """A zone bundle this tool wrote in the cache directory."""

    path: Path
    zone: str
    bytes: int
    modified: float  # POSIX time


def _tool_bundle(path: Path) -> str | None:
    """The zone name of a bundle :func:`save_zone` wrote for the cache, else None.

    Checked from the file itself, not only its name: a readable ``.npz`` whose document
    has this format, a zone name and a cache key.
    """
    try:
        with np.load(path, allow_pickle=False) as npz:
            doc = json.loads(str(npz["doc"]))
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError, zlib.error):
        return None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        return None
    name, key = doc.get("name"), doc.get("cache_key")
    if not (isinstance(name, str) and isinstance(key, str) and len(key) == 64):
        return None
    return name


def cache_entries(directory: str | Path | None = None) -> list[CacheEntry]:
    """The zone bundles this tool wrote in ``directory`` (default: the cache directory),
    by file name; any other file there is not one of them."""
    root = Path(directory) if directory is not None else cache_dir(create=False)
    if not root.is_dir():
        return []
    out = []
    for path in sorted(root.glob("zone-*.npz")):
        if not path.is_file() or path.is_symlink():
            continue
        zone = _tool_bundle(path)
        if zone is not None:
            st = path.stat()
            out.append(CacheEntry(path, zone, st.st_size, st.st_mtime))
    return out


def clear_cache(directory: str | Path | None = None, *, zone: str | None = None
                ) -> list[CacheEntry]:
    """Remove the zone bundles this tool wrote (only those; of ``zone`` alone if given)
    and return them. Nothing else in the directory is touched."""
    removed = []
    for entry in cache_entries(directory):
        if zone is not None and entry.zone != zone:
            continue
        entry.path.unlink(missing_ok=True)
        removed.append(entry)
    return removed
