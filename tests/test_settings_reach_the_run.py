"""Every setting reaches the run: the seed the demand, the threshold the delays, the
pricing options the dispatcher, and each zone's service hours the library and the CLI."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from microtransit.config import (
    CAPACITY,
    SERVICE_HOURS,
    DispatchParams,
    DriverParams,
    PricingParams,
    Scenario,
)
from microtransit.experiments.grids import paper_grid
from microtransit.sim.run import make_dispatcher, scenario_demand, scenario_response_times
from microtransit.zone import load_zone
from microtransit.zone.catalog import zone_service_hours

HOUR = 3600.0


def _day(demand):
    return (demand.request_id, demand.pickup.tolist(), demand.dropoff.tolist(),
            demand.t_request.tolist(), demand.passengers.tolist())


def test_the_seed_reaches_the_demand(data_dir):
    zone = load_zone("belvedere", data_dir=data_dir)
    two = Scenario(zone="belvedere", ridership=2)
    a1 = scenario_demand(two.replace(seed=1), zone, data_dir=data_dir)
    a1_again = scenario_demand(two.replace(seed=1), zone, data_dir=data_dir)
    a2 = scenario_demand(two.replace(seed=2), zone, data_dir=data_dir)
    assert _day(a1) == _day(a1_again)  # the same seed: the same 2x day
    assert _day(a1) != _day(a2)  # another seed: another 2x day
    # demand_seed pins the demand while the seed moves the response delays
    pinned = [scenario_demand(two.replace(seed=s, demand_seed=0), zone, data_dir=data_dir)
              for s in (1, 2)]
    assert _day(pinned[0]) == _day(pinned[1])
    assert _day(pinned[0]) == _day(scenario_demand(two, zone, data_dir=data_dir))


def test_the_paper_grid_keeps_one_demand_per_zone_and_ridership():
    grid = paper_grid(seeds=3)
    assert {sc.demand_seed for sc in grid} == {0}
    assert {sc.seed for sc in grid if sc.sfl == "I"} == {0, 1, 2}


def test_service_hours_come_from_the_zone_in_python_and_on_the_cli():
    assert zone_service_hours("nyc-midtown") == (6 * HOUR, 9 * HOUR)
    assert Scenario(zone="nyc-midtown").service_window == (6 * HOUR, 9 * HOUR)
    # the CLI builds its scenario as Scenario().replace(zone=...): the same hours
    assert Scenario().replace(zone="nyc-midtown").service_window == (6 * HOUR, 9 * HOUR)
    assert Scenario().service_window == SERVICE_HOURS == (6 * HOUR, 19 * HOUR)
    # given hours win, and are written to config.toml; the zone's are not
    own = Scenario(zone="nyc-midtown", service_end_s=8 * HOUR)
    assert own.service_window == (6 * HOUR, 8 * HOUR)
    assert "service_end_s" not in Scenario(zone="nyc-midtown").to_toml()
    assert Scenario.from_dict(own.to_dict()) == own
    with pytest.raises(ValueError, match="before service_end_s"):
        Scenario(service_start_s=20 * HOUR)


def test_the_response_threshold_bounds_every_delay(tmp_path):
    sc = Scenario(sfl="I")
    default = scenario_response_times(sc)
    assert default is not None
    assert default.max() == pytest.approx(300.0)
    capped = scenario_response_times(sc.replace(driver=DriverParams(response_threshold_s=60.0)))
    assert capped is not None
    assert capped.max() == 60.0
    np.testing.assert_array_equal(capped, np.minimum(default, 60.0))
    assert scenario_response_times(sc.replace(sfl="II")) is None


def test_pricing_options_reach_the_dispatcher():
    """One source: the dispatcher reads ``[dispatch.pricing]`` itself, whoever makes it."""
    from microtransit.dispatch import ColumnGenerationDispatcher

    pricing = PricingParams(beam_width=2, positions=1, ordering_bases=1,
                            ordering_node_limit=50, eps=1e-4, vehicles_per_request=0)
    params = DispatchParams(pricing=pricing)
    sc = Scenario(dispatch=params)
    assert make_dispatcher(sc).pricing == pricing  # type: ignore[attr-defined]
    assert ColumnGenerationDispatcher(params).pricing == pricing
    # and a run's config.toml brings them back
    assert Scenario.from_dict(sc.to_dict()).dispatch == params


def test_capacity_is_defined_once():
    assert DispatchParams().capacity == CAPACITY == 6
    assert dataclasses.replace(DispatchParams(), capacity=4).capacity == 4
