"""The GOFS ``wait_time`` answer: when a ride asked for now would be picked up.

:func:`quote_pickup` adds the ride to a copy of the running day and lets the copy go on,
epoch by epoch, until the ride is in a plan; the quote is the pickup time of that plan.
Nothing of the running day changes. The copy decides ``by``:

- ``"insertion"`` (the default): the cheapest-insertion dispatcher
  (:class:`~microtransit.dispatch.insertion.InsertionDispatcher`: the ride goes to the
  vehicle and the place in its plan that add least to the route cost, nothing already
  planned is reordered), cheap at any fleet size;
- ``"dispatcher"``: a copy of the day's own dispatcher (column generation for the paper),
  the same decision the day will make, at the cost of that decision.

When nothing else happens in between (no other request, no vehicle late), the day then
plans the ride for exactly the quoted pickup: always when the copy decides as the day
does (``"insertion"`` on an insertion day, ``"dispatcher"`` on any day whose decisions
end within their time limit: column generation stopped by its clock may stop elsewhere);
``"insertion"`` on a column-generation day gives the greedy rule's pickup, which the
optimizer may move (tests/gofs/test_wait_time.py measures how often).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from microtransit.dispatch.insertion import InsertionDispatcher
from microtransit.dispatch.routes import evaluate_route
from microtransit.dispatch.types import DayContext, Dispatcher
from microtransit.errors import InputError
from microtransit.sim.engine import MAX_OVERTIME_S, Engine

#: Epochs the copy is run for at most before the ride counts as not served now: it waits
#: for the epoch that reveals it (two under the paper's plan latency) and a few more in
#: which the insertion may still leave it pending (the service rule's penalty).
MAX_QUOTE_EPOCHS = 6
#: Who decides in the copy (:func:`quote_pickup`).
QUOTE_BY = ("insertion", "dispatcher")
QuoteBy = Literal["insertion", "dispatcher"]


@dataclass(frozen=True)
class Quote:
    """A planned pickup: ``t_pickup`` (seconds since midnight) by vehicle ``vehicle``, for
    the ride from stop ``pickup`` to stop ``dropoff`` asked for at ``t_request``."""

    t_request: float
    t_pickup: float
    vehicle: int
    pickup: int
    dropoff: int

    @property
    def wait_s(self) -> float:
        """Seconds from the request to the planned pickup."""
        return self.t_pickup - self.t_request


def nearest_other_stop(engine: Engine, stop: int) -> int:
    """The stop reached soonest from ``stop`` (ties: the lower index): the drop-off of a
    quote that names none, the shortest ride from there."""
    row = np.array(engine.times[stop], dtype=np.float64)
    row[stop] = np.inf
    return int(np.argmin(row))


def quote_pickup(engine: Engine, *, pickup: int, t_request: float, dropoff: int | None = None,
                 passengers: int = 1, by: QuoteBy = "insertion") -> Quote | None:
    """The pickup a ride from ``pickup`` (to ``dropoff``, else the nearest other stop)
    asked for at ``t_request`` would be planned for now, decided ``by`` the cheapest
    insertion or the day's own dispatcher (the module's docstring).

    ``t_request`` is the service's clock: not before the last simulated epoch
    (:meth:`Engine.add_request`'s rule). Returns None when the ride is left unplanned for
    :data:`MAX_QUOTE_EPOCHS` epochs (no vehicle can take it, or the service rule's
    penalty says it is not worth taking) or the day would end first. Raises
    :class:`~microtransit.errors.InputError` for a stop, passenger count or time the
    engine would refuse. The engine is not changed.
    """
    return quote_on(dry_copy(engine, by=by), pickup=pickup, t_request=t_request,
                    dropoff=dropoff, passengers=passengers)


def quote_on(dry: Engine, *, pickup: int, t_request: float, dropoff: int | None = None,
             passengers: int = 1) -> Quote | None:
    """:func:`quote_pickup` on a copy made already by :func:`dry_copy`, which it uses up.
    The copy shares nothing that changes with the running day, so a service makes it
    under its lock and quotes on it outside (docs/service.md "Wait time")."""
    drop = nearest_other_stop(dry, pickup) if dropoff is None else dropoff
    n = dry.add_request(pickup=pickup, dropoff=drop, passengers=passengers,
                        t_request=float(t_request))
    t_limit = dry.service_end_s + MAX_OVERTIME_S
    for _ in range(MAX_QUOTE_EPOCHS):
        if dry.t_epoch > t_limit:
            return None
        dry.step()
        found = _planned_pickup(dry, n)
        if found is not None:
            vid, t_pick = found
            return Quote(float(t_request), t_pick, vid, pickup, drop)
    return None


def promised_quote(engine: Engine, n: int) -> tuple[float, float] | None:
    """With ``dispatch.quote = "at-request"``: ``(quoted pickup, promised latest pickup)``
    that the day gives request ``n`` (added, not yet decided) at its first decision when
    nothing else is booked before it, from a copy of the running day (as
    :func:`quote_pickup`); None when that decision rejects it. The engine is not changed."""
    dry = dry_copy(engine)
    t_limit = dry.service_end_s + MAX_OVERTIME_S
    for _ in range(MAX_QUOTE_EPOCHS):
        if dry.t_epoch > t_limit:
            return None
        dry.step()
        quoted = dry.log.quoted
        if quoted is None or dry.log.status[n] == "rejected":
            return None
        if np.isfinite(quoted[n]):
            by = dry.requests.pickup_by
            return float(quoted[n]), float(by[n]) if by is not None else math.inf
    return None


def dry_copy(engine: Engine, *, by: QuoteBy = "insertion") -> Engine:
    """An independent copy of the running day that shares what never changes (the zone,
    its legs, the travel times, the scenario) and decides ``by`` cheapest insertion or by
    a copy of the day's own dispatcher (a service wraps it in one that journals each
    decision: the copy takes the one inside, and records nothing)."""
    if by == "insertion":
        decider: Dispatcher = InsertionDispatcher(engine.params)
    elif by == "dispatcher":
        # a shallow copy shares only its settings: prepare() below gives it its own day
        # and empties its caches, which hold nothing a decision depends on
        decider = copy.copy(_own(engine.dispatcher))
    else:
        raise InputError(f"unknown quote rule {by!r}: {' or '.join(QUOTE_BY)}",
                         field="by")
    memo: dict[int, Any] = {
        id(engine.zone): engine.zone,
        id(engine.times): engine.times,
        id(engine.scenario): engine.scenario,
        id(engine.params): engine.params,
        id(engine.requests): engine.requests,  # immutable; add_request replaces it
        id(engine.response_times): engine.response_times,
        id(engine.dispatcher): decider,
        # the copy rebalances as the day does, but records nothing (a service wraps its
        # rebalancer in one that journals each decision: the copy takes the one inside)
        id(engine.rebalancer): copy.deepcopy(_own(engine.rebalancer)),
        id(engine.progress): None,
        # the copy's legs are not wanted, only their distances (the tie-breaking metres)
        id(engine.log.legs): [],
        id(engine.log.epochs): [],
    }
    for v in engine.vehicles:
        if v.drive is not None:
            memo[id(v.drive.leg)] = v.drive.leg
    dry = copy.deepcopy(engine, memo)
    if dry.acknowledge:
        # nobody acknowledges in the copy: its drivers respond as the driver model does
        dry.acknowledge = False
        for v in dry.vehicles:
            if v.awaiting is not None:
                v.respond_at = max(v.awaiting[0] + v.awaiting[1], dry.t_epoch)
                v.awaiting = None
    if dry._wall0 is not None:  # started: the insertion dispatcher still needs the day
        dry._merge_added()
        decider.prepare(DayContext(dry.requests, dry.times, dry.params))
    return dry


def _own(decider: Any) -> Any:
    """The dispatcher or rebalancer inside a service's wrappers (the one that journals
    each decision, the one that decides in a child process): each keeps it as ``inner``."""
    while hasattr(decider, "inner"):
        decider = decider.inner
    return decider


def _planned_pickup(dry: Engine, n: int) -> tuple[int, float] | None:
    """``(vehicle, pickup time)`` of request ``n`` in the copy's plans, or None."""
    if not np.isnan(dry.log.t_pickup[n]):  # picked up within the epoch (no latency)
        return int(dry.log.vehicle[n]), float(dry.log.t_pickup[n])
    t_now = dry.t_epoch  # every vehicle has been carried out up to here
    for v in dry.vehicles:
        if not any(x.request == n and x.pickup for x in v.plan):
            continue
        state, _ = dry._planning_state(v, t_now)
        onboard = dict(state.onboard)
        if n in onboard:  # a committed visit: the stop the driver is heading to now
            return v.vid, float(onboard[n])
        ev = evaluate_route(state, state.plan, dry.requests, dry.times, dry.params)
        for visit, t in zip(state.plan, ev.times, strict=True):
            if visit.request == n and visit.pickup:
                return v.vid, max(float(t), float(dry.requests.t_request[n]))
    return None

