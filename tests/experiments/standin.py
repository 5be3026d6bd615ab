"""A small deterministic stand-in for the simulator, for testing sweeps and reports.

It returns a summary with every key of the summary.json contract and writes tiny
trips/legs tables, all derived from the scenario through a seeded generator, so equal
scenarios give byte-identical results wherever they run.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from microtransit.config import Scenario

USERS = {"belvedere": (43, 82, 122), "west-atlanta": (89, 182, 270)}
TRIPS = {"belvedere": (39, 78, 117), "west-atlanta": (82, 164, 246)}
CENTER = {"belvedere": (33.77, -84.26), "west-atlanta": (33.76, -84.45)}
SFL_FACTOR = {"I": 1.10, "II": 1.0, "III": 0.85, "IV": 0.75}


def _rng(scenario: Scenario) -> np.random.Generator:
    text = json.dumps(scenario.to_dict(), sort_keys=True)
    return np.random.default_rng(int(hashlib.sha256(text.encode()).hexdigest()[:12], 16))


def fake_run(scenario: Scenario, out_dir: Path, *, sleep_s: float = 0.0) -> dict[str, Any]:
    """Deterministic fake simulation; fails on purpose for zone ``fail``."""
    if scenario.zone == "fail":
        raise RuntimeError("this zone always fails")
    if sleep_s:
        time.sleep(sleep_s)
    rng = _rng(scenario)
    zone = scenario.zone if scenario.zone in USERS else "belvedere"
    n = TRIPS[zone][scenario.ridership - 1]
    load = scenario.ridership / scenario.fleet
    wait = rng.gamma(2.0, 120.0 * SFL_FACTOR[scenario.sfl] * (1 + 3 * load), size=n)
    travel = rng.normal(600.0, 60.0, size=n).clip(60)
    km = rng.normal(40.0 * scenario.ridership * 3 / scenario.fleet, 5.0, size=scenario.fleet)
    km = km * (0.9 if scenario.reroute else 1.0)
    out_dir.mkdir(parents=True)
    t0 = 6 * 3600 + np.sort(rng.uniform(0, 13 * 3600, size=n))
    trips = pd.DataFrame(
        {
            "request_id": np.arange(n),
            "t_request": t0,
            "t_pickup": t0 + wait,
            "t_dropoff": t0 + wait + travel,
            "vehicle_id": rng.integers(0, scenario.fleet, size=n),
        }
    )
    trips.to_parquet(out_dir / "trips.parquet")
    lat0, lon0 = CENTER[zone]
    rows = []
    for v in range(scenario.fleet):
        t = 6 * 3600.0
        lat, lon = lat0 + rng.normal(0, 0.01), lon0 + rng.normal(0, 0.01)
        for _ in range(6):
            lat2, lon2 = lat0 + rng.normal(0, 0.01), lon0 + rng.normal(0, 0.01)
            dt = float(rng.uniform(300, 900))
            kind = "relocate" if rng.random() < 0.3 else "service"
            rows.append((v, t, t + dt, lat, lon, lat2, lon2, int(kind == "service"), kind))
            t, lat, lon = t + dt + 60, lat2, lon2
    legs = pd.DataFrame(
        rows,
        columns=["vehicle_id", "t_depart", "t_arrive", "from_lat", "from_lon", "to_lat",
                 "to_lon", "onboard_requests", "kind"],
    )
    legs.to_parquet(out_dir / "legs.parquet")
    empty = float(km.sum() * 0.4)
    return {
        "scenario": scenario.to_dict(),
        "requests": n,
        "users": USERS[zone][scenario.ridership - 1],
        "wait_mean_s": float(wait.mean()),
        "wait_sd_s": float(wait.std(ddof=1)),
        "wait_p95_s": float(np.percentile(wait, 95)),
        "wait_max_s": float(wait.max()),
        "travel_mean_s": float(travel.mean()),
        "travel_sd_s": float(travel.std(ddof=1)),
        "travel_p95_s": float(np.percentile(travel, 95)),
        "km_total": float(km.sum()),
        "km_per_vehicle": [float(k) for k in km],
        "empty_km": empty,
        "shared_km": float(km.sum() * 0.1 * (1 + load)),
        "ridesharing_rate": 0.1 * (1 + load),
        "relocation_km": empty / 2,
        "dispatch_s_mean": 0.01,
        "dispatch_s_p95": 0.02,
        "dispatch_s_max": 0.05,
        "epochs": 1600,
        "fallbacks": 0,
        "penalty_capped_epochs": 0,
        "day_end_s": float(trips["t_dropoff"].max()),
        "wall_s": float(os.getpid() % 7),  # timing: differs between runs on purpose
    }
