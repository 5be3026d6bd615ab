"""Derive the package's shipped inputs from the raw data (docs/zones.md, "Shipped inputs").

Usage (from the repository root, with the raw data beside the checkout)::

    python scripts/derive_zone_inputs.py --data ../shared/data

Builds belvedere, west-atlanta and nyc-midtown from the raw data with the default zone
parameters (no cache), writes each as a compact bundle to
``src/microtransit/data/zones/<zone>.npz`` and checks that reading it back gives the
built zone bit for bit; maps each nyc-midtown taxi morning to the zone's requests (as
:mod:`microtransit.demand.nyc` does) and writes them as a request file,
``nyc_midtown_mornings/<date>.csv.gz``, checking that it reads back as the same requests
(no taxi trip is shipped, only the requests derived from them); and writes
``shipped.json`` (formats, derivation, parameters, sha256 of every source and output) and
``PROVENANCE.md``. A bundle whose content has not changed is left as it is (a rewrite
would differ only in zip timestamps). Never copies a raw file.
"""

from __future__ import annotations

import argparse
import gzip
import hashlib
import io
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from microtransit.base.paths import SHIPPED_DATA, SHIPPED_MANIFEST, is_shipped
from microtransit.base.paths import data_dir as resolve_data_dir
from microtransit.demand.io import read_requests
from microtransit.demand.nyc import MORNINGS_DIR, nyc_requests, nyc_trip_files, trip_file_name
from microtransit.zone import ZONE_NAMES, Zone, ZoneParams, build_zone
from microtransit.zone.cache import read_zone, save_zone
from microtransit.zone.catalog import INPUTS, zone_service_hours
from microtransit.zone.shipped import DERIVATION, DERIVE_COMMAND, SHIPPED_FORMAT, ZONES_DIR

# Where each raw source came from and its terms (the shared data's PROVENANCE.md).
SOURCES = [
    ("marta_gtfs/stops.txt", "MARTA GTFS `stops.txt` (current feed), via the public "
     "repository NeelMaddu268/marta-transit-tracker, commit 36bf94c9",
     "MARTA GTFS developer terms; credit \"MARTA\""),
    ("atlanta_roads/city_of_atlanta_osm/", "OSMnx drive graph of the City of Atlanta, "
     "GargAniket/Atlanta-Street-Network-Search, commit 9401864a",
     "OpenStreetMap data, ODbL 1.0: \"© OpenStreetMap contributors\""),
    ("atlanta_roads/gdot_functional_class/", "Georgia DOT road functional classification "
     "(DeKalb, Fulton), atlregional/fc-review (Atlanta Regional Commission), DeKalb commit "
     "031aa0c8, Fulton commit ab4c32a0", "MIT, © 2014 Atlanta Regional Commission; data by "
     "GDOT (licence text below)"),
    ("zones/marta_reach_zones.geojson", "approximate MARTA Reach phase-2 zone polygons with "
     "the paper's targets, drawn for this project from public descriptions", "free to use"),
    ("nyc_midtown_taxi/", "stop-to-stop times and distances and January 2013 NYC TLC "
     "yellow-taxi trips (weekdays 06:00-09:00, Midtown), "
     "martiniradi/DeviatedFixedRouteMicrotransit, commit aafcbdf, "
     "data/input/MiND-DAR_setup; `stop_nodes.csv` pairing the matrix nodes with stop "
     "coordinates was made for this project", "NYC TLC trip records are public; the "
     "repository states no licence: cite it (paper \"Deviated Fixed-route Microtransit: "
     "Design and Operations\")"),
]

