"""The shipped inputs: compact zone bundles and demand derived from the raw data.

A clone or an installed wheel has no ``../shared/data``; for the three built-in zones the
package ships what the raw data is turned into (docs/zones.md, "Shipped inputs"):

- ``zones/<zone>.npz``: the built zone as a compact bundle
  (:func:`~microtransit.zone.cache.save_zone` with ``compact=True``): for a road-network
  zone the cropped road graph, the stops on its nodes and everything else the zone holds,
  but not the stop-centred shortest-path tables, which loading recomputes with the code
  that built them (:func:`~microtransit.zone.assemble.zone_from_graph`), so the loaded
  zone is the raw-built zone, bit for bit;
- ``nyc_midtown_mornings/<date>.csv.gz``: the nyc-midtown mornings as the zone's requests
  (a request file each), mapped from the taxi trips by :mod:`microtransit.demand.nyc`; no
  trip record is shipped;
- ``shipped.json``: the manifest (formats, derivation version, the zone parameters used,
  the sha256 of every source and output file) and ``PROVENANCE.md`` (sources, licences).

``scripts/derive_zone_inputs.py`` writes them from the raw data. They are trusted by the
manifest's :data:`SHIPPED_FORMAT` and :data:`DERIVATION`, not by the source code hash that
keys the cache, so an unrelated code edit does not invalidate them;
``tests/zone/test_shipped.py`` rebuilds every zone from the raw data (when present) and
fails if the shipped bundle differs, so they cannot silently rot.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from microtransit.base.paths import SHIPPED_MANIFEST
from microtransit.errors import InputError
from microtransit.zone.params import ZoneParams

SHIPPED_FORMAT = 1
# Bump when a change to zone building changes what a built-in zone holds, and re-derive
# the shipped inputs (python scripts/derive_zone_inputs.py) in the same commit.
DERIVATION = 2  # 2: the nyc-midtown mornings as requests, not trips
DERIVE_COMMAND = "python scripts/derive_zone_inputs.py --data ../shared/data"
ZONES_DIR = "zones"
REFRESH = f"refresh them with `{DERIVE_COMMAND}`"


def manifest(root: str | Path) -> dict[str, Any]:
    """The manifest of the shipped inputs in ``root``, checked against this code.

    Raises
    ------
    InputError
        If it is unreadable or was written for another format or derivation.
    """
    path = Path(root) / SHIPPED_MANIFEST
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"unreadable shipped-inputs manifest: {exc}", file=path) from None
    if not isinstance(doc, dict):
        raise InputError("the shipped-inputs manifest is not a JSON object", file=path)
    for key, want in (("format", SHIPPED_FORMAT), ("derivation", DERIVATION)):
        if doc.get(key) != want:
            raise InputError(f"shipped inputs have {key} {doc.get(key)!r}, this code needs "
                             f"{want}; {REFRESH}", file=path, field=key)
    return doc


#: Files already verified in this process: (path, size, mtime_ns) -> True.
_verified: dict[tuple[str, int, int], bool] = {}


def verified_file(root: str | Path, rel: str) -> Path:
    """``root/rel``, after checking its size and sha256 against the manifest (once per file
    and process: a later change of the file is checked again).

    Raises
    ------
    InputError
        If the manifest does not list the file, or the file is missing or differs from
        what was shipped (a bundle copied over another, an edited morning, damage).
    """
    doc = manifest(root)
    path = Path(root) / rel
    want = (doc.get("outputs") or {}).get(rel)
    if not isinstance(want, dict):
        raise InputError("not listed in the shipped-inputs manifest", file=path)
    try:
        st = path.stat()
    except OSError:
        raise InputError("a shipped input is missing", file=path) from None
    key = (str(path), st.st_size, st.st_mtime_ns)
    if key in _verified:
        return path
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    if st.st_size != want.get("bytes") or h.hexdigest() != want.get("sha256"):
        raise InputError(f"differs from what was shipped (size or sha256 does not match "
                         f"{Path(root) / SHIPPED_MANIFEST}); reinstall the package or "
                         f"{REFRESH}", file=path)
    _verified[key] = True
    return path


def _json_form(value: Any) -> Any:
    return json.loads(json.dumps(value))


def zone_file(root: str | Path, name: str, params: ZoneParams | None = None) -> Path:
    """The shipped bundle of built-in zone ``name``, checked for these parameters.

    Raises
    ------
    InputError
        For a stale manifest, a zone it does not hold, or parameters other than those the
        bundles were derived with (other parameters need the raw data).
    """
    doc = manifest(root)
    path = Path(root) / ZONES_DIR / f"{name}.npz"
    if name not in doc.get("zones", {}) or not path.is_file():
        raise InputError(f"the shipped inputs hold no zone {name!r}", file=path)
    verified_file(root, f"{ZONES_DIR}/{name}.npz")
    want = _json_form((params or ZoneParams()).to_dict())
    if want != doc.get("params"):
        changed = sorted(k for k in want if want[k] != (doc.get("params") or {}).get(k))
        raise InputError(
            f"zone {name!r}: the shipped inputs were built with the default zone parameters; "
            f"other values ({', '.join(changed) or 'parameters'}) need the raw data "
            "(--data DIR or $MICROTRANSIT_DATA)", file=path, field=changed[0] if changed
            else None)
    return path
