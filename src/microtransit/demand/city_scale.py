"""City-scale nyc-midtown mornings: ``K`` times the 2013-01-03 demand (docs/demand.md).

The nyc-midtown taxi mornings are superimposed on one date (their times are seconds after
midnight, so a trip keeps its time of day), and the 2013-01-03 morning is grown to ``K``
times its trip count by trips drawn **with replacement** from that pool, each shifted by a
seeded uniform jitter of at most 5 minutes (whole seconds) and kept between its own stops.
A jittered time that falls outside the service window is drawn again, so every request
lies inside it. ``K = 1`` returns the 2013-01-03 morning unchanged.

This is a stress case for the dispatcher at the density of the reference ride-pooling
studies (Alonso-Mora et al., PNAS 2017), not a forecast: a copy of a trip is a new rider
with the same origin, destination and (nearly) the same time.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from microtransit.base.paths import data_dir as resolve_data_dir
from microtransit.base.paths import is_shipped
from microtransit.demand.model import Demand
from microtransit.demand.nyc import NYC_SERVICE, nyc_requests, nyc_trip_files, shipped_mornings
from microtransit.errors import InputError

if TYPE_CHECKING:
    from microtransit.zone.model import Zone

log = logging.getLogger("microtransit")

#: The morning that is scaled, and whose trip count ``K`` multiplies.
BASE_MORNING = "2013-01-03"
NYC_ZONE = "nyc-midtown"
#: Largest shift of a sampled trip's request time, either way.
JITTER_S = 300
#: The largest K: 100 x 3,192 = 319,200 trips in three hours, ten times the densest study
#: cited in docs/demand.md (a larger K only exhausts memory).
MAX_SCALE = 100


def scale_mornings(
    mornings: Mapping[str, Demand],
    scale: int,
    *,
    seed: int = 0,
    base_day: str = BASE_MORNING,
    jitter_s: int = JITTER_S,
    service: tuple[float, float],
) -> Demand:
    """The base morning grown to ``scale`` times its trips with trips of all ``mornings``.

    Parameters
    ----------
    mornings
        ``{date: that morning's requests}`` (nyc-midtown: the three shipped mornings).
    scale
        ``K >= 1``. The result holds the base morning's trips unchanged plus
        ``(K - 1) x`` its count drawn with replacement from all mornings' trips together.
    seed
        Seeds which trips are drawn and their jitter.
    jitter_s
        A drawn trip's time moves by an integer uniform on ``[-jitter_s, jitter_s]``.
    service
        ``(start, end)``: a jittered time outside it is drawn again.

    Raises
    ------
    InputError
        For ``scale`` outside ``1..MAX_SCALE``, a negative jitter, or a base morning that
        is not given.
    """
    if not 1 <= scale <= MAX_SCALE:
        raise InputError(f"scale must be from 1 to {MAX_SCALE}, got {scale}", field="scale")
    if jitter_s < 0:
        raise InputError(f"jitter must be non-negative, got {jitter_s}", field="jitter_s")
    if base_day not in mornings:
        raise InputError(f"no nyc-midtown morning {base_day!r}; available: "
                         f"{', '.join(mornings)}", field="day")
    base = mornings[base_day]
    if scale == 1:
        return base
    days = sorted(mornings)
    pool_day = np.concatenate([np.full(len(mornings[d]), k) for k, d in enumerate(days)])
    pool_row = np.concatenate([np.arange(len(mornings[d])) for d in days])
    pickup = np.concatenate([mornings[d].pickup for d in days])
    dropoff = np.concatenate([mornings[d].dropoff for d in days])
    passengers = np.concatenate([mornings[d].passengers for d in days])
    t = np.concatenate([mornings[d].t_request for d in days])
    source_ids = [rid for d in days for rid in mornings[d].request_id]

    n_new = (scale - 1) * len(base)
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, len(t), size=n_new)
    shifted = t[pick] + rng.integers(-jitter_s, jitter_s + 1, size=n_new)
    outside = (shifted < service[0]) | (shifted > service[1])
    while outside.any():  # every source time is inside, so part of its range is too
        k = np.flatnonzero(outside)
        shifted[k] = t[pick[k]] + rng.integers(-jitter_s, jitter_s + 1, size=len(k))
        outside = (shifted < service[0]) | (shifted > service[1])

    # A drawn trip is a new rider: its id is the source trip's plus the draw number.
    width = len(str(n_new))
    new_ids = tuple(f"{source_ids[i]}-x{j + 1:0{width}d}" for j, i in enumerate(pick))
    n0 = len(base)
    log.debug("nyc-midtown %s x%d: %d trips (%d drawn from %d)", base_day, scale, n0 + n_new,
              n_new, len(t))
    return Demand(
        base.zone,
        base.request_id + new_ids,
        base.user_id + new_ids,
        np.concatenate([base.passengers, passengers[pick]]),
        np.concatenate([base.pickup, pickup[pick]]),
        np.concatenate([base.dropoff, dropoff[pick]]),
        np.concatenate([base.t_request, shifted.astype(np.float64)]),
        base.kind + tuple(mornings[days[pool_day[i]]].kind[pool_row[i]] for i in pick),
        base_day,
        (base_day,) * n0 + tuple(days[pool_day[i]] for i in pick),
    )


def nyc_mornings(zone: Zone, data_dir: str | Path | None = None) -> dict[str, Demand]:
    """Every nyc-midtown morning as requests, ``{date: demand}`` by date: the shipped
    request files, or the raw taxi trips mapped to the stops (the same requests)."""
    root = resolve_data_dir(data_dir)
    if is_shipped(root):
        from microtransit.demand.io import read_requests
        from microtransit.zone.shipped import verified_file

        # each morning is checked against the manifest, as `run` checks the one it reads
        return {day: read_requests(verified_file(root, path.relative_to(root).as_posix()),
                                   zone, service=NYC_SERVICE)
                for day, path in shipped_mornings(root).items()}
    return {day: nyc_requests(zone, root, day_file=path, service=NYC_SERVICE)[0]
            for day, path in nyc_trip_files(root).items()}


def nyc_scaled_morning(zone: Zone, scale: int, *, seed: int = 0, day: str | None = None,
                       data_dir: str | Path | None = None) -> Demand:
    """``scale`` times the nyc-midtown morning ``day`` (default 2013-01-03), filled with trips
    of all mornings drawn with replacement and jittered (:func:`scale_mornings`)."""
    if zone.name != NYC_ZONE:
        raise InputError(f"--scale applies to the nyc-midtown mornings, not {zone.name}",
                         field="scale")
    return scale_mornings(nyc_mornings(zone, data_dir), scale, seed=seed,
                          base_day=BASE_MORNING if day is None else day, service=NYC_SERVICE)
