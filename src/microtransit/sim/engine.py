"""The epoch-based simulation of one service day (docs/design.md §1, §4-§8).

Every epoch ``tau`` (length ``l``) the engine

1. moves every vehicle along its plan to ``t_{tau+1}`` (what it does during the epoch,
   while the dispatcher thinks, does not depend on the decision being made);
2. shows the dispatcher (prepared once for the day with its requests and travel times)
   every request that arrived before ``t_tau`` and is not yet assigned, with each vehicle
   as it will be at ``t_{tau+1}``;
3. applies the new plans at ``t_{tau+1}``: human drivers keep the stop they are
   driving to and, when idle, respond after a sampled delay (SFL I); SAVs may be
   re-routed from their position on the road (SFL III, IV);
4. rebalances idle vehicles to idle stops (MPC, docs/design.md §7).

The day runs on past the end of service until every request has been dropped off and
every vehicle is parked at an idle stop.
"""

from __future__ import annotations

import bisect
import logging
import math
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from microtransit._types import FloatArray, IntArray
from microtransit.config import DispatchParams, Scenario
from microtransit.control import IdleVehicle, Rebalancer, shift_idle_stops
from microtransit.control.idle_stops import shift_windows
from microtransit.control.registry import make_rebalancer
from microtransit.demand.model import Demand
from microtransit.dispatch.insertion import InsertionDispatcher
from microtransit.dispatch.places import OVER, pax_code, start_offset
from microtransit.dispatch.routes import evaluate_route
from microtransit.dispatch.types import (
    DayContext,
    Dispatcher,
    DispatchResult,
    DispatchStats,
    RequestTable,
    VehicleState,
    Visit,
)
from microtransit.errors import InputError, MicrotransitError
from microtransit.fleet import VehicleSpec, check_places, vehicle_specs
from microtransit.sim.feasibility import (
    check_capacity,
    check_serving_pays,
    never_worth_serving,
    price_setting,
    price_text,
)
from microtransit.sim.log import EventLog
from microtransit.sim.roster import Roster
from microtransit.sim.vehicle import Drive, Vehicle
from microtransit.zone.model import Zone

logger = logging.getLogger("microtransit")

#: The day must be over this long after the end of service, or the run fails loudly.
MAX_OVERTIME_S = 12 * 3600.0
#: What leaving a committed relocation target costs in the relocation model
#: (RebalanceParams.commit_s): more than any real travel time.
COMMIT_PENALTY_S = 1e6
#: The start of ``epochs.fallback_reason`` when the dispatcher's plans left a quoted
#: request unserved and the quote's own plans were kept instead (``dispatch.quote``).
QUOTE_KEPT = "quote kept"


@dataclass
class DayLog:
    """Everything a simulated day produced, before it is turned into tables."""

    log: EventLog
    requests: RequestTable
    idle_schedule: list[tuple[float, tuple[int, ...]]]
    wall_s: float
    responses: list[tuple[int, float, float]] = field(default_factory=list)
    # one record per vehicle (type, places, shifts and breaks), with fleet groups only
    vehicles: list[dict[str, object]] = field(default_factory=list)


def request_table(zone: Zone, demand: Demand, scenario: Scenario) -> RequestTable:
    """The day's requests as arrays, with direct times and ride-time limits."""
    p = np.asarray(demand.pickup, dtype=np.int64)
    d = np.asarray(demand.dropoff, dtype=np.int64)
    direct = zone.time_s[p, d]
    params = scenario.dispatch
    # a generated day's groups (request files: checked row by row when read)
    if scenario.fleet_groups:
        check_places(demand.passengers.tolist(), demand.wheelchair.tolist(),
                     vehicle_specs(scenario.fleet_groups, fleet=scenario.fleet,
                                   seats=params.capacity), demand.request_id, field="fleet")
    else:
        check_capacity(demand, params)
        if demand.wheelchair.any():
            n = int(np.flatnonzero(demand.wheelchair)[0])
            raise InputError(f"request {demand.request_id[n]} needs a wheelchair place, but "
                             f"fleet = {scenario.fleet} shuttles have none: give [[fleet]] "
                             "groups with wheelchair_places", field="wheelchair")
    max_ride = np.maximum(params.ride_factor * direct, direct + params.ride_slack_s)
    # a ride lasts at least the boarding dwell plus the direct trip: a request whose limit
    # is shorter can never be served (a short trip when ride_slack_s < dwell_s)
    never = np.flatnonzero(direct + params.dwell_s > max_ride + 1e-9)
    if len(never):
        n = int(never[0])
        raise InputError(
            f"request {demand.request_id[n]} can never be served: its ride limit "
            f"{max_ride[n]:.1f} s is below its direct time {direct[n]:.1f} s plus the "
            f"{params.dwell_s:g} s dwell ({len(never)} such request(s); raise "
            "dispatch.ride_slack_s to at least dwell_s)", field="dispatch.ride_slack_s")
    t_request = np.asarray(demand.t_request, dtype=np.float64)
    return RequestTable(
        pickup=p,
        dropoff=d,
        passengers=np.asarray(demand.passengers, dtype=np.int64),
        t_request=t_request,
        direct_s=direct,
        max_ride_s=max_ride,
        wheelchair=demand.wheelchair.copy() if demand.wheelchair.any() else None,
        pickup_by=promised_pickups(t_request, demand.t_booked, params),
    )


def quoting(params: DispatchParams) -> bool:
    """Whether requests are quoted when the dispatcher first sees them (``quote``)."""
    return params.quote == "at-request"


def _joined_promises(old: RequestTable, t_add: FloatArray, params: DispatchParams,
                     t_booked: FloatArray | None = None) -> FloatArray | None:
    """The promises of ``old``'s requests followed by those of requests at ``t_add``,
    booked at ``t_booked`` (NaN or None: immediate ones); None when neither has any."""
    booked = np.full(len(t_add), np.nan) if t_booked is None else t_booked
    added = promised_pickups(t_add, booked, params)
    if old.pickup_by is None and added is None:
        return None if not quoting(params) else np.full(len(old) + len(t_add), np.inf)
    before = old.pickup_by if old.pickup_by is not None else np.full(len(old), np.inf)
    after = added if added is not None else np.full(len(t_add), np.inf)
    return np.concatenate([before, after])


def promised_pickups(t_request: FloatArray, t_booked: FloatArray, params: DispatchParams,
                     ) -> FloatArray | None:
    """Each request's promised latest pickup (+inf: none): ``t_request + max_wait_s``, or
    for a prebooked request (``t_booked < t_request``) ``t_request +
    prebook_window_s`` when that is set; None without any promise (the paper). With
    ``quote = "at-request"`` these are the caps of the promises the quotes will give
    (an array, +inf where none)."""
    wait, window = params.max_wait_s, params.prebook_window_s
    prebooked = np.isfinite(t_booked) & (t_booked < t_request)
    if wait <= 0 and not (window > 0 and prebooked.any()):
        return np.full(len(t_request), np.inf) if quoting(params) else None
    by = t_request + wait if wait > 0 else np.full(len(t_request), np.inf)
    if window > 0:
        by = np.where(prebooked, t_request + window, by)
    return np.asarray(by, dtype=np.float64)


@dataclass(frozen=True)
class Decision:
    """A decision an epoch waits for (:meth:`Engine.epoch_parts`): ``kind`` (``dispatch``
    or ``rebalance``) at epoch start ``t_epoch``, made by :meth:`make` from a snapshot of
    the engine's state (the dispatcher's or the rebalancer's call)."""

    kind: str
    t_epoch: float
    call: Callable[[], Any]

    def make(self) -> Any:
        """Make the decision: a :class:`DispatchResult`, or the rebalancing targets."""
        return self.call()


