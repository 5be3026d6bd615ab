"""SFL III with the service preset and MPC rebalancing: a vehicle rerouted back to the stop
it was just leaving reaches it in a leg of no time, and a rider boards right after it.

The engine reports that leg empty (the rider boards after it arrives); the audit once
counted the rider on board (pickup time <= the leg's departure), and the run failed its own
audit ("vehicle 50 leg at 21780.0: reports 0 on board, trips say 1"). Found on the
nyc-midtown morning's first 10 minutes, 100 shuttles (docs/simulation.md, "Audit").
"""

from __future__ import annotations

import numpy as np

from microtransit.config import Scenario, rebalance_overrides
from microtransit.demand.city_scale import nyc_scaled_morning
from microtransit.sim import simulate
from microtransit.zone import load_zone

START = 6 * 3600.0


def test_a_zero_time_approach_leg_before_a_pickup_passes_the_audit():
    zone = load_zone("nyc-midtown")
    demand = nyc_scaled_morning(zone, 1, seed=0)
    end = START + 600.0
    demand = demand.select(np.flatnonzero(demand.t_request < end))
    scenario = Scenario().with_overrides({
        "zone": "nyc-midtown", "fleet": 100, "sfl": "III", "dispatcher": "insertion",
        "dispatch.preset": "service", **rebalance_overrides("paper"), "service_end_s": end})
    run = simulate(zone, demand, scenario)  # raises AuditError if the audit fails
    assert run.summary["audit"] == "passed"
    legs, trips = run.legs, run.trips[run.trips.status == "served"]
    # the case is there: a leg of no time into a stop, at the instant a rider of the same
    # vehicle is picked up there, reported empty
    m = legs.merge(trips, left_on=["vehicle_id", "to_stop", "t_arrive"],
                   right_on=["vehicle_id", "pickup_stop", "t_pickup"])
    approach = m[(m.t_depart == m.t_arrive) & (m.onboard_requests == 0)]
    assert len(approach) >= 1
