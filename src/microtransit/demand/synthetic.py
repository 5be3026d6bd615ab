"""A synthetic MARTA Reach phase-2 trip history, calibrated to what the paper publishes.

The pilot's trip records are not public (docs/design.md §9). :func:`synthetic_history` draws a
seeded, deterministic history for a zone: every weekday from 2022-05-16 (start of phase 2)
to 2022-08-31 (the base day), from a pool of riders with home stops, making first/last-mile
trips to and from the zone's rail stations and direct trips inside the zone, with morning
and afternoon peaks, group sizes 1 to 4 and ridership growing toward the end of August.
The base day has exactly the paper's trip and user counts. Each choice and what it rests
on is listed on :class:`Calibration` and in ``docs/demand.md``.
"""

from __future__ import annotations

import datetime as dt
import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from microtransit.config import SERVICE_HOURS

if TYPE_CHECKING:
    from microtransit.zone.model import Zone

log = logging.getLogger("microtransit")

HOUR = 3600.0
FIRST_DAY = "2022-05-16"  # start of phase 2 (paper, Section 4.1)
BASE_DAY = "2022-08-31"  # the paper's base day, the highest-ridership day of the pilot


@dataclass(frozen=True)
class Calibration:
    """The knobs of the synthetic history; defaults and their sources are in docs/demand.md."""

    base_trips: int  # trips on the base day (paper: 39 Belvedere, 82 West Atlanta)
    base_users: int  # persons on the base day (paper: 43, 89)
    first_day: str = FIRST_DAY
    base_day: str = BASE_DAY
    # Mean trips on other days as a share of the base day, rising linearly over phase 2.
    # MARTA reported growth to ~600 rides a week (all zones) by early August, i.e. ~0.9
    # of the base day's 121 trips in our two zones; phase 2 opened at about half of that.
    start_share: float = 0.45
    end_share: float = 0.85
    # Share of riders whose trips go to or from a rail station. The pilot report
    # (Van Hentenryck et al. 2023) finds the majority of trips multimodal.
    station_share: float = 0.6
    # Probability that an outbound trip has its return trip the same day.
    return_share: float = 0.7
    # Rider pool size per base-day trip (riders repeat across days, as pilot riders did).
    riders_per_base_trip: float = 2.5
    # Rider activity weights ~ lognormal(0, sigma): a few frequent riders, many occasional.
    activity_sigma: float = 0.8
    # Party sizes 1..4; mean 1.08 matches the paper's persons per trip over all of its
    # sets (base days 132 persons / 121 trips; sampled trips 260 / 242).
    group_probs: tuple[float, float, float, float] = (0.935, 0.05, 0.01, 0.005)
    # Peaks (hours): commuters leave home in the morning peak, come back in the afternoon.
    am_peak_h: tuple[float, float] = (7.5, 0.8)  # mean, standard deviation
    pm_peak_h: tuple[float, float] = (16.75, 1.0)
    midday_h: tuple[float, float] = (12.0, 2.2)
    direct_am_share: float = 0.3  # direct trips leaving in the morning peak (else midday)
    activity_min_s: float = 2700.0  # shortest stay before a return trip (45 min)
    activity_max_s: float = 4 * HOUR
    min_gap_s: float = 1800.0  # return no earlier than outbound + direct + this (no overlap)
    service: tuple[float, float] = SERVICE_HOURS

    def __post_init__(self) -> None:
        if self.base_trips < 1 or not self.base_trips <= self.base_users <= 4 * self.base_trips:
            raise ValueError("need 1 <= base_trips <= base_users <= 4 * base_trips")
        if abs(sum(self.group_probs) - 1.0) > 1e-9:
            raise ValueError("group_probs must sum to 1")
        if not 0 < self.start_share <= self.end_share < 1:
            raise ValueError("need 0 < start_share <= end_share < 1")


# Calibration targets per zone name (paper, Section 4.3).
CALIBRATIONS = {
    "belvedere": Calibration(base_trips=39, base_users=43),
    "west-atlanta": Calibration(base_trips=82, base_users=89),
}
# Other zones: 0.127 base trips per stop, the pooled rate of the two pilot zones
# (39 / 465 and 82 / 485), at least 5; users = trips x 1.09 (the pilot zones' 132 / 121).
TRIPS_PER_STOP = 121.0 / 950.0
USERS_PER_TRIP = 132.0 / 121.0


