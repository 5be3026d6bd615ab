"""Dispatchers and rebalancers by name (microtransit.base.registry): a new one is one
registered factory, named by a scenario like the built-ins; an unknown name is one error
listing the known ones.

``grid_zone(3, 3, idle_stops=(0, 8))``: stops ``r * 3 + c``, 40 s per block; shuttle 0
starts at stop 0, shuttle 1 at stop 8 (tests/dispatch/test_third_party.py has the day by
hand).
"""

from __future__ import annotations

import pytest

from microtransit.base.registry import DISPATCHERS, REBALANCERS, Registry
from microtransit.config import Scenario
from microtransit.control import MPCRebalancer
from microtransit.control.registry import make_rebalancer, register_rebalancer
from microtransit.dispatch import ColumnGenerationDispatcher, InsertionDispatcher
from microtransit.dispatch.registry import make_dispatcher, register_dispatcher
from microtransit.errors import InputError
from microtransit.sim import simulate
from microtransit.zone import grid_zone

from .test_third_party import T0, demand, load_example


@pytest.fixture
def registered():
    """Register into a registry for one test, removed afterwards."""
    added: list[tuple[Registry, str]] = []

    def add(registry, name, factory):  # type: ignore[no-untyped-def]
        registry.register(name)(factory)
        added.append((registry, name))
        return factory

    yield add
    for registry, name in added:
        registry.unregister(name)


def test_builtin_names_build_the_builtin_components():
    assert list(DISPATCHERS) == ["cg", "insertion"]
    assert list(REBALANCERS) == ["mpc"]
    assert isinstance(make_dispatcher(Scenario()), ColumnGenerationDispatcher)
    assert isinstance(make_dispatcher(Scenario(dispatcher="insertion")), InsertionDispatcher)
    sc = Scenario.from_dict({"rebalance": {"mode": "parked-aware"}})
    reb = make_rebalancer(sc)
    assert isinstance(reb, MPCRebalancer)
    assert reb.params is sc.rebalance


def test_a_registered_dispatcher_runs_a_day_by_name(registered):
    # the docs' example dispatcher, named from a settings table: the same day as by hand
    made = []

    def nearest(scenario):  # type: ignore[no-untyped-def]
        made.append(scenario)
        return load_example()()

    registered(DISPATCHERS, "nearest", nearest)
    zone = grid_zone(3, 3, idle_stops=(0, 8))
    sc = Scenario.from_dict({"zone": "grid", "fleet": 2, "sfl": "II", "dispatcher": "nearest"})
    res = simulate(zone, demand([(1, 3, T0 + 600, 1), (4, 5, T0 + 3600, 2)]), sc)
    assert made == [sc]
    r0, r1 = res.trips.iloc[0], res.trips.iloc[1]
    assert (r0.vehicle_id, r0.t_pickup, r0.t_dropoff) == (0, T0 + 700, T0 + 810)
    assert (r1.vehicle_id, r1.t_pickup) == (1, T0 + 3660 + 80)
    assert res.summary["scenario"]["dispatcher"] == "nearest"
    assert res.summary["audit"] == "passed"


def test_a_registered_rebalancer_decides_where_idle_shuttles_go(registered):
    # r1 leaves shuttle 1 empty at stop 5: the nearest idle stop is 8 (one block), where
    # "mpc" (rebalancing off: nearest) sends it; "first" sends every shuttle to stop 0
    class First:
        calls = 0

        def rebalance(self, *, t_now, idle_stops, moving, parked, t_request,  # type: ignore[no-untyped-def]
                      pickup_idle):
            First.calls += 1
            return {v.vid: int(idle_stops[0]) for v in moving}

    registered(REBALANCERS, "first", lambda scenario: First())
    zone = grid_zone(3, 3, idle_stops=(0, 8))
    day = demand([(1, 3, T0 + 600, 1), (4, 5, T0 + 3600, 2)])
    ends = {}
    for name in ("mpc", "first"):
        sc = Scenario.from_dict({"zone": "grid", "fleet": 2, "sfl": "II", "rebalancer": name,
                                 "rebalance": {"enabled": False}})
        res = simulate(zone, day, sc, dispatcher=load_example()())
        last = res.legs[res.legs.vehicle_id == 1].sort_values("t_depart").iloc[-1]
        ends[name] = last.to_stop
    assert First.calls > 0
    assert ends == {"mpc": zone.stop_id[8], "first": zone.stop_id[0]}


@pytest.mark.parametrize(("key", "registry"), [("dispatcher", DISPATCHERS),
                                               ("rebalancer", REBALANCERS)])
def test_an_unknown_name_is_one_error_listing_the_known_ones(key, registry, registered):
    known = ", ".join(f'"{n}"' for n in registry)
    with pytest.raises(InputError) as err:
        Scenario.from_dict({key: "greedy"}, file="s.toml")
    assert str(err.value) == f's.toml, field \'{key}\': expected one of {known}, got "greedy"'
    with pytest.raises(InputError, match=f"unknown {key} 'greedy': expected one of {known}"):
        registry.factory("greedy")
    # a name registered later is accepted from then on, and listed
    registered(registry, "greedy", lambda scenario: None)
    assert Scenario.from_dict({key: "greedy"}).to_dict()[key] == "greedy"
    with pytest.raises(InputError, match='"greedy"'):
        registry.factory("other")


def test_a_name_is_registered_once():
    with pytest.raises(ValueError, match="already registered"):
        register_dispatcher("cg")(lambda scenario: None)
    with pytest.raises(ValueError, match="already registered"):
        register_rebalancer("mpc")(lambda scenario: None)
    with pytest.raises(ValueError, match="non-empty"):
        register_dispatcher("")(lambda scenario: None)
    assert list(DISPATCHERS) == ["cg", "insertion"]
