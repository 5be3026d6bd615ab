"""Rebalancers by name: ``Scenario.rebalancer`` names one of :data:`REBALANCERS`.

A new rebalancer (any object with the :class:`~microtransit.control.rebalancer.Rebalancer`
method) is one registered factory; an unknown name is one
:class:`~microtransit.errors.InputError` listing the known ones::

    from microtransit.control.registry import register_rebalancer

    @register_rebalancer("stay-put")
    def stay_put(scenario):
        return StayPut()
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from microtransit.base.registry import REBALANCERS
from microtransit.config import Scenario
from microtransit.control.rebalancer import MPCRebalancer, Rebalancer

__all__ = ["REBALANCERS", "make_rebalancer", "register_rebalancer"]

F = TypeVar("F", bound=Callable[..., Any])


def register_rebalancer(name: str) -> Callable[[F], F]:
    """Decorator: register ``factory(scenario) -> Rebalancer`` as rebalancer ``name``."""
    return REBALANCERS.register(name)


def make_rebalancer(scenario: Scenario) -> Rebalancer:
    """The scenario's rebalancer, built by the factory its ``rebalancer`` names."""
    rebalancer: Rebalancer = REBALANCERS.make(scenario.rebalancer, scenario)
    return rebalancer


def mpc(scenario: Scenario) -> MPCRebalancer:
    """``"mpc"``: the paper's model-predictive rebalancing, as ``[rebalance]`` sets it
    (docs/rebalancing.md)."""
    return MPCRebalancer(scenario.rebalance)