def calibration_for(zone: Zone) -> Calibration:
    """The paper's targets for a pilot zone; a stop-count scaled version otherwise."""
    if zone.name in CALIBRATIONS:
        return CALIBRATIONS[zone.name]
    trips = max(5, round(TRIPS_PER_STOP * zone.n_stops))
    return Calibration(base_trips=trips, base_users=round(USERS_PER_TRIP * trips))


def phase2_days(first_day: str = FIRST_DAY, last_day: str = BASE_DAY) -> list[str]:
    """Weekdays from ``first_day`` to ``last_day`` inclusive (the pilot ran on holidays too)."""
    d, end = dt.date.fromisoformat(first_day), dt.date.fromisoformat(last_day)
    out = []
    while d <= end:
        if d.weekday() < 5:
            out.append(d.isoformat())
        d += dt.timedelta(days=1)
    return out


@dataclass(frozen=True)
class _Pool:
    home: np.ndarray
    station: np.ndarray  # -1 for direct riders
    weight: np.ndarray
    party: np.ndarray


def _draw_pool(zone: Zone, cal: Calibration, rng: np.random.Generator) -> _Pool:
    kinds = np.asarray(zone.stop_kind)
    stations = np.flatnonzero(kinds == "station")
    homes = np.flatnonzero(kinds != "station")
    if len(homes) == 0:
        homes = np.arange(zone.n_stops)
    n = math.ceil(cal.riders_per_base_trip * cal.base_trips) + 2
    home = rng.choice(homes, size=n)
    commuter = rng.random(n) < (cal.station_share if len(stations) else 0.0)
    station = np.full(n, -1, dtype=np.int64)
    for r in np.flatnonzero(commuter):
        cand = stations[stations != home[r]]
        if len(cand) == 0:
            continue
        # Most commuters use the station nearest home; some a farther one (another line).
        if rng.random() < 0.75:
            station[r] = cand[np.argmin(zone.time_s[home[r], cand])]
        else:
            station[r] = rng.choice(cand)
    weight = rng.lognormal(0.0, cal.activity_sigma, size=n)
    party = rng.choice(np.arange(1, 5), size=n, p=np.asarray(cal.group_probs))
    return _Pool(home.astype(np.int64), station, weight / weight.sum(), party.astype(np.int64))


