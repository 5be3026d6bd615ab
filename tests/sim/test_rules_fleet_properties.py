"""The request rules with fleet groups over random small whole runs (Hypothesis): random
groups (types, wheelchair places, shifts, breaks) as in test_fleet_properties, and on top
random promises (``max_wait_s``, prebooked windows), bookings ahead (``t_booked``),
cancellations and no-shows, at every SFL with both dispatchers. Every run finishes and
passes the full audit (``simulate`` raises otherwise; here also :func:`audit_run` on the
tables), and, recomputed from the tables and the configuration alone: every request ends
with one status and only a served one has times; nobody rides before the request time, at
or after a cancellation, or as a no-show; nothing is done before a request is known; no
vehicle carries more seats or wheelchair places than its type has; and a vehicle with a
shift picks up and drops off only within it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from microtransit.config import SFLS, Scenario
from microtransit.fleet import vehicle_specs
from microtransit.sim import audit_run, simulate
from microtransit.zone import grid_zone

from .conftest import make_demand

T0 = 6 * 3600.0
ZONE = grid_zone(3, 3, idle_stops=(0, 8))
D = np.array([5.0, 40.0])  # the response-time set at SFL I
STATUSES = {"served", "rejected", "cancelled", "no_show"}


@st.composite
def days(draw: st.DrawFn, sfl: str, dispatcher: str):  # type: ignore[no-untyped-def]
    n = draw(st.integers(1, 6))
    rows = []
    for _ in range(n):
        a = draw(st.integers(0, 8))
        b = draw(st.integers(0, 8).filter(lambda s, a=a: s != a))
        rows.append((a, b, T0 + draw(st.integers(0, 1800)), draw(st.integers(1, 3))))
    # a whole-day van always there: every request can be carried and finished
    groups: list[dict[str, object]] = [
        {"type": "van", "count": 1, "seats": 3, "wheelchair_places": 1,
         "start_stop": f"s{draw(st.integers(0, 8))}"}]
    for _ in range(draw(st.integers(0, 2))):
        g: dict[str, object] = {"type": draw(st.sampled_from(["shuttle", "sedan", "van"])),
                                "count": draw(st.integers(1, 2))}
        if draw(st.booleans()):
            start = T0 + draw(st.integers(0, 900))
            g["shift"] = [start, start + draw(st.integers(900, 2400))]
            if draw(st.booleans()):
                g["start_stop"] = f"s{draw(st.integers(0, 8))}"
            if draw(st.booleans()):
                early = start + draw(st.integers(0, 300))
                g["breaks"] = [{"length_s": draw(st.sampled_from([60, 300])),
                                "earliest_s": early, "latest_s": early + 300}]
                g["break_rule"] = draw(st.sampled_from(["when-idle", "staggered"]))
        groups.append(g)
    wheel = np.asarray([draw(st.booleans()) for _ in rows], dtype=bool)
    base = make_demand(rows)  # (in its own order of requests)
    t_request = base.t_request
    ahead = np.asarray(draw(st.lists(st.sampled_from([-1.0, 0.0, 300.0, 1800.0]),
                                     min_size=n, max_size=n)))
    t_booked = np.where(ahead >= 0, np.maximum(0.0, t_request - ahead), np.nan)
    known = np.where(np.isfinite(t_booked), t_booked, t_request)
    later = np.asarray(draw(st.lists(st.sampled_from([-1.0, 0.0, 60.0, 400.0]),
                                     min_size=n, max_size=n)))
    t_cancel = np.where(later >= 0, known + later, np.nan)
    no_show = np.asarray(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool)
    demand = dataclasses.replace(base, wheelchair=wheel, t_booked=t_booked,
                                 t_cancel=t_cancel, no_show=no_show)
    sc = Scenario.from_dict({
        "zone": "grid", "fleet": groups, "sfl": sfl, "dispatcher": dispatcher,
        "seed": draw(st.integers(0, 99)),
        "dispatch": {"preset": draw(st.sampled_from(["paper", "service"])),
                     "max_wait_s": draw(st.sampled_from([0.0, 300.0, 900.0])),
                     "prebook_window_s": draw(st.sampled_from([0.0, 120.0])),
                     "no_show_wait_s": draw(st.sampled_from([0.0, 90.0]))}})
    return demand, sc


@pytest.mark.parametrize(("sfl", "dispatcher"), [
    (sfl, dispatcher) for sfl in SFLS for dispatcher in ("cg", "insertion")])
@settings(max_examples=5, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=st.data())
def test_rules_and_fleet_groups_hold_over_whole_runs(sfl: str, dispatcher: str,
                                                     data: st.DataObject) -> None:
    demand, sc = data.draw(days(sfl, dispatcher), label="day")
    res = simulate(ZONE, demand, sc, response_times=D)  # audits; raises on a violation
    assert audit_run(ZONE, res.trips, res.legs, scenario=sc, demand=demand,
                     responses=res.responses, response_times=D,
                     idle_schedule=res.summary.get("idle_schedule")) == []
    t = res.trips.set_index("request_id").loc[list(demand.request_id)]
    status = t.status.to_numpy()
    assert set(status) <= STATUSES
    served = status == "served"
    pick, drop = t.t_pickup.to_numpy(), t.t_dropoff.to_numpy()
    assert np.isfinite(pick[served]).all()
    assert np.isfinite(drop[served]).all()
    assert np.isnan(pick[~served]).all()
    assert np.isnan(drop[~served]).all()
    assert (pick[served] >= t.t_request.to_numpy()[served]).all()
    cancels = np.isfinite(demand.t_cancel)
    assert (pick[served & cancels] < demand.t_cancel[served & cancels]).all()
    assert not (served & demand.no_show).any()
    assert (status[~demand.no_show] != "no_show").all()
    assert (status[~cancels] != "cancelled").all()
    known = np.where(np.isfinite(demand.t_booked), demand.t_booked, demand.t_request)
    assigned = np.isfinite(t.t_assigned.to_numpy())
    assert (t.t_assigned.to_numpy()[assigned] >= known[assigned] - 1e-6).all()
    if sc.dispatch.max_wait_s == 0 and sc.dispatch.prebook_window_s == 0:
        assert "rejected" not in status  # the whole-day van finishes every request
    # places per kind and shifts, from the served trips and the configuration
    specs = vehicle_specs(sc.fleet_groups, fleet=sc.fleet, seats=sc.dispatch.capacity,
                          stop_index=ZONE.stop_index)
    vid = t.vehicle_id.to_numpy()
    wc = demand.wheelchair.astype(np.int64)
    pax = t.passengers.to_numpy()
    legs = res.legs
    for sp in specs:
        mine = served & (vid == sp.vid)
        for leg in legs[legs.vehicle_id == sp.vid].itertuples():
            on = mine & (pick <= leg.t_depart + 1e-6) & (drop >= leg.t_arrive - 1e-6)
            assert int((pax - wc)[on].sum()) <= sp.seats
            assert int(wc[on].sum()) <= sp.wheelchair_places
        if sp.shifts:
            (s, e), = sp.shifts
            assert ((pick[mine] >= s) & (drop[mine] <= e)).all()
    assert sum(res.summary[f"requests_{s}"] for s in STATUSES) == len(demand)
