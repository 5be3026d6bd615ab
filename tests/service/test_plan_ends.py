"""The bookings' plan ends kept per decision time (``PlanEnds``, docs/service.md "Load"):
after a change only the vehicles whose plan inputs differ are timed again, and the
result is the same, to the bit, as timing the whole fleet afresh."""

from __future__ import annotations

import contextlib
import random

import numpy as np
import pytest

from microtransit.errors import InputError
from microtransit.service.core import PLAN_ENDS_KEPT, PlanEnds, Service, ServiceError
from microtransit.zone.model import Zone

from .conftest import T0, grid_scenario


@pytest.mark.parametrize(("sfl", "seed"), [("II", 1), ("III", 2), ("III", 3), ("I", 4)])
def test_plan_ends_kept_and_refreshed_equal_the_whole_fleet_timed_afresh(
        grid: Zone, tmp_path, sfl: str, seed: int) -> None:  # type: ignore[no-untyped-def]
    from microtransit.service import Store, sqlite_url

    store = Store(sqlite_url(tmp_path / "svc"))
    svc = Service(grid, grid_scenario(sfl=sfl, fleet=6, dispatcher="insertion"), store)
    rng = random.Random(seed)
    refreshed = partly = 0
    inner = PlanEnds.refresh

    def counting(self: PlanEnds, eng) -> int:  # type: ignore[no-untyped-def]
        nonlocal refreshed, partly
        changed = inner(self, eng)
        refreshed += 1
        partly += 0 < changed < len(eng.vehicles)
        return changed

    PlanEnds.refresh = counting  # type: ignore[method-assign]
    try:
        for _ in range(160):
            action, ran = rng.random(), 0
            if action < 0.55:
                p, d = rng.sample(range(16), 2)
                ahead = rng.choice([0.0, 0.0, 0.0, 40.0, 95.0, 400.0])
                svc.submit({"pickup": {"stop": f"s{p}"}, "dropoff": {"stop": f"s{d}"},
                            "t_request": svc.now + ahead,
                            "passengers": rng.choice([1, 1, 2])})
            elif action < 0.85:
                ran = svc.advance(svc.now + rng.choice([7.0, 30.0, 30.0, 61.0, 150.0])
                                  )[1]["epochs"]
            elif svc.riders:
                n = rng.randrange(len(svc.riders))
                with contextlib.suppress(ServiceError, InputError):  # refused: nothing changes
                    svc.cancel(n)
            eng = svc.engine
            if 0.55 <= action < 0.85 and ran:
                # the advance brought the clock's next decision up to date itself
                assert not svc._ends_dirty
                assert svc._decision_time(svc.now) in svc._ends_checked
            if not svc._ends_dirty:  # what is kept as checked is right as it stands
                for t_dec in svc._ends_checked:
                    fresh = PlanEnds.of(eng, t_dec)
                    np.testing.assert_array_equal(svc._plan_ends[t_dec].end_t, fresh.end_t)
                    np.testing.assert_array_equal(svc._plan_ends[t_dec].rows, fresh.rows)
            for t_dec in [*sorted(svc._plan_ends), svc.now + 30.0 - (svc.now - T0) % 30.0]:
                end_t, rows = svc._ends_at(t_dec)
                fresh = PlanEnds.of(eng, t_dec)
                np.testing.assert_array_equal(end_t, fresh.end_t)
                np.testing.assert_array_equal(rows, fresh.rows)
            assert len(svc._plan_ends) <= PLAN_ENDS_KEPT
    finally:
        PlanEnds.refresh = inner  # type: ignore[method-assign]
        store.close()
    # the kept ends were refreshed, and often only some vehicles were timed again
    assert refreshed > 40, refreshed
    assert partly > 10, partly