def _attractors(zone: Zone, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Destinations of direct trips (shops, clinics, schools): a few stops, Zipf weights."""
    k = max(3, zone.n_stops // 20)
    k = min(k, zone.n_stops)
    stops = rng.choice(zone.n_stops, size=k, replace=False)
    w = 1.0 / np.arange(1, k + 1)
    return stops.astype(np.int64), w / w.sum()


def _peak_time(peak: tuple[float, float], cal: Calibration, rng: np.random.Generator) -> float:
    """A whole-second time from a normal peak truncated to the service day (redrawn, so no
    requests pile up at 06:00 or 19:00)."""
    lo, hi = cal.service
    while True:
        t = float(round(rng.normal(*peak) * HOUR))
        if lo <= t <= hi:
            return t


def _tour(
    r: int, pool: _Pool, attr: tuple[np.ndarray, np.ndarray], zone: Zone, cal: Calibration,
    rng: np.random.Generator,
) -> list[tuple[float, int, int, str]]:
    """One rider's trips of a day: an outbound trip and maybe its return."""
    home = int(pool.home[r])
    if pool.station[r] >= 0:
        dest, kind = int(pool.station[r]), "station"
        t_out = _peak_time(cal.am_peak_h, cal, rng)
        t_back = _peak_time(cal.pm_peak_h, cal, rng)
    else:
        stops, w = attr
        choices = stops[stops != home]
        if len(choices) == 0:
            choices = np.setdiff1d(np.arange(zone.n_stops), [home])
            p = None
        else:
            p = w[stops != home] / w[stops != home].sum()
        dest, kind = int(rng.choice(choices, p=p)), "direct"
        peak = cal.am_peak_h if rng.random() < cal.direct_am_share else cal.midday_h
        t_out = _peak_time(peak, cal, rng)
        t_back = float(round(t_out + rng.uniform(cal.activity_min_s, cal.activity_max_s)))
    trips = [(t_out, home, dest, kind)]
    if rng.random() < cal.return_share:
        # No return the same day if it would fall after service or overlap the outbound.
        earliest = t_out + float(zone.time_s[home, dest]) + cal.min_gap_s
        if earliest <= t_back <= cal.service[1]:
            trips.append((t_back, dest, home, kind))
    return trips


def _adjust_users(party: np.ndarray, target: int, rng: np.random.Generator) -> np.ndarray:
    """Change group sizes one person at a time (random trips, seeded) to hit ``target``."""
    party = party.copy()
    while party.sum() > target:
        party[rng.choice(np.flatnonzero(party > 1))] -= 1
    while party.sum() < target:
        party[rng.choice(np.flatnonzero(party < 4))] += 1
    return party


def _day_trips(
    day: str, n_trips: int, pool: _Pool, attr: tuple[np.ndarray, np.ndarray], zone: Zone,
    cal: Calibration, rng: np.random.Generator,
) -> pd.DataFrame:
    riders = rng.choice(len(pool.weight), size=len(pool.weight), replace=False, p=pool.weight)
    rows: list[tuple[float, int, int, str, int, int]] = []
    for r in riders:
        if len(rows) >= n_trips:
            break
        for t, p, d, kind in _tour(int(r), pool, attr, zone, cal, rng)[: n_trips - len(rows)]:
            rows.append((t, p, d, kind, int(r), int(pool.party[r])))
    if len(rows) < n_trips:
        raise RuntimeError(f"rider pool too small for {n_trips} trips on {day}")
    rows.sort(key=lambda x: (x[0], x[4], x[1]))
    party = np.asarray([x[5] for x in rows], dtype=np.int64)
    ids = np.asarray(zone.stop_id, dtype=object)
    stamp = day.replace("-", "")
    return pd.DataFrame({
        "request_id": [f"{stamp}-{k + 1:03d}" for k in range(n_trips)],
        "user_id": [f"u{x[4]:04d}" for x in rows],
        "passengers": party,
        "pickup_stop": [ids[x[1]] for x in rows],
        "dropoff_stop": [ids[x[2]] for x in rows],
        "t_request": np.asarray([x[0] for x in rows], dtype=np.float64),
        "day": day,
        "kind": [x[3] for x in rows],
    })


def daily_trip_counts(cal: Calibration, rng: np.random.Generator) -> dict[str, int]:
    """Trips per history day: a linear trend plus Poisson noise, the base day the maximum."""
    days = phase2_days(cal.first_day, cal.base_day)
    out: dict[str, int] = {}
    n = len(days)
    for k, day in enumerate(days):
        if day == cal.base_day:
            out[day] = cal.base_trips
            continue
        frac = k / max(n - 1, 1)
        mean = cal.base_trips * (cal.start_share + (cal.end_share - cal.start_share) * frac)
        # The base day is the highest-ridership day of the pilot (paper, Section 4.1).
        out[day] = int(min(max(rng.poisson(mean), 1), max(cal.base_trips - 1, 1)))
    return out


def synthetic_history(
    zone: Zone, *, seed: int = 0, calibration: Calibration | None = None
) -> pd.DataFrame:
    """A seeded phase-2 trip history for ``zone`` in the request schema plus ``day``, ``kind``.

    Parameters
    ----------
    zone
        Any zone; rail stations are the stops of kind ``"station"`` (none: direct trips only).
    seed
        The same zone, seed and calibration always give the same history.
    calibration
        Overrides :func:`calibration_for` (the paper's targets for belvedere / west-atlanta).

    Returns
    -------
    pandas.DataFrame
        ``request_id, user_id, passengers, pickup_stop, dropoff_stop, t_request, day, kind``,
        sorted by day then request time; the base day has exactly ``base_trips`` trips
        carrying ``base_users`` persons.
    """
    if zone.n_stops < 2:
        raise ValueError("a zone needs at least two stops for trips")
    cal = calibration or calibration_for(zone)
    rng = np.random.default_rng(seed)
    pool = _draw_pool(zone, cal, rng)
    attr = _attractors(zone, rng)
    counts = daily_trip_counts(cal, rng)
    frames = []
    for day, n in counts.items():
        df = _day_trips(day, n, pool, attr, zone, cal, rng)
        if day == cal.base_day:
            df["passengers"] = _adjust_users(df["passengers"].to_numpy(), cal.base_users, rng)
        frames.append(df)
    hist = pd.concat(frames, ignore_index=True)
    log.debug("synthetic history for %s: %d days, %d trips", zone.name, len(counts), len(hist))
    return hist
