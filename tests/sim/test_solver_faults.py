"""Solver faults in whole runs: the day goes on (docs/design.md §5 item 7).

A fault-injecting :class:`LPSolver` wraps HiGHS and, at chosen occurrences of one call
site (the k-th solver made, the k-th first LP of an epoch, ...), raises a
``SolverError`` or an unexpected ``RuntimeError``, reports a time limit reached with no
(or a poor) solution, answers infeasible, or returns garbage. Each test runs a real small
day with column generation and checks that it completes, every request is served, the
audit passes, and the ``epochs`` table records a fallback in exactly the epochs where a
fault fired: ``status = "fallback"`` with the fault in ``fallback_reason``, or
``"time_limit"`` when the MIP timed out holding an incumbent (the best known integer
solution is then used as is, not a fallback). The dispatcher runs on a frozen clock, so
no epoch ever runs out of its wall-clock budget and every other dispatch epoch is
``"optimal"``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pytest

from microtransit.config import SFL, DispatchParams, Scenario
from microtransit.dispatch import (
    ColumnGenerationDispatcher,
    HighsSolver,
    LPOutcome,
    LPSolver,
    MIPOutcome,
)
from microtransit.dispatch.types import DispatchResult, VehicleState
from microtransit.errors import SolverError
from microtransit.sim import RunResult, simulate
from microtransit.zone import grid_zone

from ..conftest import check_sound
from .conftest import make_demand

T0 = 6 * 3600.0

#: call sites a fault can be injected at
SITES = ("factory", "lp0", "lp1", "columns", "mip")


@dataclass
class Faults:
    """Which occurrences of one call site fail, and how; records where faults fired.

    ``site``: ``"factory"`` (making the epoch's solver), ``"lp0"`` / ``"lp1"`` (the first /
    second LP solve of an epoch), ``"columns"`` (adding priced columns after an LP), or
    ``"mip"`` (the final MIP). ``at``: the 0-based occurrences of that site, counted over
    the day, that fail (None: every one).
    """

    site: str
    kind: str
    at: frozenset[int] | None
    seen: int = 0
    t_epoch: float = math.nan
    fired: list[float] = field(default_factory=list)

    def hit(self, site: str) -> bool:
        """Whether this occurrence of ``site`` fails (and note that it did)."""
        if site != self.site:
            return False
        k = self.seen
        self.seen += 1
        if self.at is not None and k not in self.at:
            return False
        self.fired.append(self.t_epoch)
        return True

    def raise_error(self, what: str) -> None:
        if self.kind == "error":
            raise SolverError(f"injected {what} error")
        if self.kind == "crash":
            raise RuntimeError(f"injected {what} crash")

    def factory(self) -> LPSolver:
        if self.hit("factory"):
            raise RuntimeError("injected factory crash")
        return FaultySolver(self)


class FaultySolver:
    """HiGHS behind the :class:`LPSolver` interface, failing as ``faults`` says."""

    def __init__(self, faults: Faults) -> None:
        self.faults = faults
        self.inner = HighsSolver()
        self.lp_calls = 0
        self.cost: list[float] = []
        self.vehicle_row: list[int | None] = []  # per column; None for the x_n columns

    def add_rows(self, lower: Sequence[float], upper: Sequence[float]) -> None:
        self.inner.add_rows(lower, upper)

    def add_columns(self, cost: Sequence[float], starts: Sequence[int], index: Sequence[int],
                    value: Sequence[float]) -> None:
        if self.lp_calls and self.faults.hit("columns"):
            self.faults.raise_error("addCols")
        first = not self.cost
        ends = [*starts[1:], len(index)]
        self.cost += list(cost)
        # MasterProblem adds the x_n columns first; a route column's last row is its vehicle
        self.vehicle_row += [None if first else int(index[e - 1]) for e in ends]
        self.inner.add_columns(cost, starts, index, value)

    def solve_lp(self, time_limit_s: float) -> LPOutcome:
        site = "lp0" if self.lp_calls == 0 else "lp1" if self.lp_calls == 1 else "lp+"
        self.lp_calls += 1
        if self.faults.hit(site):
            kind = self.faults.kind
            self.faults.raise_error("LP")
            if kind == "time_limit":  # stopped with no optimal basis: no usable duals
                return LPOutcome(False, math.nan, [], [], 17, "Time limit reached")
            if kind == "infeasible":
                return LPOutcome(False, math.nan, [], [], 3, "Infeasible")
            raise AssertionError(kind)
        return self.inner.solve_lp(time_limit_s)

    def solve_mip(self, time_limit_s: float, start: Sequence[float] | None) -> MIPOutcome:
        if not self.faults.hit("mip"):
            return self.inner.solve_mip(time_limit_s, start)
        kind = self.faults.kind
        self.faults.raise_error("MIP")
        if kind == "time_limit":  # no incumbent: what HiGHS gives as "failed"
            return MIPOutcome("failed", math.nan, None, "Time limit reached")
        if kind == "infeasible":
            return MIPOutcome("failed", math.nan, None, "Infeasible")
        if kind == "poor_incumbent":
            # time-out holding the worst integer solution: every request unserved, every
            # vehicle on its first column (its current plan)
            x = [1.0 if r is None else 0.0 for r in self.vehicle_row]
            seen: set[int] = set()
            for j, r in enumerate(self.vehicle_row):
                if r is not None and r not in seen:
                    seen.add(r)
                    x[j] = 1.0
            obj = float(np.dot(self.cost, x))
            return MIPOutcome("time_limit", obj, x, "Time limit reached")
        if kind == "garbage":  # "optimal", but no route for any vehicle
            return MIPOutcome("optimal", 0.0, [0.0] * len(self.cost), "Optimal")
        raise AssertionError(kind)


class ObservedCG(ColumnGenerationDispatcher):
    """Column generation on ``faults``' solvers and a frozen clock; tells ``faults`` the
    epoch being planned."""

    def __init__(self, params: DispatchParams, faults: Faults) -> None:
        super().__init__(params, solver_factory=faults.factory, clock=lambda: 0.0)
        self.faults = faults

    def dispatch(self, *, t_epoch: float, vehicles: Sequence[VehicleState],
                 pending: Sequence[int]) -> DispatchResult:
        self.faults.t_epoch = t_epoch
        return super().dispatch(t_epoch=t_epoch, vehicles=vehicles, pending=pending)


def day_rows(seed: int = 3, n: int = 14, n_stops: int = 16, span_s: float = 1800.0,
             ) -> list[tuple[int, int, float, int]]:
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        p, d = rng.choice(n_stops, size=2, replace=False)
        rows.append((int(p), int(d), float(T0 + rng.uniform(0, span_s)), int(rng.integers(1, 4))))
    return rows


ZONE = grid_zone(4, 4, idle_stops=(0, 15))
DEMAND = make_demand(day_rows())
RESPONSES = np.array([5.0, 18.0, 60.0])


def run(faults: Faults, sfl: SFL = "II") -> RunResult:
    sc = Scenario(zone="grid", fleet=2, sfl=sfl, seed=1, service_end_s=T0 + 3600)
    return simulate(ZONE, DEMAND, sc, dispatcher=ObservedCG(sc.dispatch, faults),
                    response_times=RESPONSES if sfl == "I" else None)


def check_served(res: RunResult) -> None:
    trips = res.trips
    assert len(trips) == len(DEMAND)
    assert np.isfinite(trips.t_pickup).all()
    assert np.isfinite(trips.t_dropoff).all()
    assert (trips.t_dropoff > trips.t_pickup).all()
    assert (trips.t_pickup >= trips.t_request).all()
    assert (trips.vehicle_id >= 0).all()
    check_sound(ZONE, DEMAND, res,
                response_times=RESPONSES if res.scenario.response_delay else None)


def check_recorded(res: RunResult, faults: Faults, status: str, reason: str, n_fired: int) -> None:
    """Exactly the epochs where a fault fired have ``status``; every other dispatch epoch
    was solved to optimality."""
    e = res.epochs
    assert len(faults.fired) == n_fired
    hit = e[e.status == status]
    assert hit.t.tolist() == faults.fired
    assert all(reason in r for r in hit.fallback_reason)
    assert set(e.status[e.status != status]) <= {"optimal", "empty"}
    if status == "fallback":
        assert res.summary["fallbacks"] == n_fired
    else:
        assert (hit.fallback_reason == "").all()
        assert res.summary["fallbacks"] == 0


def test_baseline_has_no_fallback() -> None:
    # the same day without faults: every dispatch epoch optimal, enough epochs with two
    # LP solves and with priced columns for the schedules below
    faults = Faults("none", "none", frozenset())
    res = run(faults)
    check_served(res)
    e = res.epochs
    assert set(e.status) == {"optimal", "empty"}
    assert (e.status == "optimal").sum() >= 8
    assert (e.cg_iterations >= 2).sum() >= 4


# (site, kind, reason in epochs.fallback_reason)
FALLBACKS = [
    ("lp0", "error", "SolverError: injected LP error"),
    ("lp0", "crash", "RuntimeError: injected LP crash"),
    ("lp0", "time_limit", "SolverError: LP not solved: Time limit reached"),
    ("lp0", "infeasible", "SolverError: LP not solved: Infeasible"),
    ("lp1", "error", "SolverError: injected LP error"),
    ("lp1", "crash", "RuntimeError: injected LP crash"),
    ("lp1", "time_limit", "SolverError: LP not solved: Time limit reached"),
    ("lp1", "infeasible", "SolverError: LP not solved: Infeasible"),
    ("columns", "error", "SolverError: injected addCols error"),
    ("mip", "error", "SolverError: injected MIP error"),
    ("mip", "crash", "RuntimeError: injected MIP crash"),
    ("mip", "time_limit", "SolverError: MIP not solved: Time limit reached"),
    ("mip", "infeasible", "SolverError: MIP not solved: Infeasible"),
    ("mip", "garbage", "SolverError: no route chosen for vehicle"),
    ("factory", "crash", "RuntimeError: injected factory crash"),
]


@pytest.mark.parametrize(("site", "kind", "reason"), FALLBACKS,
                         ids=[f"{s}-{k}" for s, k, _ in FALLBACKS])
def test_fault_falls_back_in_exactly_its_epochs(site: str, kind: str, reason: str) -> None:
    # the first, third and fourth occurrences fail: one isolated, two back to back
    faults = Faults(site, kind, frozenset({0, 2, 3}))
    res = run(faults)
    check_served(res)
    check_recorded(res, faults, "fallback", reason, 3)
    objective = res.epochs.objective[res.epochs.status == "fallback"]
    if site == "factory":  # no master was built: every plan kept, nothing priced
        assert objective.isna().all()
    else:  # the best integer solution known before the fault, priced
        assert np.isfinite(objective).all()


@pytest.mark.parametrize("sfl", ["I", "III", "IV"])
def test_faults_in_every_sfl(sfl: SFL) -> None:
    faults = Faults("mip", "crash", frozenset({1, 2, 5}))
    res = run(faults, sfl)
    check_served(res)
    check_recorded(res, faults, "fallback", "RuntimeError: injected MIP crash", 3)


def test_mip_time_out_with_a_poor_incumbent_keeps_the_start() -> None:
    # a time-out incumbent worse than the start is replaced by the start (the best known
    # integer solution); the epoch is "time_limit", not a fallback
    faults = Faults("mip", "poor_incumbent", frozenset({0, 2, 3}))
    res = run(faults)
    check_served(res)
    check_recorded(res, faults, "time_limit", "", 3)


@pytest.mark.parametrize("site", ["lp0", "mip"])
def test_solver_failing_in_every_epoch_still_serves_everyone(site: str) -> None:
    # every LP (or MIP) fails: each epoch falls back to the best integer solution it
    # built before the solve, at least the greedy insertion's, so the day still ends
    faults = Faults(site, "crash", None)
    res = run(faults)
    check_served(res)
    n = int((res.epochs.status != "empty").sum())
    assert n >= 8
    check_recorded(res, faults, "fallback", "RuntimeError: injected", n)


def test_exhausted_time_budget_in_every_epoch() -> None:
    # every clock reading 100 s later: no LP is solved, the MIP runs over the initial
    # columns with its minimum time limit; every dispatch epoch is "time_limit"
    sc = Scenario(zone="grid", fleet=2, sfl="II", seed=1, service_end_s=T0 + 3600)
    ticks = iter(np.arange(0.0, 1e9, 100.0))
    cg = ColumnGenerationDispatcher(sc.dispatch, clock=lambda: float(next(ticks)))
    res = simulate(ZONE, DEMAND, sc, dispatcher=cg)
    check_served(res)
    e = res.epochs
    assert set(e.status) == {"time_limit", "empty"}
    assert (e.cg_iterations[e.status == "time_limit"] == 0).all()
    assert res.summary["fallbacks"] == 0
