"""A third-party dispatcher (docs/dispatch.md "Writing your own dispatcher"): each pending
request, oldest first, goes to the vehicle that can reach its pickup first once its current
plan is done, appended to that plan. Run it with
``microtransit.sim.simulate(zone, demand, scenario, dispatcher=NearestVehicle())``.
"""

from collections.abc import Sequence

from microtransit.dispatch import DayContext, DispatchResult, DispatchStats, VehicleState, Visit


class NearestVehicle:
    def prepare(self, day: DayContext) -> None:  # once per day: keep what is fixed
        self.req, self.times = day.requests, day.times
        self.cap, self.dwell = day.params.capacity, day.params.dwell_s

    def hop(self, v: VehicleState, a: int, b: int) -> float:  # a = -1: v's position mid-leg
        row = self.times[a] if a >= 0 else v.origin_times  # given when v is mid-leg
        return 0.0 if a == b or row is None else float(row[b])

    def reach(self, v: VehicleState, plan: tuple[Visit, ...], stop: int) -> float:
        """When ``v`` can be at ``stop`` after ``plan``: a drive and a dwell per new stop."""
        t, at, dwelt = v.t_ready, v.origin_stop, False
        for visit in plan:
            s = self.req.stop_of(visit)
            if s != at or not dwelt:
                t, at, dwelt = t + self.hop(v, at, s) + self.dwell, s, True
        return t + self.hop(v, at, stop)

    def dispatch(self, *, t_epoch: float, vehicles: Sequence[VehicleState],
                 pending: Sequence[int]) -> DispatchResult:
        plans = {v.vid: v.plan for v in vehicles}  # plans are keyed by vehicle id
        assigned: dict[int, int] = {}
        for n in sorted(pending, key=lambda m: (self.req.t_request[m], m)):
            # after its last visit everyone has left the vehicle: only the group must fit
            if self.req.passengers[n] > self.cap:
                continue
            at = [self.reach(v, plans[v.vid], int(self.req.pickup[n])) for v in vehicles]
            best = vehicles[at.index(min(at))].vid  # of equals the first: the engine's order
            plans[best] += (Visit(n, True), Visit(n, False))
            assigned[n] = best
        return DispatchResult(plans, assigned, DispatchStats(status="optimal"))
