"""Control: MPC rebalancing of idle shuttles and SFL IV idle-stop relocation.

The rules are docs/design.md §7 and §8.

Pure in-memory functions; see ``docs/rebalancing.md`` for the method and its choices. A
bad argument (wrong shape, negative count) is a programming error and raises a plain
``ValueError``: user input reaches these functions only after it was checked, as
:class:`~microtransit.errors.InputError`, where it was read. The parts of the method
(``recent_demand``, ``marginal_gain``, ``nearest``, ``shift_windows``, ...) stay importable
from their modules.
"""

from microtransit.control.idle_stops import shift_idle_stops
from microtransit.control.ratio import Allocation, allocate
from microtransit.control.rebalancer import (
    IdleVehicle,
    MPCRebalancer,
    RebalanceDecision,
    Rebalancer,
)
from microtransit.control.registry import make_rebalancer, register_rebalancer
from microtransit.control.relocation import relocate

__all__ = [
    "Allocation",
    "IdleVehicle",
    "MPCRebalancer",
    "RebalanceDecision",
    "Rebalancer",
    "allocate",
    "make_rebalancer",
    "register_rebalancer",
    "relocate",
    "shift_idle_stops",
]