MIT_ARC = """Copyright (c) 2014 Atlanta Regional Commission

Permission is hereby granted, free of charge, to any person obtaining a copy of this
software and associated documentation files (the "Software"), to deal in the Software
without restriction, including without limitation the rights to use, copy, modify, merge,
publish, distribute, sublicense, and/or sell copies of the Software, and to permit persons
to whom the Software is furnished to do so, subject to the following conditions:

The above copyright notice and this permission notice shall be included in all copies or
substantial portions of the Software.

THE SOFTWARE IS PROVIDED "AS IS", WITHOUT WARRANTY OF ANY KIND, EXPRESS OR IMPLIED,
INCLUDING BUT NOT LIMITED TO THE WARRANTIES OF MERCHANTABILITY, FITNESS FOR A PARTICULAR
PURPOSE AND NONINFRINGEMENT. IN NO EVENT SHALL THE AUTHORS OR COPYRIGHT HOLDERS BE LIABLE
FOR ANY CLAIM, DAMAGES OR OTHER LIABILITY, WHETHER IN AN ACTION OF CONTRACT, TORT OR
OTHERWISE, ARISING FROM, OUT OF OR IN CONNECTION WITH THE SOFTWARE OR THE USE OR OTHER
DEALINGS IN THE SOFTWARE."""


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def zone_arrays(zone: Zone) -> dict[str, np.ndarray]:
    """Every array a zone holds (tables included), for an exact comparison."""
    out = {"stop_lat": zone.stop_lat, "stop_lon": zone.stop_lon, "ff_s": zone.ff_s,
           "dist_m": zone.dist_m, "idle_stops": zone.idle_stops}
    for owner, prefix in ((zone.graph, "graph"), (zone.tables, "tables")):
        if owner is not None:
            for f, v in vars(owner).items():
                out[f"{prefix}.{f}"] = v
    for f in ("stop_node", "access_m"):
        if getattr(zone, f) is not None:
            out[f] = getattr(zone, f)
    out.update({f"meta.{k}": v for k, v in zone.meta.items() if isinstance(v, np.ndarray)})
    return out


def same_zone(a: Zone, b: Zone) -> bool:
    """Bit-identical arrays (values and dtypes), ids, names, kinds, polygon and meta."""
    xa, xb = zone_arrays(a), zone_arrays(b)
    if xa.keys() != xb.keys() or any(
            xa[k].dtype != xb[k].dtype or not np.array_equal(xa[k], xb[k]) for k in xa):
        return False
    scalars = [(z.stop_id, z.stop_name, z.stop_kind, z.congestion_a_s, z.congestion_b,
                None if z.polygon is None else z.polygon.wkb) for z in (a, b)]
    meta = [json.dumps({k: v for k, v in z.meta.items() if not isinstance(v, np.ndarray)},
                       sort_keys=True) for z in (a, b)]
    return scalars[0] == scalars[1] and meta[0] == meta[1]


def write_zone(name: str, raw: Path, out: Path, extra: dict[str, Any]) -> Path:
    zone = build_zone(name, data_dir=raw, params=ZoneParams())
    # compare with what the cache would hold (meta through JSON, as every read zone has it)
    with tempfile.TemporaryDirectory() as tmp:
        built = read_zone(save_zone(zone, Path(tmp) / "built.npz"))
    path = out / ZONES_DIR / f"{name}.npz"
    if path.is_file():
        try:
            with np.load(path, allow_pickle=False) as npz:
                recorded = json.loads(str(npz["doc"])).get("extra")
            if recorded == extra and same_zone(read_zone(path), built):
                print(f"{name}: unchanged ({path.stat().st_size:,} bytes)")
                return path
        except Exception as exc:  # an old or damaged bundle is rewritten
            print(f"{name}: rewriting ({exc})")
    save_zone(zone, path, compact=True, extra=extra)
    if not same_zone(read_zone(path), built):
        raise SystemExit(f"{name}: the compact bundle does not read back as the built zone")
    print(f"{name}: wrote {path} ({path.stat().st_size:,} bytes)")
    return path


def write_mornings(raw: Path, out: Path) -> tuple[list[Path], dict[str, str]]:
    """Each morning's requests (the zone's stops, request times) as a gzipped request file;
    returns the files and ``date -> the taxi file it was derived from``."""
    zone = build_zone("nyc-midtown", data_dir=raw)
    service = zone_service_hours("nyc-midtown")
    folder = out / MORNINGS_DIR
    folder.mkdir(parents=True, exist_ok=True)
    written, sources = [], {}
    for date, src in nyc_trip_files(raw).items():
        demand, _ = nyc_requests(zone, raw, day_file=src, service=service)
        text = demand.to_frame(zone).to_csv(index=False, lineterminator="\n")
        buf = io.BytesIO()
        with gzip.GzipFile(fileobj=buf, mode="wb", mtime=0, filename="") as gz:  # reproducible
            gz.write(text.encode("utf-8"))
        path = folder / f"{date}.csv.gz"
        path.write_bytes(buf.getvalue())
        back = read_requests(path, zone, service=service)
        for f in ("request_id", "user_id", "passengers", "pickup", "dropoff", "t_request",
                  "kind", "day"):
            if not np.array_equal(np.asarray(getattr(back, f), dtype=object),
                                  np.asarray(getattr(demand, f), dtype=object)):
                raise SystemExit(f"{path}: does not read back as the requests of {src} ({f})")
        print(f"mornings: wrote {path} ({path.stat().st_size:,} bytes, {len(demand)} requests)")
        written.append(path)
        sources[date] = trip_file_name(src)
    return written, sources


