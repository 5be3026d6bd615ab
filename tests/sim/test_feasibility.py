"""Settings that can never finish a day are found before it (issue 16 item 10): groups
larger than the seats, and prices at which serving never beats leaving a request
unserved; where only some requests are priced out, the late error names the setting."""

from __future__ import annotations

import itertools
from unittest.mock import patch

import numpy as np
import pytest

from microtransit.config import DispatchParams, EngineParams, Scenario
from microtransit.dispatch.master import penalty
from microtransit.dispatch.types import RequestTable
from microtransit.errors import InputError, MicrotransitError
from microtransit.sim import engine, simulate
from microtransit.sim.feasibility import epoch_starts, never_worth_serving
from microtransit.zone import grid_zone

from .conftest import make_demand

T0 = 6 * 3600.0


def _table(t_request: list[float], direct_s: float = 120.0) -> RequestTable:
    n = len(t_request)
    return RequestTable(pickup=np.zeros(n, dtype=np.int64), dropoff=np.ones(n, dtype=np.int64),
                        passengers=np.ones(n, dtype=np.int64),
                        t_request=np.array(t_request, dtype=float),
                        direct_s=np.full(n, direct_s), max_ride_s=np.full(n, 1e6))


def _brute_force(req: RequestTable, p: DispatchParams, start: float, limit: float,
                 latency: str) -> list[bool]:
    """Every epoch start up to the limit, the bound against the penalty (no shortcut)."""
    lag = p.epoch_s if latency == "epoch" else 0.0
    out = []
    for e, d in zip(req.t_request, req.direct_s, strict=True):
        worth = False
        for k in range(epoch_starts(start, p.epoch_s, limit)):
            t = start + k * p.epoch_s
            if t < e or (t == e and lag > 0):
                continue  # not shown yet
            g, _ = penalty(t, float(e), p, direct_s=float(d))
            worth = worth or g >= p.wait_weight * (t + lag - e) + p.ride_weight * (p.dwell_s + d)
        out.append(not worth)
    return out


@pytest.mark.parametrize(("wait", "ride", "epoch", "latency", "cap", "rule"), [
    *itertools.product((1.0, 14.0, 60.0, 1000.0), (0.0, 3.0), (30.0, 600.0, 3600.0),
                       ("epoch", "none"), (1e6, 5e3), ("paper",)),
    (1000.0, 0.0, 30.0, "epoch", 1e6, "service"),
])
def test_the_four_epochs_shortcut_matches_every_epoch(wait: float, ride: float, epoch: float,
                                                      latency: str, cap: float,
                                                      rule: str) -> None:
    p = DispatchParams(wait_weight=wait, ride_weight=ride, epoch_s=epoch,
                       penalty_cap=cap, penalty_rule=rule)  # type: ignore[arg-type]
    limit = T0 + 4 * 3600.0
    times = [T0 - 50.0, T0, T0 + 0.5, T0 + epoch, T0 + 1234.5, T0 + 7200.0, limit - 1.0,
             limit + 10.0]
    req = _table(times)
    got = never_worth_serving(req, p, service_start_s=T0, t_limit_s=limit, latency=latency)
    assert list(got) == _brute_force(req, p, T0, limit, latency)


def test_by_hand() -> None:
    # paper penalty 420 * 2^(age / 300 s) (age at the epoch start); serving decided at an
    # epoch start costs >= wait_weight * (age + 30 s). A request 1 s before an epoch start:
    one = _table([T0 + 29.0])
    # 14 per s: 420 * 2^(1/300) = 421 < 14 * 31 = 434 at once; at age 571 s, the last epoch
    # before T0 + 600, still 420 * 2^(571/300) = 1570 < 14 * 601 = 8414: never worth it
    p = DispatchParams(wait_weight=14.0)
    assert never_worth_serving(one, p, service_start_s=T0, t_limit_s=T0 + 600.0)[0]
    # ... but the penalty doubles every 300 s: by age 3571 s it is at its cap (1e6), far
    # above 14 * 3601 = 50414, so with an hour to go it is served
    assert not never_worth_serving(one, p, service_start_s=T0, t_limit_s=T0 + 3600.0)[0]
    # 13 per s: 13 * 31 = 403 <= 421 at the first epoch
    assert not never_worth_serving(one, DispatchParams(wait_weight=13.0), service_start_s=T0,
                                   t_limit_s=T0 + 600.0)[0]


