"""Dispatchers by name: ``Scenario.dispatcher`` names one of :data:`DISPATCHERS`.

A new dispatcher needs no edit here or in the engine: register a factory that builds it
for a scenario, and scenarios (TOML, grids, Python) can name it::

    from microtransit.dispatch.registry import register_dispatcher

    @register_dispatcher("nearest")
    def nearest(scenario):
        return NearestVehicle()

An unknown name is one :class:`~microtransit.errors.InputError` listing the known ones
(docs/dispatch.md "Writing your own dispatcher").
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from microtransit.base.registry import DISPATCHERS
from microtransit.config import Scenario
from microtransit.dispatch.cg import ColumnGenerationDispatcher
from microtransit.dispatch.insertion import InsertionDispatcher
from microtransit.dispatch.ortools_backend import solver_factory
from microtransit.dispatch.types import Dispatcher

__all__ = ["DISPATCHERS", "make_dispatcher", "register_dispatcher"]

F = TypeVar("F", bound=Callable[..., Any])


def register_dispatcher(name: str) -> Callable[[F], F]:
    """Decorator: register ``factory(scenario) -> Dispatcher`` as dispatcher ``name``."""
    return DISPATCHERS.register(name)


def make_dispatcher(scenario: Scenario) -> Dispatcher:
    """The scenario's dispatcher, built by the factory its ``dispatcher`` names."""
    dispatcher: Dispatcher = DISPATCHERS.make(scenario.dispatcher, scenario)
    return dispatcher


def column_generation(scenario: Scenario) -> ColumnGenerationDispatcher:
    """``"cg"``: RTDARS column generation (docs/dispatch.md), on the scenario's LP solver."""
    return ColumnGenerationDispatcher(scenario.dispatch,
                                      solver_factory=solver_factory(scenario.dispatch.solver))


def insertion(scenario: Scenario) -> InsertionDispatcher:
    """``"insertion"``: greedy insertion of each request (docs/dispatch.md)."""
    return InsertionDispatcher(scenario.dispatch)
