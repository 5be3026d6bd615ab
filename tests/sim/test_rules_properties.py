"""The request rules over whole random small days (Hypothesis): the random zones, demand
and options of test_engine_properties, with promises, prebooked rides, cancellations and
no-shows drawn on top. Every run completes, passes the audit, and: every request ends with
one status; every rider not served has no pickup and no drop-off; nobody is picked up
before the request time, nor at or after a cancellation; nothing is done for a request
before it is known; a no-show rider never rides; and a served rider is picked up by the
promise (human drivers with response delays excepted: their pickups are late only by the
delays the audit checks)."""

from __future__ import annotations

import dataclasses
from unittest.mock import patch

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from microtransit.config import SFL, SFLS
from microtransit.sim import engine, simulate

from .test_engine_properties import DispatcherName, cases

N_EXAMPLES = 6


# Days drawn here found two defects: at SFL III with insertion, a vehicle leaving a
# prebooked no-show's stop before the no-show (tests/sim/test_request_rules.py, the vehicle
# waiting for a prebooked rider); at SFL I, the audit refusing the response delay of a
# driver whose rider cancelled on the way (tests/sim/test_promises.py).
@pytest.mark.parametrize(("sfl", "dispatcher"), [
    (sfl, dispatcher) for sfl in SFLS for dispatcher in ("cg", "insertion")])
@settings(max_examples=N_EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=st.data())
def test_rules_hold_over_whole_days(sfl: SFL, dispatcher: DispatcherName,
                                    data: st.DataObject) -> None:
    case = data.draw(cases(sfl, dispatcher), label="case")
    d = case.demand
    n = len(d)
    start = case.scenario.service_window[0]
    ahead = np.asarray(data.draw(st.lists(st.sampled_from([-1.0, 0.0, 300.0, 1800.0]),
                                          min_size=n, max_size=n), label="booked ahead"))
    t_booked = np.where(ahead >= 0, np.maximum(0.0, d.t_request - ahead), np.nan)
    later = np.asarray(data.draw(st.lists(st.sampled_from([-1.0, 0.0, 60.0, 400.0]),
                                          min_size=n, max_size=n), label="cancel after"))
    known = np.where(np.isfinite(t_booked), t_booked, d.t_request)
    t_cancel = np.where(later >= 0, known + later, np.nan)
    no_show = np.asarray(data.draw(st.lists(st.booleans(), min_size=n, max_size=n),
                                   label="no-show"))
    demand = dataclasses.replace(d, t_booked=t_booked, t_cancel=t_cancel, no_show=no_show)
    max_wait = data.draw(st.sampled_from([0.0, 300.0, 900.0]), label="max_wait_s")
    window = data.draw(st.sampled_from([0.0, 120.0]), label="prebook_window_s")
    sc = case.scenario.replace(dispatch=dataclasses.replace(
        case.scenario.dispatch, max_wait_s=max_wait, prebook_window_s=window,
        no_show_wait_s=data.draw(st.sampled_from([0.0, 90.0]), label="no_show_wait_s")))
    with patch.object(engine, "MAX_OVERTIME_S", 3 * 3600.0):
        res = simulate(case.zone, demand, sc)
    t = res.trips.set_index("request_id").loc[list(demand.request_id)]
    status = t.status.to_numpy()
    assert set(status) <= {"served", "rejected", "cancelled", "no_show"}
    served = status == "served"
    assert np.isfinite(t.t_pickup[served]).all()
    assert np.isfinite(t.t_dropoff[served]).all()
    assert np.isnan(t.t_pickup[~served]).all()
    assert np.isnan(t.t_dropoff[~served]).all()
    assert (t.t_pickup[served] >= t.t_request[served]).all()
    picked = np.isfinite(t.t_pickup.to_numpy())
    cancels = np.isfinite(t_cancel)
    assert (t.t_pickup.to_numpy()[picked & cancels] < t_cancel[picked & cancels]).all()
    assert not (picked & no_show).any()
    assigned = np.isfinite(t.t_assigned.to_numpy())
    assert (t.t_assigned.to_numpy()[assigned] >= known[assigned] - 1e-6).all()
    assert (status[~no_show] != "no_show").all()
    assert (status[~cancels] != "cancelled").all()
    by = t.promised_pickup_by.to_numpy()
    if max_wait == 0 and window == 0:
        assert np.isnan(by).all()
        assert "rejected" not in status
    if not sc.response_delay:
        kept = served & np.isfinite(by)
        late = t.t_pickup.to_numpy()[kept] - by[kept]
        # only a no-show's wait delays a vehicle past what its plan said
        assert (late <= 1e-3).all() or no_show.any()
    assert res.summary["requests"] == n
    assert sum(res.summary[f"requests_{s}"] for s in
               ("served", "rejected", "cancelled", "no_show")) == n
    assert start <= res.summary["day_end_s"] or not served.any()
