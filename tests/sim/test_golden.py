"""Golden KPIs of a fixed small scenario (a 4x4 grid, 14 requests, 2 shuttles).

Recorded from the implementation of docs/design.md §1-§8 and checked for plausibility: waits
fall from SFL I to II (no response delay) to III (re-routing); SAVs share more and drive
less empty; SFL IV (idle stops 8 and 14, the morning's top pickup stops) drives the
fewest km here but waits a little longer than III. A change here means the simulated
behaviour changed: look before updating the numbers.
"""

from __future__ import annotations

import numpy as np
import pytest

from microtransit.config import Scenario
from microtransit.sim import simulate
from microtransit.zone import grid_zone

ROWS = [(1, 12, 21652.0, 2), (12, 1, 21864.0, 1), (7, 15, 22171.0, 3), (8, 11, 22420.0, 2),
        (5, 7, 22671.0, 3), (9, 6, 22865.0, 2), (3, 6, 23106.0, 3), (0, 13, 23313.0, 2),
        (2, 12, 23562.0, 1), (14, 7, 23841.0, 3), (3, 11, 24056.0, 2), (8, 0, 24329.0, 3),
        (11, 13, 24596.0, 2), (14, 4, 24729.0, 2)]

# sfl: wait mean s, travel mean s, km, empty km, shared km
GOLDEN = {
    # SFL I: drivers on the way to an idle stop are in V_idle_hat and respond to new
    # instructions with a delay (paper Section 3.2.1, 3.4); before that rule 200.357 s, 41.6 km
    "I": (202.071429, 171.428571, 43.2, 25.6, 1.6),
    "II": (143.214286, 171.428571, 38.4, 20.8, 1.6),
    "III": (117.5, 274.285714, 37.6, 14.0, 7.2),
    "IV": (123.214286, 202.857143, 36.8, 18.0, 3.6),
}


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
@pytest.mark.parametrize("sfl", ["I", "II", "III", "IV"])
def test_golden_kpis(sfl, dispatcher, demand_of):
    zone = grid_zone(4, 4, idle_stops=(0, 15))
    res = simulate(zone, demand_of(ROWS), Scenario(zone="grid", fleet=2, sfl=sfl, seed=1,
                                                   dispatcher=dispatcher),
                   response_times=np.array([10.0, 18.0, 40.0, 120.0]))
    s = res.summary
    got = (s["wait_mean_s"], s["travel_mean_s"], s["km_total"], s["empty_km"], s["shared_km"])
    assert got == pytest.approx(GOLDEN[sfl], abs=1e-5)
    assert s["fallbacks"] == 0  # the optimizer itself answered, in every epoch
    assert set(res.epochs.status) <= {"optimal", "empty"}
    assert s["requests"] == 14
    assert s["users"] == sum(r[3] for r in ROWS)
