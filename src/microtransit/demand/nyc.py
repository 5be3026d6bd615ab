"""nyc-midtown requests: real NYC yellow-taxi trips mapped to the zone's virtual stops.

Each trip of ``nyc_midtown_taxi/trips/*.csv`` (``id, ptime, plat, plong, dtime, dlat,
dlong, p_node, d_node``; one weekday morning a file) becomes one request: pickup and
drop-off are the zone stops nearest (great-circle distance) to the trip's pickup and
drop-off points, the request time is the pickup time, the group is one passenger and the
user is the trip itself (taxi records carry no rider identity). Trips whose two ends map
to the same stop are dropped and counted, as are trips outside the 06:00-09:00 service.
A trip file may be gzipped (``*.csv.gz``); it is named as the ``.csv`` it was derived from.

The package's shipped inputs (docs/zones.md, "Shipped inputs") hold no taxi trips: they
hold each morning's requests as this module maps them, one request file a morning
(``nyc_midtown_mornings/<date>.csv.gz``), read by :func:`shipped_morning`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from microtransit.demand.model import Demand
from microtransit.errors import InputError
from microtransit.zone.catalog import zone_service_hours
from microtransit.zone.network import haversine_m

if TYPE_CHECKING:
    from microtransit.zone.model import Zone

log = logging.getLogger("microtransit")

TRIPS_DIR = Path("nyc_midtown_taxi") / "trips"
#: Where the shipped inputs keep the mornings' requests (request-file schema, gzipped).
MORNINGS_DIR = Path("nyc_midtown_mornings")
NYC_SERVICE = zone_service_hours("nyc-midtown")  # 06:00-09:00, the zone catalog's
TRIP_COLUMNS = ("id", "ptime", "plat", "plong", "dlat", "dlong")


@dataclass(frozen=True)
class NycStats:
    """What happened to one morning's taxi trips."""

    file: str
    day: str
    trips: int
    kept: int
    dropped_same_stop: int
    dropped_outside_service: int
    walk_median_m: float  # kept trips, pickup and drop-off ends together
    walk_p95_m: float
    walk_max_m: float
    same_as_source_node: float  # share of mapped ends equal to the file's p_node / d_node


def _reason(exc: Exception) -> str:
    if isinstance(exc, UnicodeDecodeError):
        return f"not UTF-8 text (byte {exc.start})"
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def trip_file_name(path: Path) -> str:
    """A trip file's name, that of the ``.csv`` it was derived from for a ``.csv.gz``."""
    return path.name[:-3] if path.name.endswith(".csv.gz") else path.name


def nyc_trip_files(data_dir: str | Path) -> dict[str, Path]:
    """The mornings available: ``{date: file}`` (date of the file's first pickup), by date."""
    folder = Path(data_dir) / TRIPS_DIR
    if not folder.is_dir():
        raise InputError("nyc-midtown taxi trips folder not found", file=folder)
    out: dict[str, Path] = {}
    for f in sorted([*folder.glob("*.csv"), *folder.glob("*.csv.gz")]):
        try:
            head = pd.read_csv(f, nrows=1, dtype=str)
        except Exception as exc:  # a damaged file: one line naming it
            raise InputError(f"cannot read CSV: {_reason(exc)}", file=f) from None
        if "ptime" not in head.columns or head.empty:
            raise InputError("not a taxi trip file (no ptime)", file=f)
        out[str(head["ptime"].iloc[0])[:10]] = f
    if not out:
        raise InputError("no taxi trip files", file=folder)
    return dict(sorted(out.items()))


def resolve_day_file(data_dir: str | Path, day: str | None) -> Path:
    """A morning by date (``2013-01-02``), file name or stem; ``None`` = the first morning."""
    files = nyc_trip_files(data_dir)
    if day is None:
        return next(iter(files.values()))
    if day in files:
        return files[day]
    for f in files.values():
        if day in (trip_file_name(f), Path(trip_file_name(f)).stem, f.name):
            return f
    raise InputError(f"no nyc-midtown morning {day!r}; available: {', '.join(files)}",
                     field="day")


def shipped_mornings(root: str | Path) -> dict[str, Path]:
    """The mornings of the shipped inputs in ``root``: ``{date: request file}``, by date."""
    folder = Path(root) / MORNINGS_DIR
    files = {p.name.removesuffix(".csv.gz"): p for p in sorted(folder.glob("*.csv.gz"))}
    if not files:
        raise InputError("no nyc-midtown mornings in the shipped inputs", file=folder)
    return files


def shipped_morning(root: str | Path, day: str | None,
                    sources: dict[str, str] | None = None) -> Path:
    """A shipped morning by date, or by the name or stem of the taxi file it was derived
    from (``sources``: date -> that name, from the manifest); ``None`` = the first."""
    files = shipped_mornings(root)
    if day is None:
        return next(iter(files.values()))
    if day in files:
        return files[day]
    for date, name in (sources or {}).items():
        if day in (name, Path(name).stem) and date in files:
            return files[date]
    raise InputError(f"no nyc-midtown morning {day!r}; available: {', '.join(files)}",
                     field="day")


