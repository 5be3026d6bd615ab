"""Cost-per-user tables (docs/design.md §10; the paper's tables 6-9).

cost per user = hourly cost x service hours x fleet size / users, with 13 service hours
(06:00-19:00): :func:`microtransit.metrics.cost_per_user`, and to the cent
:func:`microtransit.metrics.cost_per_user_cents`, whose rounding is exact (rational
arithmetic, halves rounded up), so a table cell never depends on binary floating point.
The paper's user counts and hourly costs are in :mod:`microtransit.paper`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import pandas as pd

from microtransit.metrics.summary import cost_per_user, cost_per_user_cents
from microtransit.paper import DAILY_SERVICE_HOURS, HOURLY_COSTS


def cost_table(
    users: Mapping[int, float],
    fleets: Sequence[int],
    *,
    hourly: Sequence[int] = HOURLY_COSTS,
    hours: float = DAILY_SERVICE_HOURS,
) -> pd.DataFrame:
    """Cost per user in the paper's layout: one row per hourly cost, columns
    ``(ridership, fleet)``; cells in dollars rounded to the cent.

    ``users`` maps each ridership level to its user count (the paper's, or a sweep's).
    """
    cols = pd.MultiIndex.from_tuples(
        [(r, f) for r in sorted(users) for f in fleets], names=["ridership", "fleet"]
    )
    rows = []
    for h in hourly:
        row = []
        for r, f in cols:
            u = users[r]
            if float(u).is_integer() and float(hours).is_integer():
                row.append(float(cost_per_user_cents(h, f, int(u), hours=int(hours))))
            else:
                row.append(round(cost_per_user(h, f, u, hours=hours), 2))
        rows.append(row)
    return pd.DataFrame(rows, index=pd.Index(list(hourly), name="hourly_cost"), columns=cols)
