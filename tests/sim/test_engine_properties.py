"""Properties of the whole engine on random small instances (Hypothesis).

Random zones (a few stops on a random strongly connected road graph, with congestion),
random demand, fleets, capacities, SFLs, dispatchers, LP backends, presets and dispatch
and rebalancing options: every run
completes, passes the audit (``simulate`` audits by default and raises on a violation;
docs/design.md §1, §4-§8), serves every request exactly once, and never needs the
solver fallback.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from typing import Literal
from unittest.mock import patch

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from microtransit.config import SFL, SFLS, DispatchParams, EngineParams, RebalanceParams, Scenario
from microtransit.demand.model import Demand
from microtransit.errors import InputError
from microtransit.sim import engine, simulate
from microtransit.zone import RoadGraph, Zone, zone_from_graph

from ..conftest import check_sound
from .conftest import make_demand

EPOCH_S = 30.0
DispatcherName = Literal["cg", "insertion"]


@dataclass(frozen=True)
class Case:
    zone: Zone
    demand: Demand
    scenario: Scenario


@st.composite
def zones(draw: st.DrawFn) -> Zone:
    """2-7 stops on the nodes of a random strongly connected digraph (a Hamiltonian cycle
    plus random edges, some one-way, up to two nodes without a stop)."""
    n_stops = draw(st.integers(2, 7))
    n_nodes = n_stops + draw(st.integers(0, 2))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    perm = rng.permutation(n_nodes)
    n_extra = draw(st.integers(0, 2 * n_nodes))
    tail = np.concatenate([perm, rng.integers(0, n_nodes, n_extra)])
    head = np.concatenate([np.roll(perm, -1), rng.integers(0, n_nodes, n_extra)])
    length = rng.uniform(80.0, 900.0, len(tail))
    speed = rng.uniform(4.0, 16.0, len(tail))
    lat = 33.70 + rng.random(n_nodes) * 0.02
    lon = -84.30 + rng.random(n_nodes) * 0.02
    graph = RoadGraph.from_edges(lat, lon, tail, head, length, speed)
    stops = np.sort(rng.choice(n_nodes, n_stops, replace=False))
    idle = draw(st.lists(st.integers(0, n_stops - 1), min_size=1, max_size=n_stops,
                         unique=True))
    a = draw(st.sampled_from([0.0, 0.0, 7.5, 20.0]))
    b = draw(st.sampled_from([1.0, 1.0, 1.3]))
    return zone_from_graph("rand", graph, stops, stop_ids=[f"s{k}" for k in range(n_stops)],
                           idle_stops=np.array(sorted(idle)), congestion_a_s=a,
                           congestion_b=b)


#: HiGHS twice as often as OR-Tools (a dev dependency; skipped when absent)
BACKENDS = ["highs", "highs", *(["ortools"] if importlib.util.find_spec("ortools") else [])]
REBALANCE = [RebalanceParams(), RebalanceParams(mode="parked-aware"),
             RebalanceParams(enabled=False), RebalanceParams(enabled=False, park="anywhere")]


@st.composite
def cases(draw: st.DrawFn, sfl: SFL, dispatcher: DispatcherName) -> Case:
    zone = draw(zones())
    n_stops = zone.n_stops
    capacity = draw(st.integers(1, 6))
    # 06:00, or 12:40 so that the 13:00 shift change (SFL IV) falls inside the service
    start = draw(st.sampled_from([6 * 3600.0, 12 * 3600.0 + 2400.0]))
    span = draw(st.sampled_from([900.0, 1800.0, 3600.0]))
    request = st.tuples(
        st.integers(0, n_stops - 1), st.integers(1, n_stops - 1),
        # whole seconds, sometimes on an epoch boundary
        st.one_of(st.integers(0, int(span) - 1),
                  st.integers(0, int(span / EPOCH_S) - 1).map(lambda k: int(k * EPOCH_S))),
        st.integers(1, capacity))
    raw = draw(st.lists(request, min_size=1, max_size=20))
    # the drop-off is another stop: shift by 1..n-1
    rows = [(p, (p + s) % n_stops, start + t, q) for p, s, t, q in raw]
    preset = draw(st.sampled_from(["paper", "service"]))
    dispatch = DispatchParams.from_preset(
        preset,
        capacity=capacity,
        solver=draw(st.sampled_from(BACKENDS)),
        # at least the dwell: a request alone must fit its ride-time limit (see
        # test_unservable_request_fails_loudly)
        ride_slack_s=draw(st.sampled_from([30.0, 600.0])),
    )
    engine = EngineParams.from_preset(
        preset,
        latency=draw(st.sampled_from(["epoch", "none"])),
        reassign=draw(st.sampled_from(["never", "sav", "always"])),
        fleet_start=draw(st.sampled_from(["idle-stops", "spread", "index"])),
    )
    scenario = Scenario(
        zone="rand", fleet=draw(st.integers(1, 4)), sfl=sfl, seed=draw(st.integers(0, 99)),
        dispatcher=dispatcher,
        service_start_s=start, service_end_s=start + span, dispatch=dispatch, engine=engine,
        rebalance=draw(st.sampled_from(REBALANCE)),
    )
    return Case(zone, make_demand(rows, zone="rand"), scenario)


#: examples per SFL and dispatcher (8 pairs: 64 runs, a few seconds in all)
N_EXAMPLES = 8


@pytest.mark.parametrize("dispatcher", ["cg", "insertion"])
@pytest.mark.parametrize("sfl", SFLS)
@settings(max_examples=N_EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=st.data())
def test_every_request_served_once_and_audit_passes(sfl: SFL, dispatcher: DispatcherName,
                                                    data: st.DataObject) -> None:
    case = data.draw(cases(sfl, dispatcher), label="case")
    # a day of at most 20 requests not over 3 h after the end of service is broken: fail
    # then rather than after the engine's 12 h (keeps shrinking a failure quick)
    with patch.object(engine, "MAX_OVERTIME_S", 3 * 3600.0):
        res = simulate(case.zone, case.demand, case.scenario)  # audits; raises on a violation
    check_sound(case.zone, case.demand, res)  # a check that can fail, unlike summary["audit"]
    trips = res.trips
    assert len(trips) == len(case.demand)
    assert trips.request_id.is_unique
    assert np.isfinite(trips.t_pickup).all()
    assert np.isfinite(trips.t_dropoff).all()
    assert (trips.t_pickup >= trips.t_request).all()
    assert (trips.t_assigned <= trips.t_pickup).all()
    # a ride lasts at least the direct time
    assert (trips.t_dropoff - trips.t_pickup >= trips.direct_time_s - 1e-6).all()
    assert (trips.vehicle_id >= 0).all()
    assert trips.vehicle_id.lt(case.scenario.fleet).all()
    assert res.summary["fallbacks"] == 0
    assert set(res.epochs.status) <= {"optimal", "time_limit", "empty"}


def test_unservable_request_fails_loudly() -> None:
    # Found by the property above with ride_slack_s = 0: a 7.6 s trip may ride at most
    # max(2 x 7.6, 7.6 + 0) = 15.2 s, but a ride lasts at least the 30 s dwell plus the
    # trip, so no route serves it. It is refused before the day starts, naming the
    # request and the setting to change.
    zone = zone_from_graph("two", RoadGraph.from_edges(
        np.array([33.70, 33.7007]), np.array([-84.30, -84.30]), np.array([0, 1]),
        np.array([1, 0]), np.array([76.0, 76.0]), np.array([10.0, 10.0])),
        np.array([0, 1]), stop_ids=["a", "b"], idle_stops=np.array([0]))
    t0 = 6 * 3600.0
    sc = Scenario(zone="two", fleet=1, sfl="II", dispatcher="insertion", service_start_s=t0,
                  service_end_s=t0 + 900, dispatch=DispatchParams(ride_slack_s=0.0))
    with pytest.raises(InputError, match=r"request r0 can never be served") as info:
        simulate(zone, make_demand([(0, 1, t0 + 60)], zone="two"), sc)
    assert info.value.field == "dispatch.ride_slack_s"
    ok = sc.replace(dispatch=DispatchParams(ride_slack_s=30.0))
    demand = make_demand([(0, 1, t0 + 60)], zone="two")
    check_sound(zone, demand, simulate(zone, demand, ok))