def nearest_stops(zone: Zone, lat: np.ndarray, lon: np.ndarray,
                  *, chunk: int = 2048) -> tuple[np.ndarray, np.ndarray]:
    """Index of and great-circle distance (m) to the nearest zone stop of each point."""
    idx = np.empty(len(lat), dtype=np.int64)
    dist = np.empty(len(lat), dtype=np.float64)
    for a in range(0, len(lat), chunk):
        d = haversine_m(lat[a:a + chunk, None], lon[a:a + chunk, None],
                        zone.stop_lat[None, :], zone.stop_lon[None, :])
        k = np.argmin(d, axis=1)
        idx[a:a + chunk] = k
        dist[a:a + chunk] = d[np.arange(len(k)), k]
    return idx, dist


def nyc_requests(
    zone: Zone, data_dir: str | Path, *, day_file: str | Path | None = None,
    service: tuple[float, float] = NYC_SERVICE,
) -> tuple[Demand, NycStats]:
    """One morning's taxi trips as the zone's requests, and what mapping them did.

    Parameters
    ----------
    zone
        The nyc-midtown zone (any zone with stop coordinates works).
    data_dir
        The shared data directory (holding ``nyc_midtown_taxi/trips``).
    day_file
        A trip file path, or a date / file name / stem; ``None`` = the first morning.

    Raises
    ------
    InputError
        For a missing file, a missing column, or an unparsable row (naming it).
    """
    path = Path(day_file) if day_file is not None and Path(day_file).is_file() else \
        resolve_day_file(data_dir, None if day_file is None else str(day_file))
    try:
        df = pd.read_csv(path, dtype=str, keep_default_na=False, na_filter=False)
    except Exception as exc:
        raise InputError(f"cannot read CSV: {_reason(exc)}", file=path) from None
    for col in TRIP_COLUMNS:
        if col not in df.columns:
            raise InputError(f"missing column '{col}'", file=path, field=col)
    coords = {}
    for col in ("plat", "plong", "dlat", "dlong"):
        vals = pd.to_numeric(df[col], errors="coerce").to_numpy(dtype=np.float64)
        bad = np.flatnonzero(~np.isfinite(vals))
        if len(bad):
            raise InputError(f"expected a coordinate, got {df[col].iloc[bad[0]]!r}", file=path,
                             row=int(bad[0]) + 1, field=col)
        coords[col] = vals
    ptime = pd.to_datetime(df["ptime"], errors="coerce", format="%Y-%m-%d %H:%M:%S")
    if ptime.isna().any():
        k = int(np.flatnonzero(ptime.isna().to_numpy())[0])
        raise InputError(f"expected a time YYYY-MM-DD HH:MM:SS, got {df['ptime'].iloc[k]!r}",
                         file=path, row=k + 1, field="ptime")
    day = ptime.iloc[0].date().isoformat() if len(df) else ""
    midnight = pd.Timestamp(day) if day else pd.Timestamp("1970-01-01")
    t = ((ptime - midnight).dt.total_seconds()).to_numpy(dtype=np.float64)
    # The file's ``id`` repeats (it names the taxi, which makes several trips a morning),
    # so a request is named by its morning and its 1-based row in the file.
    stamp = day.replace("-", "")
    ids = [f"{stamp}-{k + 1:04d}" for k in range(len(df))]
    p, pw = nearest_stops(zone, coords["plat"], coords["plong"])
    d, dw = nearest_stops(zone, coords["dlat"], coords["dlong"])
    inside = (t >= service[0]) & (t <= service[1])
    same = p == d
    keep = inside & ~same
    walk = np.concatenate([pw[keep], dw[keep]])
    agree = float("nan")
    if "p_node" in df.columns and "d_node" in df.columns and keep.any():
        sid = np.asarray(zone.stop_id, dtype=object)
        hits = (sid[p[keep]] == df["p_node"].to_numpy(dtype=object)[keep]).sum() + \
            (sid[d[keep]] == df["d_node"].to_numpy(dtype=object)[keep]).sum()
        agree = float(hits) / (2 * int(keep.sum()))
    kept = np.flatnonzero(keep)
    demand = Demand(
        zone.name, tuple(ids[i] for i in kept), tuple(ids[i] for i in kept),
        np.ones(len(kept), dtype=np.int64), p[kept], d[kept],
        np.asarray(t[kept], dtype=np.float64), ("",) * len(kept), day or None)
    stats = NycStats(
        file=trip_file_name(path), day=day, trips=len(df), kept=len(kept),
        dropped_same_stop=int((inside & same).sum()),
        dropped_outside_service=int((~inside).sum()),
        walk_median_m=float(np.median(walk)) if len(walk) else float("nan"),
        walk_p95_m=float(np.percentile(walk, 95)) if len(walk) else float("nan"),
        walk_max_m=float(walk.max()) if len(walk) else float("nan"),
        same_as_source_node=agree,
    )
    log.info("nyc-midtown %s: %d trips, %d kept, %d same stop", day, stats.trips, stats.kept,
             stats.dropped_same_stop)
    return demand, stats