def provenance(doc: dict[str, Any]) -> str:
    rows = "\n".join(f"| `{rel}` | {what} | {terms} |" for rel, what, terms in SOURCES)
    srcs = "\n".join(f"| `{rel}` | {v['bytes']:,} | `{v['sha256']}` |"
                     for rel, v in doc["sources"].items())
    outs = "\n".join(f"| `{rel}` | {v['bytes']:,} | `{v['sha256']}` |"
                     for rel, v in doc["outputs"].items())
    return f"""# Shipped inputs: what they are, where they come from, their terms

Compact inputs derived from the raw data for the three built-in zones, so that a clone or
an installed wheel runs with no `../shared/data` beside it (docs/zones.md, "Shipped
inputs"). No raw file is copied here.

- `zones/<zone>.npz`: each zone as built from the raw data with the default zone
  parameters, as a compact bundle (compressed; for belvedere and west-atlanta the road
  graph cropped to the zone polygon plus the crop buffer, the stops on its nodes, their
  ids, names and kinds, the polygon and the build's meta, but not the shortest-path
  tables, which loading recomputes; for nyc-midtown the 168 x 168 stop-to-stop matrices);
- `nyc_midtown_mornings/<date>.csv.gz`: the three nyc-midtown mornings as requests of the
  zone (request id, pickup and drop-off stop, request time, one passenger each), derived
  from the taxi trips by mapping each trip's ends to the nearest zone stops
  (`microtransit.demand.nyc`); no trip record (coordinates, taxi ids) is shipped.

Derived by `{doc["command"]}` (derivation {doc["derivation"]}, shipped format
{doc["format"]}); that script refreshes them and states the check it makes.

## Sources and terms

Any output made from these data carries the attribution below.

| source | what | licence / terms |
|---|---|---|
{rows}

The road graphs in `zones/belvedere.npz` and `zones/west-atlanta.npz` are a database
derived from OpenStreetMap: © OpenStreetMap contributors, available under the Open Database
Licence 1.0 (https://opendatacommons.org/licenses/odbl/1-0/).

The GDOT functional classes (road classes, hence speeds, and Belvedere's GDOT DeKalb
lines) are used under this licence:

```
{MIT_ARC}
```

## Source files (sha256)

| file | bytes | sha256 |
|---|---|---|
{srcs}

## Shipped files (sha256)

| file | bytes | sha256 |
|---|---|---|
{outs}
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=None,
                    help="the raw data directory (default: as the package resolves it)")
    ap.add_argument("--out", type=Path, default=SHIPPED_DATA,
                    help=f"where to write (default {SHIPPED_DATA})")
    args = ap.parse_args(argv)
    raw = resolve_data_dir(args.data)
    if is_shipped(raw):
        raise SystemExit(f"{raw} holds shipped inputs, not the raw data: pass --data")
    out: Path = args.out
    (out / ZONES_DIR).mkdir(parents=True, exist_ok=True)
    trips = sorted(nyc_trip_files(raw).values())
    rels = sorted({*(r for name in ZONE_NAMES for r in INPUTS[name]),
                   *(str(p.relative_to(raw)) for p in trips)})
    sources = {r: {"bytes": (raw / r).stat().st_size, "sha256": sha256(raw / r)}
               for r in rels}
    extra = {"derivation": DERIVATION, "command": DERIVE_COMMAND}
    outputs: list[Path] = [write_zone(name, raw, out, extra) for name in ZONE_NAMES]
    mornings, morning_sources = write_mornings(raw, out)
    outputs += mornings
    doc: dict[str, Any] = {
        "format": SHIPPED_FORMAT,
        "derivation": DERIVATION,
        "command": DERIVE_COMMAND,
        "params": json.loads(json.dumps(ZoneParams().to_dict())),
        "zones": {name: {"file": f"{ZONES_DIR}/{name}.npz",
                         "sources": list(INPUTS[name])} for name in ZONE_NAMES},
        "sources": sources,
        "outputs": {str(p.relative_to(out)): {"bytes": p.stat().st_size, "sha256": sha256(p)}
                    for p in outputs},
    }
    doc["zones"]["nyc-midtown"]["demand"] = [str(p.relative_to(out)) for p in mornings]
    doc["zones"]["nyc-midtown"]["mornings"] = morning_sources
    (out / SHIPPED_MANIFEST).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    (out / "PROVENANCE.md").write_text(provenance(doc), encoding="utf-8")
    total = sum(v["bytes"] for v in doc["outputs"].values())
    print(f"shipped inputs: {len(outputs)} files, {total:,} bytes, in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
