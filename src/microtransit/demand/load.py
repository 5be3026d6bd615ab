"""The requests of a scenario's day (docs/design.md §9, §14: ``--ridership``, ``--day``)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from microtransit.base.paths import data_dir as resolve_data_dir
from microtransit.base.paths import is_shipped
from microtransit.demand.model import Demand
from microtransit.demand.nyc import NYC_SERVICE, nyc_requests, shipped_morning
from microtransit.demand.scaling import DEFAULT_TOLERANCE_S, scale_ridership
from microtransit.demand.synthetic import BASE_DAY, synthetic_history
from microtransit.errors import InputError

if TYPE_CHECKING:
    import pandas as pd

    from microtransit.zone.model import Zone

NYC_ZONE = "nyc-midtown"


def load_demand(
    zone: Zone,
    *,
    ridership: int = 1,
    day: str | None = None,
    data_dir: str | Path | None = None,
    seed: int = 0,
    history: pd.DataFrame | None = None,
    tolerance_s: float = DEFAULT_TOLERANCE_S,
) -> Demand:
    """The day's requests of a scenario.

    - nyc-midtown: the taxi requests of ``day`` (a date such as ``2013-01-03`` or a trip
      file name; default the first morning), service 06:00-09:00; ``ridership`` must be 1.
    - any other zone: ``day`` (default the base day 2022-08-31) of ``history`` (default
      the zone's synthetic history drawn with ``seed``), scaled to ``ridership`` x its trips
      with trips of earlier days (:func:`~microtransit.demand.scaling.scale_ridership`,
      whose within-day sampling order also uses ``seed``).

    Raises
    ------
    InputError
        For an unknown day, a ridership level below 1, or missing nyc data.
    """
    if ridership < 1:
        raise InputError(f"ridership must be 1, 2 or 3, got {ridership}", field="ridership")
    if zone.name == NYC_ZONE and history is None:
        if ridership != 1:
            raise InputError("nyc-midtown mornings are real taxi demand; ridership must be 1",
                             field="ridership")
        root = resolve_data_dir(data_dir)
        if is_shipped(root):  # the mornings as requests, derived from the taxi trips
            from microtransit.demand.io import read_requests
            from microtransit.zone.shipped import manifest, verified_file

            sources = manifest(root)["zones"][NYC_ZONE].get("mornings", {})
            morning = shipped_morning(root, day, sources)
            verified_file(root, morning.relative_to(root).as_posix())
            return read_requests(morning, zone, service=NYC_SERVICE)
        demand, _ = nyc_requests(zone, root, day_file=day, service=NYC_SERVICE)
        return demand
    hist = synthetic_history(zone, seed=seed) if history is None else history
    base = BASE_DAY if day is None else day
    if "day" not in hist.columns or base not in set(hist["day"]):
        raise InputError(f"day {base} is not in the history of {zone.name}", field="day")
    return scale_ridership(hist, zone, ridership, base_day=base, tolerance_s=tolerance_s,
                           seed=seed)