class Engine:
    """One simulated day; build it, then call :meth:`run`, or drive it epoch by epoch
    with :meth:`step` / :meth:`advance_to`, adding requests as they come
    (:meth:`add_request`) and reading :meth:`day_log` (the service does)."""

    def __init__(
        self,
        zone: Zone,
        demand: Demand,
        scenario: Scenario,
        *,
        dispatcher: Dispatcher,
        rebalancer: Rebalancer | None = None,
        response_times: FloatArray | None = None,
        progress: Callable[[float], None] | None = None,
        acknowledge: bool = False,
    ) -> None:
        self.zone = zone
        # human drivers act on work given while unoccupied when they acknowledge it
        # (acknowledge), not after a sampled delay: the service's --acknowledge required
        self.acknowledge = acknowledge
        # with acknowledgements, each response is recorded when it comes, in the order the
        # work was given (that of run's draws): (time given, how many were given before)
        self._given = 0
        self._response_keys: list[tuple[float, int]] = []
        # without plan latency an epoch decides at its start and then moves every vehicle
        # to its end; with defer_moves that move waits for complete_moves() or the next
        # epoch (the service's --lookahead none: vehicle reports come in first)
        self.defer_moves = False
        self.scenario = scenario
        self.params = scenario.dispatch
        self.dispatcher = dispatcher
        self.rebalancer = rebalancer or make_rebalancer(scenario)
        self.progress = progress
        self.requests = request_table(zone, demand, scenario)
        self.times = zone.time_s
        self.n = len(self.requests)
        # when each request becomes known (t_booked for a prebooked one), when its rider
        # cancels (+inf: never), and whether the rider is not there (docs/operating-rules.md)
        self.t_known = np.asarray(demand.t_known, dtype=np.float64)
        self.t_cancel = np.where(np.isfinite(demand.t_cancel), demand.t_cancel, np.inf)
        self.no_show = np.asarray(demand.no_show, dtype=bool)
        self.cancel_order = [int(i) for i in np.argsort(self.t_cancel, kind="stable")
                             if np.isfinite(self.t_cancel[i])]
        self.next_cancel = 0
        order = np.lexsort((np.arange(self.n), self.t_known))
        self.arrival_order = [int(i) for i in order]
        self.next_arrival = 0
        self.unassigned: list[int] = []
        self.dropped = 0
        # requests closed without a ride (rejected), which the day need not wait for
        self.closed = 0
        self.log = EventLog(zone, self.n)
        self.log.set_rules(demand.t_booked, demand.t_cancel, self.no_show)
        # quote = "at-request": each request's offer comes from the insertion dispatcher
        # (its own evaluator), at the first decision that sees the request
        self.quoter = InsertionDispatcher(self.params) if quoting(self.params) else None
        self._quoter_table: RequestTable | None = None
        if self.quoter is not None:
            self.log.quoted = np.full(self.n, np.nan)
        self.idle_stops: IntArray = np.asarray(zone.idle_stops, dtype=np.int64)
        self.idle_schedule: list[tuple[float, tuple[int, ...]]] = []
        self.service_start_s, self.service_end_s = scenario.service_window
        # requests never worth serving at these prices; all of them: refused before the day
        self.never_worth = check_serving_pays(
            self.requests, self.params, service_start_s=self.service_start_s,
            t_limit_s=self.service_end_s + MAX_OVERTIME_S, latency=scenario.engine.latency)
        self.shifts = shift_windows(self.service_start_s, self.service_end_s)
        self.shift_applied = -1
        seeds = np.random.SeedSequence(scenario.seed).spawn(2)
        self.delay_rng = np.random.default_rng(seeds[1])
        if scenario.response_delay:
            if response_times is None or len(response_times) == 0:
                raise MicrotransitError("SFL I needs a set of driver response times")
            self.response_times = np.asarray(response_times, dtype=np.float64)
        else:
            self.response_times = np.zeros(0)
        start = self.service_start_s
        # Vehicles start round-robin over the idle stops in force at the start of service
        # (for SFL IV, those of the first shift), or over all stops (start_stops).
        self._apply_idle_stops(start)
        starts = start_stops(scenario.engine.fleet_start, scenario.fleet, self.idle_stops,
                             self.times)
        # each vehicle's type, places and shifts (fleet groups; else paper shuttles)
        self.specs: list[VehicleSpec] = vehicle_specs(
            scenario.fleet_groups, fleet=scenario.fleet, seats=self.params.capacity,
            stop_index=zone.stop_index, zone_name=zone.name)
        self.grouped = bool(scenario.fleet_groups)
        self.roster = Roster(self.specs, self.params.epoch_s)
        starts = [sp.start_stop if sp.start_stop >= 0 else s
                  for sp, s in zip(self.specs, starts, strict=True)]
        self.vehicles = [Vehicle(vid=v, stop=s, free_at=start, target=s)
                         for v, s in enumerate(starts)]
        self.reroute = scenario.reroute
        self.park_anywhere = scenario.rebalance.park == "anywhere"
        self.reassign = scenario.engine.reassigns(scenario.sfl)
        self.latency = scenario.engine.latency != "none"
        self._pickup_idle_key: tuple[int, ...] = ()
        self._pickup_idle_cache: IntArray = np.zeros(0, dtype=np.int64)
        # the current idle stops' positions and every stop's times to them (_idle_view)
        self._idle_view_key = b""
        self._idle_pos: dict[int, int] = {}
        self._times_to_idle: FloatArray = np.zeros((0, 0))
        self.dwell = self.params.dwell_s
        self.no_show_wait = self.params.no_show_wait_s
        self.meters = np.zeros(scenario.fleet)  # driven so far, per vehicle (tie-breaking)
        self.epoch = 0  # the next epoch to simulate
        self._wall0: float | None = None  # when the day started (perf_counter)
        # added, not yet in the table: (pickup, dropoff, passengers, t_request, t_cancel,
        # t_booked: NaN for an immediate request)
        self._added: list[tuple[int, int, int, float, float, float]] = []
        # the dispatcher was prepared with an older request table: requests were merged
        # since (by an epoch, or by day_log between epochs, as the service's GET /v1/log)
        self._context_stale = False

    # ----- the day ----------------------------------------------------------------------
    def run(self) -> DayLog:
        """Simulate the day epoch by epoch (docs/simulation.md "One epoch") until every
        request is dropped off and every vehicle parked; returns the day's log.

        Raises :class:`~microtransit.errors.MicrotransitError` if that has not happened
        :data:`MAX_OVERTIME_S` seconds after the end of service.
        """
        while True:
            self.step()
            if self._finished():
                break
        return self.day_log()

    def start(self) -> None:
        """Prepare the dispatcher for the day; :meth:`step` calls it before the first epoch."""
        if self._wall0 is not None:
            return
        self._wall0 = time.perf_counter()
        # what is fixed for the day is given once; each epoch then passes only its own state
        self._merge_added()
        self.dispatcher.prepare(DayContext(self.requests, self.times, self.params))
        self._context_stale = False

    @property
    def t_epoch(self) -> float:
        """The start of the next epoch :meth:`step` simulates, seconds since midnight."""
        return self.service_start_s + self.epoch * self.params.epoch_s

    def step(self) -> float:
        """Simulate the next epoch (docs/simulation.md "One epoch"); returns its start.

        Requests given to :meth:`add_request` since the last epoch join the day first.
        Raises :class:`~microtransit.errors.MicrotransitError` when the epoch starts more
        than :data:`MAX_OVERTIME_S` after the end of service.
        """
        parts = self.epoch_parts()
        try:
            decision = next(parts)
            while True:
                decision = parts.send(decision.make())
        except StopIteration as done:
            return float(done.value)

    def epoch_parts(self) -> Generator[Decision, Any, float]:
        """:meth:`step` in parts: the epoch up to each decision, which it yields as a
        :class:`Decision` and takes back made (``send(decision.make())``), then on;
        returns the epoch start.

        A decision's :meth:`~Decision.make` reads nothing of the engine that changes:
        its caller may make it while others read the engine (the service decides outside
        its lock, docs/service.md "How it decides"), as long as nothing is given to the
        engine meanwhile.
        """
        self.start()
        self._merge_added()
        if self._context_stale:
            self.dispatcher.prepare(DayContext(self.requests, self.times, self.params))
            self._context_stale = False
        epoch_s = self.params.epoch_s
        t_limit = self.service_end_s + MAX_OVERTIME_S
        epoch = self.epoch
        t_tau = self.t_epoch
        t_next = t_tau + epoch_s
        if t_tau > t_limit:
            raise MicrotransitError(
                f"day did not finish by {t_limit / 3600:.1f} h: {self.n - self.dropped} "
                f"requests not dropped off; {self._why_unfinished()}")
        self._apply_idle_stops(t_tau)
        # the decision time: the next epoch start under the paper's latency (the
        # vehicles move on while the dispatcher thinks), else the epoch start
        t_dec = t_next if self.latency else t_tau
        for v in self.vehicles:
            self._advance(v, t_dec)
        if self.roster.timed:
            self._update_duty(t_dec)
        self._cancel(t_tau, t_dec)
        self._reveal(t_tau)
        stats = yield from self._dispatch(t_tau, t_dec)
        moving, relocations = yield from self._rebalance(t_tau, t_dec)
        if not self.latency and not self.defer_moves:
            for v in self.vehicles:
                self._advance(v, t_next)
        self.log.epoch(epoch, t_tau, len(self.unassigned), stats, idle_moving=moving,
                       relocations=relocations, reassigned=stats.reassigned)
        if self.progress is not None:
            self.progress(t_tau)
        self.epoch += 1
        return t_tau

    def advance_to(self, t: float) -> int:
        """Simulate every epoch that starts before ``t``; returns how many ran.

        A request with ``t_request >= t`` may still be added afterwards: every epoch that
        could have shown it to the dispatcher is still ahead.
        """
        ran = 0
        while self.t_epoch < t:
            self.step()
            ran += 1
        return ran

    def complete_moves(self) -> None:
        """Move every vehicle to the start of the next epoch (what each epoch does last
        without plan latency, unless :attr:`defer_moves`); the next epoch does it too."""
        for v in self.vehicles:
            self._advance(v, self.t_epoch)

    @property
    def finished(self) -> bool:
        """Every request known so far dropped off and every vehicle parked (the end of
        :meth:`run`)."""
        return not self._added and self._finished()

    def add_request(self, *, pickup: int, dropoff: int, passengers: int,
                    t_request: float, t_booked: float | None = None) -> int:
        """Add a request to the running day (zone stop indices); returns its index.

        It is shown to the dispatcher at the first epoch start after it is known (at it,
        without plan latency): ``t_request``, or ``t_booked`` for a ride booked ahead (a
        prebooked ride, docs/operating-rules.md, picked up no earlier than
        ``t_request``), exactly as if it had been in the day from the start, so it must not
        be due at an epoch already simulated. Raises
        :class:`~microtransit.errors.InputError` naming the field that is wrong (see
        :meth:`check_request`), and then nothing is added.
        """
        self.check_request(pickup=pickup, dropoff=dropoff, passengers=passengers,
                           t_request=t_request, t_booked=t_booked)
        self._added.append((pickup, dropoff, passengers, float(t_request), math.inf,
                            math.nan if t_booked is None else float(t_booked)))
        return self.n + len(self._added) - 1

    def check_request(self, *, pickup: int, dropoff: int, passengers: int,
                      t_request: float, t_booked: float | None = None) -> None:
        """The checks of :meth:`add_request`, changing nothing: InputError naming the field."""
        n_stops = self.times.shape[0]
        for name, stop in (("pickup", pickup), ("dropoff", dropoff)):
            if not 0 <= stop < n_stops:
                raise InputError(f"{name} stop index {stop} is not a stop of the zone",
                                 field=name)
        if pickup == dropoff:
            raise InputError("pickup and dropoff are the same stop", field="dropoff")
        if not 1 <= passengers <= self.params.capacity:
            raise InputError(f"passengers = {passengers}: must be 1 to "
                             f"{self.params.capacity} (dispatch.capacity)", field="passengers")
        if not np.isfinite(t_request):
            raise InputError("t_request must be a finite number of seconds",
                             field="t_request")
        known, name = t_request, "t_request"
        if t_booked is not None:
            if not np.isfinite(t_booked) or t_booked > t_request:
                raise InputError(f"t_booked {t_booked:g} s must be a finite time at most "
                                 f"t_request ({t_request:g} s)", field="t_booked")
            known, name = t_booked, "t_booked"
        last = self.t_epoch - self.params.epoch_s  # the start of the last simulated epoch
        if self.epoch and (known < last or (known == last and not self.latency)):
            raise InputError(f"{name} {known:g} s is before the current epoch "
                             f"({last:g} s): it would already have been dispatched",
                             field=name)
        direct = float(self.times[pickup, dropoff])
        p = self.params
        if direct + p.dwell_s > max(p.ride_factor * direct, direct + p.ride_slack_s) + 1e-9:
            raise InputError("the trip can never be served: its ride limit is below its "
                             "direct time plus the dwell (dispatch.ride_slack_s)",
                             field="dropoff")

    def cancel_request(self, n: int, t_cancel: float) -> None:
        """Request ``n``'s rider cancels at ``t_cancel`` (seconds since midnight), learned
        while the day runs; from then on the day goes on exactly as if ``t_cancel`` had been
        in the request file (docs/operating-rules.md "Cancellations and no-shows").

        That holds only while no simulated epoch could have acted on it: ``t_cancel`` must
        be after the last simulated epoch start (for a request already shown to the
        dispatcher; else not before the request), and the vehicle model must not have picked
        the rider up at or after ``t_cancel`` already (it carries plans out up to the next
        epoch start). A rider picked up before ``t_cancel`` rides on: the cancellation came
        too late, as in a simulated day. Raises
        :class:`~microtransit.errors.InputError` (field ``t_cancel``) otherwise, changing
        nothing; a request that already has a cancellation keeps it.
        """
        added = n - self.n
        if not 0 <= n < self.n + len(self._added):
            raise InputError(f"no request {n}", field="request")
        if not np.isfinite(t_cancel):
            raise InputError("t_cancel must be a finite number of seconds", field="t_cancel")
        if added >= 0:
            p, d, pax, t_req, old, t_booked = self._added[added]
            known = t_req if math.isnan(t_booked) else t_booked
            if t_cancel < known:
                raise InputError(f"t_cancel {t_cancel:g} s is before the request was known "
                                 f"({known:g} s)", field="t_cancel")
            if math.isinf(old):
                self._added[added] = (p, d, pax, t_req, float(t_cancel), t_booked)
            return
        if self.log.status[n]:
            raise InputError(f"request {n} is closed already ({self.log.status[n]})",
                             field="request")
        t_known = float(self.t_known[n])
        if t_cancel < t_known:
            raise InputError(f"t_cancel {t_cancel:g} s is before the request was known "
                             f"({t_known:g} s)", field="t_cancel")
        last = self.t_epoch - self.params.epoch_s  # the start of the last simulated epoch
        shown = self.epoch and (t_known < last or (t_known == last and not self.latency))
        if shown and t_cancel <= last:
            raise InputError(f"t_cancel {t_cancel:g} s is not after the current epoch "
                             f"({last:g} s): it would already have been acted on",
                             field="t_cancel")
        t_pick = float(self.log.t_pickup[n])
        if t_pick >= t_cancel:
            raise InputError(f"request {n} was picked up at {t_pick:g} s, at or after "
                             f"t_cancel {t_cancel:g} s (the vehicle model runs up to the next "
                             "epoch start)", field="t_cancel")
        if math.isfinite(self.t_cancel[n]):
            return
        self.t_cancel[n] = float(t_cancel)
        self.log.t_cancel[n] = float(t_cancel)
        self._insert_cancel(n)

    def report_no_show(self, n: int) -> None:
        """Request ``n``'s rider is not there, as its vehicle reports it (the service's
        ``no_show`` event, docs/service.md): the vehicle model plays the pickup as the
        request file's ``no_show`` (docs/operating-rules.md "Cancellations and
        no-shows"). Only before the vehicle model has made that pickup (it carries plans
        out up to the next epoch start): :class:`~microtransit.errors.InputError` (field
        ``request``) otherwise, changing nothing."""
        if not 0 <= n < self.n:
            raise InputError(f"request {n} is not on a plan", field="request")
        if self.log.status[n] or not np.isnan(self.log.t_pickup[n]):
            done = self.log.status[n] or f"picked up at {self.log.t_pickup[n]:g} s"
            raise InputError(f"too late: the vehicle model has played request {n}'s pickup "
                             f"already ({done})", field="request")
        self.no_show[n] = True
        self.log.no_show[n] = True

    def _insert_cancel(self, n: int) -> None:
        """Put ``n`` among the cancellations still ahead, in ``(t_cancel, index)`` order
        (the order of ``__init__``)."""
        tc = self.t_cancel
        tail = self.cancel_order[self.next_cancel:]
        keys = [(float(tc[i]), i) for i in tail]
        tail.insert(bisect.bisect(keys, (float(tc[n]), n)), n)
        self.cancel_order[self.next_cancel:] = tail

    def _merge_added(self) -> bool:
        """Extend the request table, the log and the arrival order with the added
        requests; returns whether there were any."""
        if not self._added:
            return False
        add = np.asarray([a[:3] for a in self._added], dtype=np.int64).reshape(-1, 3)
        t_add = np.asarray([a[3] for a in self._added], dtype=np.float64)
        booked_add = np.asarray([a[5] for a in self._added], dtype=np.float64)
        pickup, dropoff, pax = add[:, 0], add[:, 1], add[:, 2]
        direct = self.times[pickup, dropoff]
        p = self.params
        old = self.requests
        new = RequestTable(
            pickup=np.concatenate([old.pickup, pickup]),
            dropoff=np.concatenate([old.dropoff, dropoff]),
            passengers=np.concatenate([old.passengers, pax]),
            t_request=np.concatenate([old.t_request, t_add]),
            direct_s=np.concatenate([old.direct_s, direct]),
            max_ride_s=np.concatenate([old.max_ride_s, np.maximum(
                p.ride_factor * direct, direct + p.ride_slack_s)]),
            # requests added while the day runs need no wheelchair place
            wheelchair=None if old.wheelchair is None else np.concatenate(
                [old.wheelchair, np.zeros(len(pickup), dtype=bool)]),
            pickup_by=_joined_promises(old, t_add, p, booked_add),
        )
        first = self.n
        # an added request is known from its request time, or its booking time when it
        # was booked ahead (docs/operating-rules.md "Prebooked rides")
        self.t_known = np.concatenate([self.t_known, np.where(np.isfinite(booked_add),
                                                              booked_add, t_add)])
        t_cancel_add = np.asarray([a[4] for a in self._added], dtype=np.float64)
        self.t_cancel = np.concatenate([self.t_cancel, t_cancel_add])
        self.no_show = np.concatenate([self.no_show, np.zeros(len(t_add), dtype=bool)])
        self.requests = new
        self.n = len(new)
        self.log.grow(self.n)
        self.log.t_booked[first:] = booked_add
        for i in np.flatnonzero(np.isfinite(t_cancel_add)).tolist():
            self.log.t_cancel[first + i] = t_cancel_add[i]
            self._insert_cancel(first + i)
        added_table = RequestTable(pickup, dropoff, pax, t_add, direct,
                                   new.max_ride_s[first:])
        self.never_worth = np.concatenate([self.never_worth, never_worth_serving(
            added_table, p, service_start_s=self.service_start_s,
            t_limit_s=self.service_end_s + MAX_OVERTIME_S, latency=self.scenario.engine.latency)])
        # the arrival order of the requests not yet revealed, (t_known, index) as in __init__
        tail = self.arrival_order[self.next_arrival:] + list(range(first, self.n))
        tk = self.t_known
        tail.sort(key=lambda i: (tk[i], i))
        self.arrival_order[self.next_arrival:] = tail
        self._pickup_idle_key = ()  # p_n^idle is cached per request
        self._added = []
        self._context_stale = True
        return True

    def day_log(self) -> DayLog:
        """What the day has produced so far (all of it, after :meth:`run`)."""
        self._merge_added()
        wall = 0.0 if self._wall0 is None else time.perf_counter() - self._wall0
        return DayLog(self.log, self.requests, self.idle_schedule, wall, self.log.responses,
                      self._vehicle_records() if self.grouped else [])

    def _vehicle_records(self) -> list[dict[str, object]]:
        """Each vehicle's type, places, configured shifts and breaks, and what it did:
        ``service`` = ``[start, end of service, back at the end stop]`` per shift worked
        (the whole day, to its last arrival, without shifts), ``breaks`` = ``[start, end]``
        per break taken (the ``vehicles`` table, docs/operating-rules.md "Outputs")."""
        stop_id = self.zone.stop_id
        out: list[dict[str, object]] = []
        for sp, d in zip(self.specs, self.roster.duty, strict=True):
            worked = [list(w) for w in self.roster.worked(sp.vid)]
            if not sp.shifts:
                legs = [leg for leg in self.log.legs if leg[0] == sp.vid]
                last = max((float(leg[2]) for leg in legs), default=self.service_start_s)
                worked = [[self.service_start_s, self.service_end_s,
                           max(last, self.service_end_s)]]
            out.append({
                "vehicle_id": sp.vid, "type": sp.type, "group": sp.group + 1,
                "seats": sp.seats, "wheelchair_places": sp.wheelchair_places,
                "start_stop": stop_id[sp.start_stop] if sp.start_stop >= 0 else "",
                "end_stop": stop_id[sp.end_stop] if sp.end_stop >= 0 else "",
                "shifts": [list(s) for s in sp.shifts],
                "breaks_configured": [[b.length_s, b.earliest_s, b.latest_s]
                                      for b in sp.breaks],
                "service": worked,
                "breaks": [list(b) for b in d.breaks_taken],
                "hours_in_service": sum(w[2] - w[0] for w in worked) / 3600.0,
            })
        return out

    def _why_unfinished(self) -> str:
        """The likely setting behind a day that did not finish, for its error."""
        left = np.isnan(self.log.t_dropoff)
        priced_out = int((left & self.never_worth).sum())
        if priced_out:
            return (f"{priced_out} of them never cost less to serve than to leave unserved "
                    f"({price_text(self.params, self.scenario.engine.latency)}): change dispatch."
                    f"{price_setting(self.params)} or use dispatch.penalty_rule = \"service\"")
        idle = sum(v.is_idle and not v.plan and v.drive is None for v in self.vehicles)
        if self.unassigned and idle:
            return (f"{len(self.unassigned)} of them were left unassigned with {idle} shuttle(s) "
                    "idle: the dispatcher priced them out "
                    f"({price_text(self.params, self.scenario.engine.latency)}); check "
                    "those dispatch settings")
        slow = ("" if self.params.dwell_s <= DispatchParams().dwell_s else
                f", or stop visits too long (dispatch.dwell_s = {self.params.dwell_s:g} s)")
        return (f"fleet = {self.scenario.fleet} shuttle(s) too small for the day{slow}, or a "
                "dispatch error")

    # ----- shifts and breaks (sim/roster.py) -------------------------------------------
    def _nearest_idle_stop(self, v: Vehicle, t: float) -> int:
        """The idle stop ``v`` reaches first from ``t`` (ties: the first listed)."""
        if v.drive is None:
            row = self.times[v.stop]
        elif self.reroute:
            row = self.zone.times_from(v.drive.position(t))
        else:
            row = self.times[v.drive.leg.end_stop]
        idle = self.idle_stops
        return int(idle[int(np.argmin(np.asarray(row)[idle]))])

    def _end_stop(self, v: Vehicle, t: float) -> int:
        """Where ``v``'s shift ends: its end stop, else the idle stop it reaches first."""
        e = self.specs[v.vid].end_stop
        if e >= 0:
            return e
        if self.roster.duty[v.vid].state == "home" and v.target is not None:
            return v.target  # already chosen when it started home
        return self._nearest_idle_stop(v, t)

    def _time_home(self, v: Vehicle, t: float) -> float:
        """Seconds from ``t`` until ``v`` can be at its end stop (:meth:`_end_stop`)."""
        e = self._end_stop(v, t)
        if v.drive is None:
            return 0.0 if v.stop == e else float(self.times[v.stop, e])
        if self.reroute:
            return float(self.zone.times_from(v.drive.position(t))[e])
        end = v.drive.leg.end_stop
        return (v.drive.t_arrive - t) + (0.0 if end == e else float(self.times[end, e]))

    def _update_duty(self, t: float) -> None:
        """Shift starts and ends, breaks, and the drive back to the end stop, at ``t``."""
        idle_stops = set(self.idle_stops.tolist())
        for v in self.vehicles:
            if not self.specs[v.vid].shifts:
                continue
            idle = v.is_idle and not v.plan
            standing = v.drive is None
            action = self.roster.update(
                v.vid, t, idle=idle, standing=standing,
                at_idle_stop=standing and v.stop in idle_stops,
                time_home=self._time_home(v, t), since=v.free_at)
            if action in ("go-home", "go-break"):
                e = (self._end_stop(v, t) if action == "go-home"
                     else self._nearest_idle_stop(v, t))
                if v.target != e:
                    # as a relocation: a human driver responds after a sampled delay (SFL I)
                    self._retarget(v, e, t, t)

    def _reject_after_shifts(self, t: float, states: list[VehicleState]) -> None:
        """Reject the pending requests no vehicle can serve before its last shift ends
        (docs/operating-rules.md "Shifts and breaks"): every shift is over, or even a ride
        picked up at the decision time ``t`` would end (its direct time and two dwells)
        after the latest any route may end: one epoch before the last shift's end, or a
        later end limit a vehicle's current plan was widened to (``states``)."""
        if self.roster.retired():
            late = list(self.unassigned)
        else:
            # per vehicle, the latest its route may end; a request counts only the vehicles
            # whose places fit it (a wheelchair rider: those with a wheelchair place)
            ends = np.array([sp.shifts[-1][1] - self.params.epoch_s if sp.shifts
                             else math.inf for sp in self.specs], dtype=np.float64)
            for st in states:
                ends[st.vid] = max(ends[st.vid], st.end_by)
            # the latest end per kind of vehicle (its places): a few kinds, many vehicles
            by_kind: dict[int, float] = {}
            for sp, e in zip(self.specs, ends.tolist(), strict=True):
                off = start_offset(sp.seats, sp.wheelchair_places)
                by_kind[off] = max(by_kind.get(off, -math.inf), e)
            if len(by_kind) == 1 and not np.isfinite(ends.max()):
                return
            shortest = t + self.requests.direct_s + 2 * self.dwell
            wc, pax = self.requests.wheelchair, self.requests.passengers
            late = []
            for n in self.unassigned:
                code = pax_code(int(pax[n]), wc is not None and bool(wc[n]))
                last = max((e for off, e in by_kind.items() if not (off + code) & OVER),
                           default=-math.inf)
                if shortest[n] > last:
                    late.append(n)
        if not late:
            return
        for n in late:
            self._close(n, "rejected")
        gone = set(late)
        self.unassigned = [n for n in self.unassigned if n not in gone]

    def _with_end_limit(self, st: VehicleState) -> VehicleState:
        """The vehicle's end limit (a shift end, a break's latest start), widened to where
        its current plan ends, so keeping the plan stays feasible (as ride_allow)."""
        end_by, why = self.roster.end_limit(st.vid)
        if not why:
            return st
        # a break at the nearest idle stop, a shift's end at its end stop (else at an idle
        # stop); any fixed idle stop is a safe limit: the vehicle goes to the nearest one
        v = self.vehicles[st.vid]
        end_stop = (self._nearest_idle_stop(v, st.t_ready) if why == "break"
                    else self._end_stop(v, st.t_ready))
        st = replace(st, end_by=math.inf, end_stop=end_stop)
        if st.plan or st.onboard:
            ev = evaluate_route(st, st.plan, self.requests, self.times, self.params)
            stop = self.requests.stop_of(st.plan[-1]) if st.plan else st.origin_stop
            back = 0.0 if end_stop < 0 or stop == end_stop else float(
                self.times[stop, end_stop] if stop >= 0
                else np.asarray(st.origin_times)[end_stop])
            end_by = max(end_by, ev.end_s + back)
        return replace(st, end_by=end_by)

    def _finished(self) -> bool:
        if (self.next_arrival < self.n or self.unassigned
                or self.dropped + self.closed < self.n):
            return False
        idle = set(self.idle_stops.tolist())
        return all(
            # a vehicle with shifts: out of service (its shift over, back at its end stop)
            self.roster.done(v.vid) if self.specs[v.vid].shifts else (
                v.drive is None and v.is_idle and (self.park_anywhere or v.stop in idle)
                and v.target in (None, v.stop))
            for v in self.vehicles
        )

    def _reveal(self, t_tau: float) -> None:
        """Requests that arrived before ``t_tau`` become visible to the dispatcher
        (docs/simulation.md "One epoch"); without plan latency the decision is made at
        ``t_tau`` itself, so a request arriving exactly then is in it too (as in
        simulators that assign at arrival)."""
        tk = self.t_known
        order = self.arrival_order
        while self.next_arrival < self.n:
            n = order[self.next_arrival]
            t = tk[n]
            if t > t_tau or (t == t_tau and self.latency):
                break
            self.next_arrival += 1
            if self.t_cancel[n] <= t_tau:  # cancelled before anyone could act on it
                self._close(n, "cancelled")
                continue
            self.unassigned.append(n)

    # ----- cancellations and no-shows (docs/operating-rules.md) ---------------------------
    def _close(self, n: int, status: str) -> None:
        """Request ``n`` ends without a ride: rejected, cancelled or a no-show."""
        self.log.status[n] = status
        self.closed += 1

    def _cancel(self, t_tau: float, t_now: float) -> None:
        """Riders who cancelled by ``t_tau`` (known at this decision) and are not on board
        leave: out of the pending list and out of their vehicle's plan (effective at
        ``t_now``), so the place is free for this decision."""
        order, tc = self.cancel_order, self.t_cancel
        while self.next_cancel < len(order) and tc[order[self.next_cancel]] <= t_tau:
            n = order[self.next_cancel]
            self.next_cancel += 1
            if self.log.status[n] or not np.isnan(self.log.t_pickup[n]):
                continue  # already closed, or on board (then the cancellation is too late)
            if n in self.unassigned:
                self.unassigned.remove(n)
                self._close(n, "cancelled")
                continue
            vid = int(self.log.vehicle[n])
            if vid < 0:
                continue  # not yet revealed: _reveal closes it
            v = self.vehicles[vid]
            if Visit(n, True) in v.plan:
                self._apply_plan(v, [x for x in v.plan if x.request != n], t_now)
                self._close(n, "cancelled")

    # ----- SFL IV idle stops --------------------------------------------------------------
    def _apply_idle_stops(self, t: float) -> None:
        if not self.scenario.moving_idle_stops:
            if not self.idle_schedule:
                self.idle_schedule.append((t, tuple(int(s) for s in self.idle_stops)))
            return
        for k, (start, end) in enumerate(self.shifts):
            if k > self.shift_applied and t >= start:
                tr = self.requests.t_request
                last = k == len(self.shifts) - 1  # the last shift includes the end of service
                in_shift = (tr >= start) & ((tr <= end) if last else (tr < end))
                self.idle_stops = shift_idle_stops(
                    self.requests.pickup[in_shift], len(self.zone.idle_stops),
                    fallback=np.asarray(self.zone.idle_stops, dtype=np.int64),
                    times=self.times)
                self.shift_applied = k
                self.idle_schedule.append((t, tuple(int(s) for s in self.idle_stops)))
                logger.debug("shift %d: idle stops %s", k, self.idle_stops.tolist())

    # ----- moving vehicles --------------------------------------------------------------
    def _advance(self, v: Vehicle, t_end: float) -> None:
        """Carry out ``v``'s plan up to ``t_end``: arrivals at or before, departures before."""
        while True:
            if v.drive is not None:
                drive = v.drive
                if drive.t_arrive > t_end:
                    return
                self._log_leg(v, drive, drive.t_arrive)
                v.drive = None
                v.stop = drive.leg.end_stop
                v.free_at = drive.t_arrive
                if v.respond_at is None or v.respond_at <= drive.t_arrive:
                    self._visit(v, drive.t_arrive)
                # else: a human driver told of new work on the way has not responded yet;
                # the visit waits for the response (below)
                continue
            t_dep = v.free_at if v.respond_at is None else max(v.free_at, v.respond_at)
            if t_dep >= t_end:
                return
            if v.plan:
                nxt = self.requests.stop_of(v.plan[0])
                if nxt == v.stop:
                    # a prebooked pickup is not made before its request time: the vehicle
                    # waits at the stop (and can still be given other work)
                    first = v.plan[0]
                    t_vis = max(t_dep, float(self.requests.t_request[first.request])) \
                        if first.pickup else t_dep
                    if t_vis >= t_end:
                        return
                    v.respond_at = None
                    self._visit(v, t_vis)
                    continue
                v.respond_at = None
                v.drive = Drive(self.zone.leg(v.stop, nxt), t_dep, "service", v.stop)
            elif v.target is not None and v.target != v.stop:
                v.respond_at = None
                v.drive = Drive(self.zone.leg(v.stop, v.target), t_dep, "relocate", v.stop)
            else:
                return

    def _visit(self, v: Vehicle, t: float) -> None:
        """Board and alight every leading visit of the plan at ``v.stop``, then dwell.

        As the route evaluator times them (dispatch/routes.py): a pickup waits for its
        request time, and the visits after it happen then. A pickup whose request time
        lies beyond the current dwell (a prebooked ride) is left for later: the vehicle
        waits at the stop, free to be given other work. A cancelled rider's pickup is
        skipped; a no-show's costs a wait of ``no_show_wait_s``.
        """
        served = False
        closed = False  # a cancelled rider's pickup skipped, or a no-show's made
        req = self.requests
        t_cur = t
        wait_end = -np.inf  # when a no-show's wait ends
        while v.plan and req.stop_of(v.plan[0]) == v.stop:
            visit = v.plan[0]
            n = visit.request
            if visit.pickup:
                tr = float(req.t_request[n])
                if tr > t_cur + (self.dwell if served else 0.0):
                    break
                t_cur = max(t_cur, tr)
                v.plan.pop(0)
                if not np.isnan(self.log.t_pickup[n]):
                    raise MicrotransitError(f"request {n} picked up twice (vehicle {v.vid})")
                if self.t_cancel[n] <= t_cur or self.no_show[n]:
                    v.plan.remove(Visit(n, False))
                    if self.t_cancel[n] <= t_cur:
                        self._close(n, "cancelled")
                    else:
                        self._close(n, "no_show")
                        self.log.t_no_show[n] = t_cur
                        wait_end = max(wait_end, t_cur + self.no_show_wait)
                    closed = True
                    continue
                v.onboard[n] = t_cur
                v.load += int(req.passengers[n])
                self.log.t_pickup[n] = t_cur
            else:
                v.plan.pop(0)
                del v.onboard[n]
                v.load -= int(req.passengers[n])
                self.log.t_dropoff[n] = t_cur
                self.dropped += 1
            served = True
        if served or closed:
            # Never before t_cur: a vehicle that waited at the stop for a prebooked pickup
            # (t_cur is its request time) is there until then even when nobody boards.
            v.free_at = max(v.free_at, t_cur + self.dwell if served else t_cur, wait_end)
            if v.is_idle:
                v.target = None

    def _log_leg(self, v: Vehicle, drive: Drive, t_end: float, *, cut: bool = False) -> None:
        self.log.leg(v.vid, drive, t_end, onboard_passengers=v.load,
                     onboard_requests=len(v.onboard), cut=cut)
        self.meters[v.vid] += self.log.legs[-1][9]  # the leg's distance_m

    def _vehicle_order(self) -> list[int]:
        """The order vehicles are offered to the dispatcher, which breaks ties by it.

        ``"least-used"`` (the default): fewest metres driven so far first, then vehicle
        id, so equally good vehicles (say two parked at one idle stop) share the work;
        ``"index"``: vehicle id, which always favours the lowest ids.
        """
        if self.scenario.engine.vehicle_order == "index":
            return list(range(len(self.vehicles)))
        return sorted(range(len(self.vehicles)), key=lambda i: (self.meters[i], i))

    def _reroute(self, v: Vehicle, stop: int, t: float, kind: str) -> None:
        """Cut an SAV's leg at its position at ``t`` and drive from there to ``stop``."""
        assert v.drive is not None
        pos = v.drive.position(t)
        self._log_leg(v, v.drive, t, cut=True)
        v.drive = Drive(self.zone.leg_from(pos, stop), t, kind, -1)

    def _needs_response(self, v: Vehicle, t: float) -> bool:
        """A standing human driver (SFL I) responds to a new instruction after a delay
        (with acknowledgements, SFL I and II: when it acknowledges).

        While a response is pending, further changes are taken up when the driver
        responds, with no second delay (docs/design.md §6).
        """
        return ((self.scenario.response_delay or self.acknowledge)
                and (v.respond_at is None or v.respond_at <= t))

    def _draw_delay(self, vid: int, t: float, *, record: bool = True) -> float:
        d = float(self.response_times[self.delay_rng.integers(len(self.response_times))])
        if record:
            self.log.responses.append((vid, t, d))
        return d

    def _respond(self, v: Vehicle, t: float) -> None:
        """``v``'s driver is given work at ``t`` and acts on it after a sampled delay, or,
        with acknowledgements, once it acknowledges (:meth:`acknowledge`): until then the
        vehicle waits. The sampled delay is drawn either way (SFL I; SFL II's drivers
        take none), so the generator's stream is the same, and kept in ``v.awaiting`` as
        the delay the driver model would take (the service's replay acknowledges by it)."""
        if not self.acknowledge:
            v.respond_at = t + self._draw_delay(v.vid, t)
            return
        d = self._draw_delay(v.vid, t, record=False) if self.scenario.response_delay else 0.0
        v.respond_at = math.inf
        v.awaiting = (t, d, self._given)
        self._given += 1

    def acknowledge_work(self, vid: int, t: float) -> float:
        """Vehicle ``vid``'s driver acknowledges its work at ``t`` (with acknowledgements,
        :attr:`acknowledge`): it acts from then, or from where the vehicle model has carried
        plans out to (the next epoch start) when that is later; the response delay is
        then minus the instruction's time (in ``responses``: every one at SFL I, one that
        delayed the vehicle at SFL II, whose model has none). Returns when it acts.
        :class:`~microtransit.errors.InputError` (field ``type``: nothing to acknowledge;
        ``t``: before the instruction) changes nothing."""
        v = self.vehicles[vid]
        if v.awaiting is None:
            raise InputError(f"vehicle {vid} has no work waiting for an acknowledgement",
                             field="type")
        t_given, _, order = v.awaiting
        if t < t_given:
            raise InputError(f"{t:g} s is before the work was given ({t_given:g} s)",
                             field="t")
        t_act = max(t, self.t_epoch)
        v.respond_at = t_act
        v.awaiting = None
        if self.scenario.response_delay or t_act > t_given:
            k = bisect.bisect(self._response_keys, (t_given, order))
            self._response_keys.insert(k, (t_given, order))
            self.log.responses.insert(k, (vid, t_given, t_act - t_given))
        return t_act

    # ----- dispatch ----------------------------------------------------------------------
    def _planning_state(self, v: Vehicle, t_next: float) -> tuple[VehicleState, int]:
        """``v`` as the planner sees it at ``t_next``, and how many plan visits are committed."""
        req = self.requests
        if v.drive is not None and self.reroute:
            pos = v.drive.position(t_next)
            return VehicleState(v.vid, -1, t_next, tuple(sorted(v.onboard.items())),
                                tuple(v.plan), origin_times=self.zone.times_from(pos),
                                movable=self._movable(v.plan)), 0
        if v.drive is not None:
            # A human driver keeps the stop it is driving to: its visits there are committed.
            s, t_arr = v.drive.leg.end_stop, v.drive.t_arrive
            onboard = dict(v.onboard)
            k = 0
            t_cur = t_arr  # the visits there are timed as _visit times them
            while k < len(v.plan) and req.stop_of(v.plan[k]) == s:
                n = v.plan[k].request
                if v.plan[k].pickup:
                    tr = float(req.t_request[n])
                    if tr > t_cur + (self.dwell if k else 0.0):
                        break  # a prebooked pickup beyond the dwell: not committed
                    t_cur = max(t_cur, tr)
                    onboard[n] = t_cur
                else:
                    onboard.pop(n, None)
                k += 1
            t_ready = t_cur + self.dwell if k else t_arr
            return VehicleState(v.vid, s, t_ready, tuple(sorted(onboard.items())),
                                tuple(v.plan[k:]), movable=self._movable(v.plan[k:])), k
        return VehicleState(v.vid, v.stop, max(v.free_at, t_next),
                            tuple(sorted(v.onboard.items())), tuple(v.plan),
                            movable=self._movable(v.plan)), 0

    def _movable(self, plan: list[Visit]) -> tuple[int, ...]:
        """The plan's requests not yet picked up, when re-assignment is on."""
        if not self.reassign:
            return ()
        return tuple(sorted(x.request for x in plan if x.pickup))

    def _with_ride_allowance(self, st: VehicleState) -> VehicleState:
        """Allow each planned request at least its ride time in the current plan.

        Keeping the current plan must stay feasible (docs/design.md §5: the empty route
        always exists). The engine carries out plans exactly as they are evaluated (a
        response delay is drawn only before anyone is on board, so it shifts the whole
        plan; a re-route follows the path ``Zone.times_from`` costs), but for a no-show's
        wait with riders on board, which no plan foresees; so this exceeds ``max_ride_s``
        only by such waits (which the audit allows) or after a dispatcher returned a plan
        beyond it, which the audit then fails (docs/simulation.md "Outputs and the audit").
        """
        if not st.plan:
            return st
        ev = evaluate_route(st, st.plan, self.requests, self.times, self.params)
        picked = dict(st.onboard)
        allow: dict[int, float] = {}
        late: dict[int, float] = {}
        promised = self.requests.pickup_by
        for visit, t in zip(st.plan, ev.times, strict=True):
            n = visit.request
            if visit.pickup:
                picked[n] = t
                if promised is not None and t > promised[n]:
                    # only a driver's response delay (or a no-show's wait) moves a pickup
                    # past its promise: the plan keeps the new time as its latest
                    late[n] = t
            elif n in picked:
                allow[n] = max(float(self.requests.max_ride_s[n]), t - picked[n])
        return replace(st, ride_allow=allow, pickup_by=late)

    def _dispatch(self, t_tau: float, t_next: float,
                  ) -> Generator[Decision, DispatchResult, DispatchStats]:
        if not self.unassigned and not (
                self.reassign and any(any(x.pickup for x in v.plan) for v in self.vehicles)):
            return DispatchStats()
        states, committed = [], [0] * len(self.vehicles)
        for i in self._vehicle_order():
            if not self.roster.on_duty(i):
                continue  # off duty, on a break or going home: it keeps its (empty) plan
            st, k = self._planning_state(self.vehicles[i], t_next)
            if self.grouped:
                sp = self.specs[i]
                st = replace(st, seats=sp.seats, wheelchair_places=sp.wheelchair_places)
            st = self._with_ride_allowance(st)
            states.append(self._with_end_limit(st) if self.roster.timed else st)
            committed[i] = k
        if self.roster.timed and self.unassigned:
            self._reject_after_shifts(t_next, states)
        if not states:
            return DispatchStats()
        pending, result = yield from self._decision(t_tau, states)
        stats = result.stats
        for v, k in zip(self.vehicles, committed, strict=True):
            new_plan = list(result.plans.get(v.vid, tuple(v.plan[k:])))
            self._apply_plan(v, v.plan[:k] + new_plan, t_next)
        for n, vid in sorted(result.assigned.items()):
            if np.isnan(self.log.t_assigned[n]):
                self.log.t_assigned[n] = t_next  # a re-assignment keeps the first time
            elif self.log.vehicle[n] != vid:
                stats.reassigned += 1
            self.log.vehicle[n] = vid
        assigned = set(result.assigned)
        promised = self.requests.pickup_by
        if promised is not None:
            # a promise is given at the first decision, or the request is rejected
            # (docs/operating-rules.md "Promises and rejection")
            for n in pending:
                if n not in assigned and np.isfinite(promised[n]):
                    self._close(n, "rejected")
            self.unassigned = [n for n in self.unassigned
                               if n not in assigned and not np.isfinite(promised[n])]
        else:
            self.unassigned = [n for n in self.unassigned if n not in assigned]
        return stats

    def _decision(self, t_tau: float, states: list[VehicleState],
                  ) -> Generator[Decision, DispatchResult, tuple[list[int], DispatchResult]]:
        """The epoch's dispatch decision, yielded to be made from the snapshot ``states``
        (:meth:`epoch_parts`); returns the requests it was given and its result."""
        if self.quoter is None:
            pending = list(self.unassigned)
            dispatcher = self.dispatcher

            def solve() -> DispatchResult:
                wall0 = time.perf_counter()
                made = dispatcher.dispatch(t_epoch=t_tau, vehicles=states, pending=pending)
                made.stats.solve_s = time.perf_counter() - wall0
                return made

            result = yield Decision("dispatch", t_tau, solve)
            return pending, result
        # quoting sets the engine's quotes and promises as it goes: decided in place
        wall0 = time.perf_counter()
        pending, result = self._decide(t_tau, states, list(self.unassigned))
        result.stats.solve_s = time.perf_counter() - wall0
        return pending, result

    def _decide(self, t_tau: float, states: list[VehicleState], pending: list[int],
                ) -> tuple[list[int], DispatchResult]:
        """The dispatcher's plans for ``pending`` (after their quotes, with
        ``quote = "at-request"``); returns the requests it was given and its result."""
        if self.quoter is None:
            return pending, self.dispatcher.dispatch(t_epoch=t_tau, vehicles=states,
                                                     pending=pending)
        offer, pending = self._quote(t_tau, states, pending)
        if not pending and not any(st.movable for st in states):
            return pending, DispatchResult({st.vid: st.plan for st in states}, {},
                                           DispatchStats(status="empty"))
        result = self.dispatcher.dispatch(t_epoch=t_tau, vehicles=states, pending=pending)
        return pending, result if offer is None else self._keep_quotes(result, offer)

    def _quote(self, t_tau: float, states: list[VehicleState], pending: list[int],
               ) -> tuple[DispatchResult | None, list[int]]:
        """Quote the requests of ``pending`` seen for the first time (docs/operating-rules.md
        "Promises and rejection"): insert them, by request time, where each adds least to
        the current plans (the insertion dispatcher, nothing re-assigned); each inserted
        request's quote is its pickup in the plans that pass leaves (with every request of
        this decision in them) and its promise the quote plus ``quote_slack_s``, at most
        its cap (``max_wait_s``, ``prebook_window_s``); the others are rejected at once.
        Returns the quote's result (None when nothing was new) and the pending requests
        left (the quoted ones and any quoted before)."""
        assert self.quoter is not None
        assert self.log.quoted is not None
        quoted = self.log.quoted
        new = [n for n in pending if np.isnan(quoted[n])]
        if not new:
            return None, pending
        if self._quoter_table is not self.requests:
            self.quoter.prepare(DayContext(self.requests, self.times, self.params))
            self._quoter_table = self.requests
        offer = self.quoter.dispatch(t_epoch=t_tau, pending=new,
                                     vehicles=[replace(st, movable=()) for st in states])
        by = np.array(self.requests.pickup_by, dtype=np.float64)
        slack = self.params.quote_slack_s
        for st in states:
            plan = offer.plans.get(st.vid, st.plan)
            mine = [n for n in new if offer.assigned.get(n) == st.vid]
            if not mine:
                continue
            ev = evaluate_route(st, plan, self.requests, self.times, self.params)
            for visit, t in zip(plan, ev.times, strict=True):
                if visit.pickup and visit.request in mine:
                    n = visit.request
                    quoted[n] = t
                    by[n] = min(t + slack, by[n])
        rejected = [n for n in new if n not in offer.assigned]
        for n in rejected:
            self._close(n, "rejected")
        if rejected:
            gone = set(rejected)
            self.unassigned = [n for n in self.unassigned if n not in gone]
        if len(rejected) < len(new):
            # the promises are part of the day's requests from now on: the dispatcher sees
            # them as it sees max_wait_s (RequestTable.pickup_by)
            self.requests = replace(self.requests, pickup_by=by)
            self.dispatcher.prepare(DayContext(self.requests, self.times, self.params))
        return offer, [n for n in pending if n not in set(rejected)]

    def _keep_quotes(self, result: DispatchResult, offer: DispatchResult) -> DispatchResult:
        """``result``, or, when it leaves a quoted request unserved, the quote's own plans
        (feasible, and every quoted request in them within its promise), with the reason
        in ``stats.fallback_reason`` (:data:`QUOTE_KEPT`)."""
        missing = [n for n in offer.assigned if n not in result.assigned]
        if not missing:
            return result
        stats = result.stats
        reason = (f"{QUOTE_KEPT}: the dispatcher left {len(missing)} quoted request(s) "
                  f"unserved (the first: {missing[0]})")
        stats.fallback_reason = (f"{reason}; {stats.fallback_reason}"
                                 if stats.fallback_reason else reason)
        return DispatchResult(offer.plans, offer.assigned, stats)

    def _apply_plan(self, v: Vehicle, plan: list[Visit], t: float) -> None:
        was_idle = v.is_idle and not v.plan
        changed = plan != v.plan
        v.plan = plan
        if not changed:
            return
        v.version += 1
        if plan:
            v.target = None
        if v.drive is not None:
            if self.reroute and plan:
                first = self.requests.stop_of(plan[0])
                if first != v.drive.leg.end_stop:
                    self._reroute(v, first, t, "service")
                else:
                    v.drive.kind = "service"
            elif was_idle and plan and self._needs_response(v, t):
                # an unoccupied human-driven shuttle on its way to an idle stop: its driver
                # responds to the trip after a sampled delay (paper Section 3.2.1)
                self._respond(v, t)
            return
        v.free_at = max(v.free_at, t)
        if was_idle and plan and self._needs_response(v, t):
            self._respond(v, t)

    # ----- rebalancing -------------------------------------------------------------------
    def _pickup_idle(self) -> IntArray:
        """``p_n^idle`` of every request as a position in the current idle-stop list."""
        key = tuple(int(s) for s in self.idle_stops)
        if self._pickup_idle_key != key:
            t = self.times[np.ix_(self.requests.pickup, self.idle_stops)]
            self._pickup_idle_cache = np.asarray(np.argmin(t, axis=1), dtype=np.int64) \
                if self.n else np.zeros(0, dtype=np.int64)
            self._pickup_idle_key = key
        return self._pickup_idle_cache

    def _rebalance(self, t_tau: float, t_next: float,
                   ) -> Generator[Decision, dict[int, int], tuple[int, int]]:
        if self.park_anywhere:  # no repositioning: idle vehicles wait where they are
            return 0, 0
        idle = self.idle_stops
        parked, moving = self._idle_vehicles(t_tau, t_next)
        if not moving:
            return 0, 0
        seen = np.asarray(self.arrival_order[: self.next_arrival], dtype=np.int64)
        t_req = self.requests.t_request[seen]
        pickup_idle = self._pickup_idle()[seen]
        rebalancer = self.rebalancer
        targets = yield Decision("rebalance", t_tau, lambda: rebalancer.rebalance(
            t_now=t_tau, idle_stops=idle, moving=moving, parked=parked, t_request=t_req,
            pickup_idle=pickup_idle))
        relocations = 0
        for vid in sorted(targets):
            v = self.vehicles[vid]
            target = int(targets[vid])
            current = v.stop if v.target is None and v.drive is None else v.target
            if target != current:  # (a parked shuttle told to stay is not relocated)
                relocations += 1
                self._retarget(v, target, t_tau, t_next)
        return len(moving), relocations

    def _idle_vehicles(self, t_tau: float, t_next: float) -> tuple[IntArray, list[IdleVehicle]]:
        """The rebalancer's input: idle vehicles parked at each idle stop, and
        ``V_idle_hat`` with every vehicle's travel times to the idle stops from ``t_next``."""
        idle = self.idle_stops
        idle_pos, to_idle = self._idle_view()
        parked = np.zeros(len(idle), dtype=np.int64)
        moving: list[IdleVehicle] = []
        commit_s = self.scenario.rebalance.commit_s
        move_parked = self.scenario.rebalance.move_parked  # parked shuttles join V_idle_hat
        for v in self.vehicles:
            if not v.is_idle or not self.roster.on_duty(v.vid):
                continue
            if v.drive is not None and not self.reroute:
                # V_idle_hat is "idle and not at an idle stop" (paper Section 3.4): a human
                # driver on its way to one is in it. It finishes its leg (no re-routing), so
                # its time to each idle stop runs through the leg's end.
                end = v.drive.leg.end_stop
                times = (v.drive.t_arrive - t_next) + to_idle[end]
            elif v.drive is not None:
                times = self.zone.times_from(v.drive.position(t_next))[idle]
            elif v.stop in idle_pos and v.target in (None, v.stop) and not move_parked:
                parked[idle_pos[v.stop]] += 1
                continue
            else:
                times = to_idle[v.stop]  # a read-only row, never changed in place
            times = np.asarray(times, dtype=np.float64)
            if (commit_s > 0 and v.drive is not None and v.target in idle_pos
                    and t_tau - v.target_at < commit_s):
                # committed to its target for commit_s: every other idle stop costs 1e6 s
                # more, so the relocation keeps it unless the counts leave no room there
                times = times + COMMIT_PENALTY_S
                times[idle_pos[v.target]] -= COMMIT_PENALTY_S
            moving.append(IdleVehicle(vid=v.vid, times_to_idle=times, target=v.target))
        return parked, moving

    def _idle_view(self) -> tuple[dict[int, int], FloatArray]:
        """The current idle stops' positions (stop -> index) and ``times[:, idle_stops]``,
        read-only, built again only when the idle stops change (SFL IV's shifts): the
        rebalancer's input is read from them every epoch."""
        key = self.idle_stops.tobytes()
        if key != self._idle_view_key:
            self._idle_pos = {int(s): k for k, s in enumerate(self.idle_stops)}
            self._times_to_idle = np.ascontiguousarray(self.times[:, self.idle_stops],
                                                       dtype=np.float64)
            self._times_to_idle.setflags(write=False)
            self._idle_view_key = key
        return self._idle_pos, self._times_to_idle

    def _retarget(self, v: Vehicle, target: int, t_tau: float, t_next: float) -> None:
        """Send idle vehicle ``v`` to idle stop ``target`` from ``t_next``."""
        v.target = target
        v.version += 1
        v.target_at = t_tau
        if v.drive is not None:
            if self.reroute:
                if target != v.drive.leg.end_stop:
                    self._reroute(v, target, t_next, "relocate")
            elif target != v.drive.leg.end_stop and self._needs_response(v, t_next):
                # a human driver told a new idle stop on the way responds after a sampled
                # delay, and drives on from the end of its leg
                self._respond(v, t_next)
            return
        v.free_at = max(v.free_at, t_next)
        if target == v.stop:
            v.respond_at = None  # told to stay: nothing to respond to
            v.awaiting = None
        elif self._needs_response(v, t_next):
            self._respond(v, t_next)

