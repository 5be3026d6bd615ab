"""Control: MPC rebalancing of idle shuttles and SFL IV idle-stop relocation.

The rules are docs/design.md §7 and §8.

Pure in-memory functions; see ``docs/rebalancing.md`` for the method and its choices.
"""

from microtransit.control.idle_stops import (
    SHIFT_SPLIT_S,
    shift_idle_stops,
    shift_index,
    shift_windows,
)
from microtransit.control.ratio import (
    Allocation,
    allocate,
    marginal_gain,
    ratio_objective,
    recent_demand,
)
from microtransit.control.rebalancer import (
    IdleVehicle,
    MPCRebalancer,
    RebalanceDecision,
    Rebalancer,
)
from microtransit.control.relocation import assignment_cost, nearest, relocate

__all__ = [
    "SHIFT_SPLIT_S",
    "Allocation",
    "IdleVehicle",
    "MPCRebalancer",
    "RebalanceDecision",
    "Rebalancer",
    "allocate",
    "assignment_cost",
    "marginal_gain",
    "nearest",
    "ratio_objective",
    "recent_demand",
    "relocate",
    "shift_idle_stops",
    "shift_index",
    "shift_windows",
]
