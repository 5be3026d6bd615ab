"""An independent check of a run's output tables (docs/simulation.md "Outputs and the audit").

The audit judges a run from its tables (``trips``, ``legs``, ``responses``), the zone's raw
data, the day's requests and the scenario, never from the engine's state or the engine's
own helpers: paths are recomputed from the zone's raw road edges (or, for a matrix-only
zone, its raw stop-to-stop matrices), not with ``Zone.leg``, and the SFL IV idle stops are
recomputed from the day's requests, not taken from the engine. The rules:

1. *Trips.* Every request of the day's demand is in ``trips`` exactly once, with the
   demand's user, stops, request time and group size, and nothing else is; each is picked
   up once and dropped off once, later, by a vehicle; no negative wait; ``t_request <=
   t_assigned <= t_pickup``, with ``t_assigned`` an epoch boundary (docs/design.md §1).
2. *Ride limits* (docs/design.md §5). ``direct_time_s`` is the congested fastest path
   from the pickup to the drop-off stop, recomputed from the raw graph (or matrices), and
   every ride (``t_dropoff - t_pickup``) lasts at most ``max(ride_factor * direct,
   direct + ride_slack_s)`` of that recomputed direct time, plus the time its vehicle
   stood at a no-show's stop beyond the planned dwell while the rider was on board (a
   wait no plan foresees; docs/operating-rules.md "Cancellations and no-shows"). The
   engine's ride allowance (a planned rider may keep the ride the current plan gives it)
   never lets a ride past more: the engine carries out its plans exactly as they were
   evaluated but for no-shows, so the allowance exceeds the limit otherwise only after a
   dispatcher returned a plan beyond it (docs/simulation.md "Outputs and the audit").
3. *Stops and loads.* The vehicle stood at the pickup and drop-off stop at those times;
   loads never exceed the capacity and equal what the legs report.
4. *Dwell* (docs/design.md §4). After every pickup or drop-off the vehicle stands at
   least ``dwell_s`` at that stop. Events at one stop while the vehicle stands there share
   that dwell, so the rule is: each stop event at time ``t`` of a stand that ends at ``b``
   (the next departure) has ``b >= t + dwell_s``.
5. *Legs* (docs/design.md §2, §6). Each vehicle's legs are continuous in time and place.
   A leg from a stop takes the fastest free-flow path of the raw graph, congested as
   ``a + b * f``, and its distance lies between the shortest and the longest fastest
   path's (equal unless fastest paths tie); a cut leg ends where
   that path puts the vehicle after the elapsed time (positions interpolated along edges
   in proportion to time); a leg from a position (a re-route) takes the faster of
   "carry on along the cut leg, then onward" and "on to the next road node, then any
   fastest path" (matrix zones: "turn back to the stop just left, then onward").
6. *Human drivers* (SFL I, II): no leg is ever cut or starts mid-road.
7. *Response delays* (docs/design.md §6). SFL I: every delay is a member of the set ``D``;
   it is drawn for an idle vehicle (nobody on board, no assigned request outstanding)
   standing at a stop or driving to an idle stop (a relocation leg, never a service one);
   the vehicle leaves the stop where it responds no earlier than ``t + delay`` of the last
   draw; and a vehicle that stood idle at a stop does not leave it without a draw. SFL
   II-IV: no response delay at all.
8. *SFL IV idle stops* (docs/design.md §8): recomputed per shift from the day's requests
   (the most frequent pickup stops, ties by total travel time to the shift's pickups, then
   stop index, filled from the zone's idle stops); an engine schedule, when given, must
   be an optimal choice under that rule.
9. *Idle vehicles only at idle stops* (docs/design.md §2): at a stop that is not an idle
   stop (of the recomputed schedule) no vehicle stands longer than a dwell, two epochs and
   the largest response delay without a pickup or drop-off there (from its arrival, from
   each such stop event, to its departure: a shuttle serving riders who keep arriving at a
   stop is working, not waiting), and every vehicle ends the day at an idle stop; off with
   ``park = "anywhere"``. A vehicle with shifts may stand at its start and end stops.
10. *Fleet rules* (``[[fleet]]`` groups, docs/operating-rules.md "Audit"): places per kind
    (seats, wheelchair places) never exceeded; no pickup, drop-off or service leg outside
    a vehicle's shifts; each break of a shift worked taken as configured.

10. *Promises* (docs/operating-rules.md): each trip's ``promised_pickup_by`` is the one the
    scenario gives it (``max_wait_s``, ``prebook_window_s``; with ``quote = "at-request"``
    its ``quoted_pickup`` plus ``quote_slack_s`` within those); a rejected request had one
    (with quotes: no quote) and no vehicle; a quote is not before its request or its
    decision; a served rider is picked up by it, or later only by the response delays
    and no-show waits of its vehicle between its assignment and its pickup.
11. *Prebooked rides*: ``t_booked`` as the demand gives it, at most ``t_request``; nothing
    assigned before it; no pickup before ``t_request``.
12. *Cancellations*: ``t_cancel`` as the demand gives it; nobody picked up at or after it;
    ``cancelled`` only for a rider who cancelled.
13. *No-shows*: ``no_show`` as the demand gives it; such a rider never rides; a
    ``no_show`` trip names the vehicle that came, and it stood at the pickup stop from
    ``t_no_show`` for at least ``no_show_wait_s``.

Rule 1 applies to served trips; a trip not served has neither pickup nor drop-off. Rule 9
counts a wait for a booked rider and a no-show's wait as work.

Each group of rules is a module of this package (``trips``, ``legs``, ``stops``, ``places``,
``responses``, ``idle``, ``shifts``, ``breaks``); :data:`RULES` lists the rule functions
:func:`audit_run` applies, in order. A new rule is a function ``rule(ctx: AuditContext) ->
list[str]`` (one message per violation, ``[]`` when it does not apply to the scenario) in a
module of its own, added to :data:`RULES`. :mod:`microtransit.audit.run_dir` audits a run directory.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import pandas as pd

from microtransit._types import FloatArray
from microtransit.audit._context import AuditContext
from microtransit.audit.bookings import check_bookings
from microtransit.audit.breaks import check_breaks
from microtransit.audit.cancellations import check_cancellations
from microtransit.audit.idle import check_claimed_schedule, check_idle
from microtransit.audit.legs import check_legs
from microtransit.audit.no_shows import check_no_shows
from microtransit.audit.places import check_places
from microtransit.audit.promises import check_promises
from microtransit.audit.responses import check_responses
from microtransit.audit.shifts import check_shifts
from microtransit.audit.stops import check_stops_and_loads
from microtransit.audit.trips import check_demand, check_rides, check_trips
from microtransit.config import Scenario
from microtransit.demand.model import Demand
from microtransit.demand.response import scenario_response_times
from microtransit.errors import AuditError
from microtransit.zone.model import Zone

__all__ = ["RULES", "AuditContext", "Rule", "assert_valid_run", "audit_message", "audit_run"]

#: A rule: every violation it finds in the run under audit (``[]`` when sound).
Rule = Callable[[AuditContext], list[str]]

#: The rules :func:`audit_run` applies, in this order (their messages come in this order).
RULES: tuple[Rule, ...] = (
    check_demand,  # 1. every request once, as asked
    check_trips,  # 1. picked up, dropped off, assigned at an epoch boundary
    check_rides,  # 2. ride limits
    check_legs,  # 5, 6. legs on fastest paths; human drivers never cut
    check_stops_and_loads,  # 3, 4. stops, loads, dwell
    check_responses,  # 7. response delays
    check_claimed_schedule,  # 8. SFL IV idle stops
    check_idle,  # 9. idle vehicles only at idle stops
    check_places,  # 10. places per kind
    check_shifts,  # 10. no service outside a shift
    check_breaks,  # 10. breaks as configured
    check_promises,  # 10. promises as configured, and kept
    check_bookings,  # 11. nothing before a request is booked
    check_cancellations,  # 12. nobody picked up after cancelling
    check_no_shows,  # 13. no-shows never ride, and were waited for
)


def audit_run(
    zone: Zone,
    trips: pd.DataFrame,
    legs: pd.DataFrame,
    *,
    scenario: Scenario,
    demand: Demand,
    responses: pd.DataFrame | None = None,
    response_times: FloatArray | None = None,
    idle_schedule: Sequence[tuple[float, Sequence[int]]] | None = None,
) -> list[str]:
    """Return every violation found (empty when the run is sound).

    Parameters
    ----------
    zone, scenario
        What was simulated: the raw graph or matrices, SFL, dwell, capacity, epoch, park rule.
    demand
        The day's requests: each must be in ``trips`` once, as asked, and served.
    trips, legs
        The run's tables (docs/simulation.md "Outputs and the audit").
    responses
        The drawn response delays: columns ``vehicle_id, t, delay_s`` (none = empty).
    response_times
        The set ``D`` of SFL I; ``None`` takes the scenario's (shipped default or its file).
    idle_schedule
        The engine's claimed ``(t, idle stops)`` schedule, checked against the recomputed
        one when given (it is never trusted for the other rules).
    """
    if responses is None:
        responses = pd.DataFrame({"vehicle_id": pd.Series(dtype="int64"),
                                  "t": pd.Series(dtype="float64"),
                                  "delay_s": pd.Series(dtype="float64")})
    if scenario.response_delay and response_times is None:
        response_times = scenario_response_times(scenario)
    d_set = np.asarray(response_times if response_times is not None else [], dtype=np.float64)
    ctx = AuditContext(zone=zone, scenario=scenario, demand=demand, trips=trips, legs=legs,
                       responses=responses, response_times=d_set, idle_schedule=idle_schedule)
    problems: list[str] = []
    for rule in RULES:
        problems += rule(ctx)
    return problems


def assert_valid_run(
    zone: Zone,
    trips: pd.DataFrame,
    legs: pd.DataFrame,
    *,
    scenario: Scenario,
    demand: Demand,
    responses: pd.DataFrame | None = None,
    response_times: FloatArray | None = None,
    idle_schedule: Sequence[tuple[float, Sequence[int]]] | None = None,
) -> None:
    """Raise :class:`AuditError` listing the violations, if any (see :func:`audit_run`)."""
    problems = audit_run(zone, trips, legs, scenario=scenario, demand=demand,
                         responses=responses, response_times=response_times,
                         idle_schedule=idle_schedule)
    if problems:
        raise AuditError(audit_message(problems), violations=problems)


def audit_message(problems: Sequence[str], *, shown: int = 20) -> str:
    """The violations as one message: their count, then the first ``shown`` of them."""
    lines = "\n  ".join(problems[:shown])
    more = f"\n  ... and {len(problems) - shown} more" if len(problems) > shown else ""
    return f"run audit failed with {len(problems)} violation(s):\n  {lines}{more}"
