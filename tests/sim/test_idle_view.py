"""The rebalancer's input read from the engine's cached idle-stop view (Engine._idle_view)
is what indexing the travel-time matrix each epoch gives, through SFL IV's idle-stop
changes."""

from __future__ import annotations

import numpy as np
import pytest

from microtransit.config import Scenario
from microtransit.sim.engine import COMMIT_PENALTY_S, Engine
from microtransit.zone import grid_zone

from .conftest import make_demand
from .test_engine_step import engine, random_rows


def idle_vehicles_by_indexing(e: Engine, t_tau: float, t_next: float):  # type: ignore[no-untyped-def]
    """The rebalancer's input as the engine computed it before the view: every epoch
    ``times[stop, idle_stops]`` indexed anew."""
    idle = e.idle_stops
    idle_pos = {int(s): k for k, s in enumerate(idle)}
    parked = np.zeros(len(idle), dtype=np.int64)
    moving = []
    commit_s = e.scenario.rebalance.commit_s
    for v in e.vehicles:
        if not v.is_idle or not e.roster.on_duty(v.vid):
            continue
        if v.drive is not None and not e.reroute:
            times = (v.drive.t_arrive - t_next) + e.times[v.drive.leg.end_stop, idle]
        elif v.drive is not None:
            times = e.zone.times_from(v.drive.position(t_next))[idle]
        elif (v.stop in idle_pos and v.target in (None, v.stop)
              and not e.scenario.rebalance.move_parked):
            parked[idle_pos[v.stop]] += 1
            continue
        else:
            times = e.times[v.stop, idle]
        times = np.asarray(times, dtype=np.float64)
        if (commit_s > 0 and v.drive is not None and v.target in idle_pos
                and t_tau - v.target_at < commit_s):
            times = times + COMMIT_PENALTY_S
            times[idle_pos[v.target]] -= COMMIT_PENALTY_S
        moving.append((v.vid, times, v.target))
    return parked, moving


@pytest.mark.parametrize(("sfl", "extra"), [("I", {}), ("II", {}), ("III", {}), ("IV", {}),
                                             ("III", {"rebalance.commit_s": 900.0}),
                                             ("II", {"rebalance.move_parked": True})])
def test_idle_view_gives_what_indexing_gives(sfl: str, extra: dict[str, object]) -> None:
    zone = grid_zone(4, 4, idle_stops=(0, 5, 15))
    scenario = Scenario(zone="grid", fleet=4, sfl=sfl, seed=2).with_overrides(extra)
    # a morning's requests and a few after 13:00, when SFL IV's second shift moves them
    rows = random_rows(11, 50, 16) + [(r[0], r[1], r[2] + 7.5 * 3600, r[3])
                                      for r in random_rows(12, 10, 16)]
    e = engine(zone, make_demand(rows), scenario)
    seen_stops = {tuple(e.idle_stops.tolist())}
    compared = 0
    while not e.finished:
        e.step()
        t_tau = e.t_epoch
        t_next = t_tau + e.params.epoch_s
        parked, moving = e._idle_vehicles(t_tau, t_next)
        want_parked, want_moving = idle_vehicles_by_indexing(e, t_tau, t_next)
        assert parked.tolist() == want_parked.tolist()
        assert [(m.vid, m.target) for m in moving] == [(v, tg) for v, _, tg in want_moving]
        for m, (_vid, times, _target) in zip(moving, want_moving, strict=True):
            assert m.times_to_idle.tobytes() == times.tobytes()
            compared += 1
        seen_stops.add(tuple(e.idle_stops.tolist()))
    assert compared > 0
    if sfl == "IV":
        assert len(seen_stops) > 1  # the idle stops moved at 13:00
