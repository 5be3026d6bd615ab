"""The city-scale speed-ups are exact on a real morning: the first hour of the nyc-midtown
2013-01-03 morning (865 requests, 100 shuttles, service preset, MPC rebalancing) gives
trip for trip and leg for leg what the code gave before any of them (289bca2, the commit
before the first, 610db61; docs/dispatch.md "City scale"), for both dispatchers at SFL II
and III.

The expected digests and KPIs below were written by 289bca2's ``microtransit run`` on the
same requests (``--requests`` with this hour, ``--preset service --rebalance paper
--fleet 100``). Every pruning rule since (the ETA table, the bounds, the beam and position
pruning, the drop-off bound, the pricing shares, ...) claims to change nothing, so a rule
that loses or adds one insertion changes a pickup time here and fails this test. The whole
morning was compared the same way (docs/dispatch.md "Exact on the whole 1x morning").
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from microtransit.config import Scenario, rebalance_overrides
from microtransit.demand import load_demand
from microtransit.sim import simulate
from microtransit.zone import load_zone

HOUR_END_S = 7 * 3600.0

#: (dispatcher, SFL) -> (trips digest, legs digest, mean wait, p95 wait, mean ride, metres),
#: as 289bca2 wrote them.
BEFORE = {
    ("insertion", "II"): ("5e9c958920b8b1cc", "343b860c610cad92", 135.806471048136,
                          257.93790099928736, 342.9664905806878, 1614628.667788553),
    ("insertion", "III"): ("12375354c1cea6a4", "903f29b21d164450", 127.38045180253398,
                           253.5126147664035, 347.9021576154463, 1508505.6708690338),
    ("cg", "II"): ("99fc9bc826addd41", "42be5ac1f1f9879b", 132.2212877282294,
                   242.69657678805598, 342.16971983109926, 1601481.3413400846),
    ("cg", "III"): ("dd6f0d5b5adc9487", "d4d72890d74eb88e", 121.56340052393823,
                    237.914826323618, 350.09699093746707, 1496987.5959591889),
}


def trips_digest(trips) -> str:  # type: ignore[no-untyped-def]
    """sha256 of every served trip's vehicle and times, printed to the microsecond (a text
    digest, so that it does not depend on how a library version hashes a frame)."""
    rows = trips.sort_values("request_id")
    text = "\n".join(
        f"{r.request_id},{r.vehicle_id},{r.t_assigned:.6f},{r.t_pickup:.6f},{r.t_dropoff:.6f}"
        for r in rows.itertuples())
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def legs_digest(legs) -> str:  # type: ignore[no-untyped-def]
    """sha256 of every leg's vehicle, times, stops, kind and load, to the microsecond."""
    rows = legs.sort_values(["vehicle_id", "t_depart", "t_arrive"], kind="stable")
    text = "\n".join(
        f"{r.vehicle_id},{r.t_depart:.6f},{r.t_arrive:.6f},{r.from_stop},{r.to_stop},"
        f"{r.kind},{r.onboard_passengers},{r.distance_m:.3f}"
        for r in rows.itertuples())
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@pytest.mark.parametrize(("dispatcher", "sfl"), sorted(BEFORE))
def test_first_hour_of_the_1x_morning_as_before_the_speed_ups(dispatcher: str,
                                                              sfl: str) -> None:
    zone = load_zone("nyc-midtown")
    demand = load_demand(zone, day="2013-01-03")
    demand = demand.select(np.flatnonzero(demand.t_request < HOUR_END_S))
    scenario = Scenario().with_overrides({
        "zone": "nyc-midtown", "day": "2013-01-03", "fleet": 100, "sfl": sfl,
        "dispatcher": dispatcher, "dispatch.preset": "service",
        **rebalance_overrides("paper")})
    run = simulate(zone, demand, scenario)
    trips = run.trips[run.trips.status == "served"]
    assert len(trips) == 865
    wait = trips.t_pickup - trips.t_request
    ride = trips.t_dropoff - trips.t_pickup
    got = (trips_digest(trips), legs_digest(run.legs), float(wait.mean()),
           float(wait.quantile(0.95)), float(ride.mean()), float(run.legs.distance_m.sum()))
    want = BEFORE[(dispatcher, sfl)]
    assert got[:2] == want[:2]
    assert got[2:] == pytest.approx(want[2:], rel=1e-12)