def start_stops(rule: str, fleet: int, idle_stops: IntArray, times: FloatArray) -> list[int]:
    """Where each vehicle starts the day.

    ``"idle-stops"`` (the paper's case study): round-robin over the idle stops.
    ``"spread"``: over all stops, in farthest-point order by travel time (the first idle
    stop, then repeatedly the stop farthest from those already chosen, ties by index),
    round-robin when the fleet outnumbers the stops.
    ``"index"``: vehicle ``v`` at stop ``floor(v * stops / fleet)`` of the zone's stop order,
    the even start of other simulators (FleetPy's), so that runs can be matched to theirs.
    """
    if rule == "idle-stops":
        return [int(idle_stops[v % len(idle_stops)]) for v in range(fleet)]
    n_stops = times.shape[0]
    if rule == "index":
        return [v * n_stops // fleet for v in range(fleet)]
    if rule != "spread":
        raise ValueError(f"unknown fleet start rule {rule!r}")
    sym = np.minimum(times, times.T)
    order = [int(idle_stops[0])]
    dist = sym[order[0]].copy()
    dist[order[0]] = -1.0
    while len(order) < min(fleet, n_stops):
        s = int(np.argmax(dist))
        order.append(s)
        dist = np.minimum(dist, sym[s])
        dist[order] = -1.0
    return [order[v % len(order)] for v in range(fleet)]


def simulate_day(
    zone: Zone,
    demand: Demand,
    scenario: Scenario,
    *,
    dispatcher: Dispatcher,
    rebalancer: Rebalancer | None = None,
    response_times: FloatArray | None = None,
    progress: Callable[[float], None] | None = None,
) -> DayLog:
    """Simulate one day and return its event log (see :func:`microtransit.sim.simulate`)."""
    engine = Engine(zone, demand, scenario, dispatcher=dispatcher, rebalancer=rebalancer,
                    response_times=response_times, progress=progress)
    return engine.run()

