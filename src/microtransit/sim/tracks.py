"""The road paths a run's vehicles drove, rebuilt from its legs table and its zone."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from microtransit._types import FloatArray
from microtransit.zone.model import Position, Zone


def straight(row: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
    """A leg as the straight segment its table row gives."""
    return (np.array([row["from_lat"], row["to_lat"]], dtype=np.float64),
            np.array([row["from_lon"], row["to_lon"]], dtype=np.float64),
            np.array([row["t_depart"], max(row["t_arrive"], row["t_depart"])], dtype=np.float64))


def driven_paths(zone: Zone, legs: pd.DataFrame) -> list[tuple[FloatArray, FloatArray, FloatArray]]:
    """``(lat, lon, t)`` of every leg's driven polyline, in the order of ``legs``' rows.

    A leg from a stop follows the zone's path to its target stop; a leg cut short by a
    re-route ends at its position then; a leg starting at a position follows
    :meth:`Zone.leg_from` from where the cut leg before it ended (docs/design.md §14).
    ``t`` is the time at each vertex. Rows whose stops the zone does not know (a table
    from elsewhere) are straight segments.
    """
    out: list[Any] = [None] * len(legs)
    rows = legs.reset_index(drop=True)
    for _, g in rows.groupby("vehicle_id", sort=True):
        prev: Position | None = None
        for k in g.sort_values(["t_depart", "t_arrive"], kind="stable").index:
            row = rows.loc[k]
            target = zone.stop_index.get(row.get("target_stop", ""))
            start = zone.stop_index.get(row.get("from_stop", ""))
            if target is not None and start is not None:
                leg = zone.leg(start, target)
            elif target is not None and row.get("from_stop") == "" and prev is not None:
                leg = zone.leg_from(prev, target)
            else:  # a table not written by the simulator: fall back to a straight segment
                out[k] = straight(row)
                prev = None
                continue
            t0 = float(row["t_depart"])
            if row["to_stop"] != "":
                out[k] = (leg.lat, leg.lon, t0 + leg.cum_s)
                prev = None
            else:
                pos = leg.position(float(row["t_arrive"]) - t0)
                m = pos.ahead
                out[k] = (np.append(leg.lat[:m], pos.lat), np.append(leg.lon[:m], pos.lon),
                          np.append(t0 + leg.cum_s[:m], t0 + pos.elapsed_s))
                prev = pos
    return out