def test_groups_larger_than_the_seats_are_refused_before_the_day() -> None:
    zone = grid_zone(2, 2)
    sc = Scenario(zone="grid", fleet=1, sfl="II", service_start_s=T0, service_end_s=T0 + 900,
                  dispatch=DispatchParams(capacity=2))
    day = make_demand([(0, 1, T0 + 60, 1), (1, 2, T0 + 90, 3), (2, 3, T0 + 99, 5)])
    with patch.object(engine.Engine, "run", side_effect=AssertionError("the day ran")), \
            pytest.raises(InputError, match=r"up to 5 riders, request r2.*at least 5") as info:
        simulate(zone, day, sc)
    assert info.value.field == "dispatch.capacity"


def test_a_day_priced_out_is_refused_and_a_partly_priced_out_one_fails_naming_it() -> None:
    zone = grid_zone(2, 2)
    sc = Scenario(zone="grid", fleet=1, sfl="II", service_start_s=T0, service_end_s=T0 + 900,
                  dispatch=DispatchParams(wait_weight=1000.0))
    day = make_demand([(0, 1, T0 + 61), (1, 2, T0 + 95)])
    with patch.object(engine.Engine, "run", side_effect=AssertionError("the day ran")), \
            pytest.raises(InputError, match="no request of the day ever worth serving") as info:
        simulate(zone, day, sc)
    assert info.value.field == "dispatch.wait_weight"
    with pytest.raises(InputError) as info:
        simulate(zone, day, sc.replace(dispatch=DispatchParams(epoch_s=3600.0)))
    assert info.value.field == "dispatch.epoch_s"
    # without plan latency a request shown at the very epoch start is worth serving (its
    # bound is 0), the other one never is: the day fails late, naming the setting
    none = sc.replace(dispatch=DispatchParams(wait_weight=1000.0),
                      engine=EngineParams(latency="none"))
    late = make_demand([(0, 1, T0 + 60), (1, 2, T0 + 95)])
    with patch.object(engine, "MAX_OVERTIME_S", 600.0), \
            pytest.raises(MicrotransitError, match="1 of them never cost less to serve") as err:
        simulate(zone, late, none)
    assert "dispatch.wait_weight" in str(err.value)
    assert "fleet" not in str(err.value)


def test_the_paper_settings_price_every_request_in() -> None:
    req = _table(list(np.linspace(T0, T0 + 13 * 3600, 200)), direct_s=900.0)
    for p, latency in ((DispatchParams(), "epoch"),
                       (DispatchParams.from_preset("service"), "none")):
        assert not never_worth_serving(req, p, latency=latency, service_start_s=T0,
                                       t_limit_s=T0 + 25 * 3600).any()


def test_a_day_the_fleet_cannot_carry_names_the_fleet_and_slow_visits() -> None:
    zone = grid_zone(3, 3)
    # nine requests at the end of a 15-minute service, one shuttle, 2 minutes of overtime
    day = make_demand([(k % 9, (k + 4) % 9, T0 + 840 + k) for k in range(9)])
    sc = Scenario(zone="grid", fleet=1, sfl="II", dispatcher="insertion", service_start_s=T0,
                  service_end_s=T0 + 900)
    with patch.object(engine, "MAX_OVERTIME_S", 120.0):
        with pytest.raises(MicrotransitError, match=r"fleet = 1 shuttle\(s\) too small") as err:
            simulate(zone, day, sc)
        assert "dwell_s" not in str(err.value)
        slow = sc.replace(dispatch=DispatchParams(dwell_s=600.0))
        with pytest.raises(MicrotransitError, match=r"dispatch.dwell_s = 600 s"):
            simulate(zone, day, slow)
