"""The RTDARS master problem (paper Model 1) on HiGHS, behind a small solver interface.

Rows: one per pending request ``n`` (``sum_r a_nr y_r + x_n = 1``), then one per vehicle
(``sum_{r in R_v} y_r = 1``). Columns: the ``x_n`` first, then the routes in the order
they were generated. Objective ``sum c_r y_r + sum g_n x_n``.

The LP is re-solved after each pricing round on the *same* HiGHS model, so the simplex
starts from the last basis (new columns enter non-basic at zero). The final MIP is solved
on a copy of that model, started from the best known integer solution, so a time-out
still returns an incumbent.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from microtransit.config import DispatchParams
from microtransit.errors import SolverError

log = logging.getLogger("microtransit")


def penalty(t_epoch: float, t_request: float, params: DispatchParams, *,
            direct_s: float | None = None) -> tuple[float, bool]:
    """The cost ``g_n`` of leaving a request unserved this epoch, and whether it is capped.

    ``penalty_rule = "paper"``: ``g_n = min(penalty_cap, delta * 2^((t_epoch - e_n) /
    (10 l)))``, computed in log space so that very old requests cannot overflow.

    ``penalty_rule = "service"``: ``g_n = wait_weight * (t_epoch + l - e_n) + ride_weight
    * (direct_s + dwell_s) + unserved_s``. Served next epoch, the request is picked up at
    ``t_epoch + l`` at the earliest and rides at least its direct time plus a dwell, so
    the first two terms are a lower bound on what serving it next epoch costs: deferring
    is never cheaper than the cheapest way of serving it next epoch, and the fixed
    ``unserved_s`` makes the master serve every request whose insertion costs less.
    ``direct_s`` (the direct ride time) is required by this rule.
    """
    if params.penalty_rule == "service":
        if direct_s is None:
            raise ValueError("the service penalty rule needs the request's direct time")
        wait = max(0.0, t_epoch + params.epoch_s - t_request)
        return (params.wait_weight * wait + params.ride_weight * (direct_s + params.dwell_s)
                + params.unserved_s, False)
    exponent = (t_epoch - t_request) / (10.0 * params.epoch_s)
    if exponent >= math.log2(params.penalty_cap / params.delta_s):
        return float(params.penalty_cap), True
    return float(params.delta_s * 2.0 ** exponent), False


@dataclass(frozen=True)
class Column:
    """A route column: vehicle ``vid`` visits ``codes``; covers the pending ``requests``."""

    vid: int
    codes: tuple[int, ...]
    cost: float
    requests: tuple[int, ...]


@dataclass(frozen=True)
class LPOutcome:
    """What :meth:`LPSolver.solve_lp` returns.

    ``col_value`` and ``row_dual`` hold one value per column and per row in the order they
    were added (empty unless ``ok``); ``iterations`` counts simplex iterations;
    ``message`` is the solver's status when the LP was not solved.
    """

    ok: bool
    objective: float
    col_value: list[float]
    row_dual: list[float]
    iterations: int
    message: str = ""


@dataclass(frozen=True)
class MIPOutcome:
    """What :meth:`LPSolver.solve_mip` returns.

    ``status`` is "optimal", "time_limit" (an integer solution not proven optimal) or
    "failed" (no solution: ``col_value`` is None). ``objective`` is recomputed from
    ``col_value`` (``cost . value``), never the solver's own report.
    """

    status: str  # "optimal" | "time_limit" | "failed"
    objective: float
    col_value: list[float] | None
    message: str = ""


class LPSolver(Protocol):
    """What the master problem needs from an LP/MIP solver (HiGHS by default).

    Rows and columns are only ever appended; every column has bounds ``[0, inf)``.
    """

    def add_rows(self, lower: Sequence[float], upper: Sequence[float]) -> None:
        """Append rows ``lower <= a x <= upper`` with no entries yet (the master's rows are
        equalities, ``1 = 1``); raises SolverError if the backend refuses."""
        ...

    def add_columns(self, cost: Sequence[float], starts: Sequence[int], index: Sequence[int],
                    value: Sequence[float]) -> None:
        """Append columns in compressed sparse column form: column ``j`` costs ``cost[j]``
        and has ``value[k]`` in row ``index[k]`` for ``k`` from ``starts[j]`` up to the next
        column's start (the last column: up to ``len(index)``)."""
        ...

    def solve_lp(self, time_limit_s: float) -> LPOutcome:
        """Solve the LP relaxation of the model so far within ``time_limit_s`` seconds,
        from the last basis where the backend can.

        Duals follow HiGHS's ``row_dual`` convention (reduced cost ``c - A^T y``), which
        pricing reads as ``pi_n`` and ``mu_v`` (docs/design.md §5.6). A time-out or any
        non-optimal status is ``ok=False``, not an exception.
        """
        ...

    def solve_mip(self, time_limit_s: float, start: Sequence[float] | None) -> MIPOutcome:
        """Solve the model with every column integer within ``time_limit_s`` seconds,
        from ``start`` (one value per column, a feasible integer solution) when given.

        The LP model is left as it was (the MIP runs on a copy). With a start, a
        time-out still returns an incumbent (``"time_limit"``), so the final answer is
        never worse than the start (docs/design.md §5.7).
        """
        ...


#: HiGHS objects this process has finished with, cleared, for the next solver: building
#: one costs about as much as solving a small master's LP, and an epoch needs one or two
#: (docs/dispatch.md, "Master problem"). ``clear()`` restores the default options and drops the
#: model and every solver state (tests/dispatch/test_highs_reuse.py checks that a reused
#: object solves bit for bit as a new one).
HIGHS_KEPT = 8
_idle_highs: list[object] = []
_idle_lock = threading.Lock()


def _new_highs() -> object:
    with _idle_lock:
        h: Any = _idle_highs.pop() if _idle_highs else None
    if h is None:
        # The core class: same array API as highspy.Highs, without its callback machinery
        # and without the banner highspy.Highs prints on stdout when first constructed.
        try:
            from highspy._core import _Highs
        except ImportError:  # pragma: no cover - other highspy layouts
            from highspy import Highs as _Highs
        h = _Highs()
    # No "threads" option: HiGHS's thread pool is global to the process, and a run whose
    # threads setting differs from the pool's fails (status "Not Set"), e.g. after a user's
    # own highspy.Highs() with default threads. HiGHS is deterministic either way.
    for name, value in (("output_flag", False), ("log_to_console", False),
                        ("random_seed", 0), ("presolve", "on")):
        h.setOptionValue(name, value)
    return h


def _info(h: object, name: str) -> float:
    """One value of HiGHS's info after a run (``getInfo()`` builds every one of them)."""
    import highspy

    status, value = h.getInfoValue(name)  # type: ignore[attr-defined]
    if status == highspy.HighsStatus.kError:
        raise SolverError(f"HiGHS has no info {name!r}")
    return float(value)


def _release_highs(h: object) -> None:
    """Give a HiGHS object no longer used back for :func:`_new_highs`, cleared."""
    h.clear()  # type: ignore[attr-defined]
    with _idle_lock:
        if len(_idle_highs) < HIGHS_KEPT:
            _idle_highs.append(h)


#: Nodes the exact enumeration of a final MIP may visit before HiGHS solves it instead
#: (:meth:`HighsSolver.solve_mip`); most masters of the paper's fleets have a few vehicles
#: and at most 20 columns (docs/dispatch.md, "Master problem").
ENUMERATION_NODES = 2000

#: Rows above which a master is not enumerated (nor its columns kept as bit masks): the
#: masters of large fleets are HiGHS's.
ENUMERATION_ROWS = 64

#: Seconds per request and per rank: equal-cost routes of different vehicles differ by
#: this much in the master, so the earlier vehicle (least-used first) takes the work. Far
#: below any real difference (a fleet of 100 adds at most 0.01 s per request).
TIE_S = 1e-4


def objective_mismatch(reported: float, recomputed: float) -> bool:
    """Whether a solver's reported MIP objective differs from the one recomputed from its
    solution (``cost . value``) by more than 1e-6 relative plus 1e-6 absolute."""
    if not (math.isfinite(reported) and math.isfinite(recomputed)):
        return True
    return abs(reported - recomputed) > 1e-6 * max(abs(reported), abs(recomputed)) + 1e-6


class HighsSolver:
    """:class:`LPSolver` on highspy's array API (addRows/addCols/passModel)."""

    def __init__(self, *, mip_rel_gap: float = 1e-6, mip_abs_gap: float = 1e-6,
                 enumeration_nodes: int = ENUMERATION_NODES) -> None:
        import highspy

        self._hs = highspy
        self._h: object = _new_highs()
        self.mip_rel_gap = mip_rel_gap
        self.mip_abs_gap = mip_abs_gap
        self.enumeration_nodes = enumeration_nodes
        self.n_cols = 0
        self.objective_mismatches = 0  # MIP runs whose reported objective was inconsistent
        self.enumerated = 0  # MIPs answered by enumeration (a unique optimum), not by HiGHS
        # the model as a set partitioning, for the enumeration: each column's rows as a
        # bit mask and its cost; None once a row or an entry is not of that form
        self._n_rows = 0
        self._masks: list[int] | None = []
        self._costs: list[float] = []

    def __del__(self) -> None:
        h = getattr(self, "_h", None)
        if h is not None:
            with contextlib.suppress(Exception):  # at interpreter shutdown: nothing to keep
                _release_highs(h)

    def add_rows(self, lower: Sequence[float], upper: Sequence[float]) -> None:
        """Append rows ``lower <= a x <= upper`` with no entries yet."""
        n = len(lower)
        self._n_rows += n
        if (self._n_rows > ENUMERATION_ROWS or any(lo != 1.0 for lo in lower)
                or any(up != 1.0 for up in upper)):
            self._masks = None  # too large to enumerate, or not a set partitioning
        st = self._h.addRows(n, np.asarray(lower, dtype=np.float64),  # type: ignore[attr-defined]
                             np.asarray(upper, dtype=np.float64), 0, np.zeros(n, dtype=np.int32),
                             np.zeros(0, dtype=np.int32), np.zeros(0))
        self._check(st, "addRows")

    def add_columns(self, cost: Sequence[float], starts: Sequence[int], index: Sequence[int],
                    value: Sequence[float]) -> None:
        """Append columns in compressed sparse column form (as :meth:`LPSolver.add_columns`)."""
        n = len(cost)
        st = self._h.addCols(  # type: ignore[attr-defined]
            n, np.asarray(cost, dtype=np.float64), np.zeros(n), np.full(n, self._hs.kHighsInf),
            len(index), np.asarray(starts, dtype=np.int32), np.asarray(index, dtype=np.int32),
            np.asarray(value, dtype=np.float64))
        self._check(st, "addCols")
        self.n_cols += n
        if self._masks is not None:
            if any(x != 1.0 for x in value):
                self._masks = None  # not a set partitioning column
                return
            ends = [*starts[1:], len(index)] if n else []
            masks = []
            for a, b in zip(starts, ends, strict=True):
                mask = 0
                for r in index[a:b]:
                    mask |= 1 << int(r)
                if not mask or mask.bit_count() != b - a:
                    self._masks = None  # an empty column, or a row twice
                    return
                masks.append(mask)
            self._masks += masks
            self._costs += [float(c) for c in cost]

    def _check(self, status: object, what: str) -> None:
        if status == self._hs.HighsStatus.kError:
            raise SolverError(f"HiGHS {what} failed")

    def solve_lp(self, time_limit_s: float) -> LPOutcome:
        """Re-solve the LP relaxation from the last basis, within ``time_limit_s`` seconds
        of wall time; a non-optimal status comes back as ``ok=False``, not as an error."""
        h = self._h
        # HiGHS's run clock accumulates over runs of one object: the limit is absolute
        h.setOptionValue("time_limit", float(h.getRunTime() + max(time_limit_s, 1e-3)))  # type: ignore[attr-defined]
        h.run()  # type: ignore[attr-defined]
        status = h.getModelStatus()  # type: ignore[attr-defined]
        iterations = int(_info(h, "simplex_iteration_count"))
        if status != self._hs.HighsModelStatus.kOptimal:
            return LPOutcome(False, math.nan, [], [], iterations,
                             h.modelStatusToString(status))  # type: ignore[attr-defined]
        sol = h.getSolution()  # type: ignore[attr-defined]
        return LPOutcome(True, float(_info(h, "objective_function_value")),
                         list(sol.col_value), list(sol.row_dual), iterations)

    def solve_mip(self, time_limit_s: float, start: Sequence[float] | None) -> MIPOutcome:
        """Solve the model as a MIP (every column integer) from ``start``.

        HiGHS's reported objective is never trusted on its own: it is compared with
        ``col_cost . col_value`` of the returned solution. With ``setSolution`` and presolve,
        highspy 1.16 can misprice the start and stop at it, reporting "Optimal" with an
        objective its own solution does not have. On such a mismatch the MIP is solved again
        with presolve off (same start, the remaining time); if that is still inconsistent the
        better solution comes back as "time_limit" (not proven optimal). The message then
        says "objective mismatch" and :attr:`objective_mismatches` counts it. The objective
        returned is always the recomputed one.
        """
        alone = self._unique_optimum()
        if alone is not None:
            self.enumerated += 1
            values = [0.0] * self.n_cols
            for j in alone:
                values[j] = 1.0
            return MIPOutcome("optimal", float(np.asarray(self._costs) @ np.asarray(values)),
                              values, "optimal: the unique optimum, by enumeration")
        lp = self._h.getLp()  # type: ignore[attr-defined]
        cost = np.asarray(lp.col_cost_, dtype=np.float64)
        limit = max(float(time_limit_s), 1e-3)
        t_begin = time.monotonic()
        out, reported = self._run_mip(lp, cost, limit, start, presolve=True)
        if out.col_value is None or not objective_mismatch(reported, out.objective):
            return out
        self.objective_mismatches += 1
        note = (f"objective mismatch: HiGHS reported {reported:.10g} ({out.message}) but its "
                f"solution costs {out.objective:.10g}")
        log.info("final MIP: %s; re-solving with presolve off", note)
        remaining = max(limit - (time.monotonic() - t_begin), 1e-3)
        retry, reported2 = self._run_mip(lp, cost, remaining, start, presolve=False)
        if retry.col_value is not None and not objective_mismatch(reported2, retry.objective):
            if retry.status == "optimal" or retry.objective <= out.objective:
                return MIPOutcome(retry.status, retry.objective, retry.col_value,
                                  f"{note}; re-solved with presolve off: {retry.message}")
            return MIPOutcome("time_limit", out.objective, out.col_value,
                              f"{note}; presolve off found no better solution "
                              f"({retry.message}): not proven optimal")
        better = retry.col_value is not None and retry.objective < out.objective
        best = retry if better else out
        log.warning("final MIP: objective still inconsistent with presolve off; "
                    "returned as not proven optimal")
        return MIPOutcome("time_limit", best.objective, best.col_value,
                          f"{note}; still inconsistent with presolve off ({retry.message}): "
                          "not proven optimal")

    def _unique_optimum(self) -> list[int] | None:
        """The columns of the model's optimal integer solution when it is the only one
        within ten times the MIP gaps of the optimum (:func:`unique_partition`, at most
        :attr:`enumeration_nodes` nodes); else None. HiGHS's answer is then necessarily
        this one: any solution it reports optimal lies within its gaps of the optimum."""
        masks, costs = self._masks, self._costs
        if masks is None or not self.enumeration_nodes or len(masks) != self.n_cols:
            return None
        return unique_partition(
            masks, costs, self._n_rows, self.enumeration_nodes,
            lambda z: 10.0 * (self.mip_abs_gap + self.mip_rel_gap * max(1.0, abs(z))))

    def _run_mip(self, lp: object, cost: np.ndarray, time_limit_s: float,
                 start: Sequence[float] | None, *, presolve: bool) -> tuple[MIPOutcome, float]:
        """One MIP run on a fresh copy of ``lp``: the outcome, with the objective recomputed
        from the solution, and the objective HiGHS reported."""
        m = _new_highs()
        try:
            return self._run_mip_on(m, lp, cost, time_limit_s, start, presolve=presolve)
        finally:
            _release_highs(m)

    def _run_mip_on(self, m: object, lp: object, cost: np.ndarray, time_limit_s: float,
                    start: Sequence[float] | None, *, presolve: bool,
                    ) -> tuple[MIPOutcome, float]:
        hs = self._hs
        m.passModel(lp)  # type: ignore[attr-defined]
        n = self.n_cols
        m.changeColsIntegrality(  # type: ignore[attr-defined]
            n, np.arange(n, dtype=np.int32),
            np.full(n, int(hs.HighsVarType.kInteger), dtype=np.uint8))
        # the run clock of a reused object goes on from its earlier runs: the limit is absolute
        limit = float(m.getRunTime()) + max(float(time_limit_s), 1e-3)  # type: ignore[attr-defined]
        for name, value in (("time_limit", limit),
                            ("mip_rel_gap", self.mip_rel_gap), ("mip_abs_gap", self.mip_abs_gap),
                            ("presolve", "on" if presolve else "off")):
            m.setOptionValue(name, value)  # type: ignore[attr-defined]
        if start is not None:
            m.setSolution(n, np.arange(n, dtype=np.int32), np.asarray(start, dtype=np.float64))  # type: ignore[attr-defined]
        m.run()  # type: ignore[attr-defined]
        status = m.getModelStatus()  # type: ignore[attr-defined]
        text = m.modelStatusToString(status)  # type: ignore[attr-defined]
        has_sol = (int(_info(m, "primal_solution_status"))
                   == int(hs.SolutionStatus.kSolutionStatusFeasible))
        if status == hs.HighsModelStatus.kOptimal:
            kind = "optimal"
        elif has_sol and status in (hs.HighsModelStatus.kTimeLimit,
                                    hs.HighsModelStatus.kIterationLimit,
                                    hs.HighsModelStatus.kSolutionLimit,
                                    hs.HighsModelStatus.kInterrupt):
            kind = "time_limit"
        else:
            return MIPOutcome("failed", math.nan, None, text), math.nan
        values = np.asarray(m.getSolution().col_value, dtype=np.float64)  # type: ignore[attr-defined]
        if values.shape != cost.shape:
            return MIPOutcome("failed", math.nan, None, f"{text}; wrong solution shape"), math.nan
        return (MIPOutcome(kind, float(cost @ values), values.tolist(), text),
                float(_info(m, "objective_function_value")))


@dataclass(frozen=True)
class Selection:
    """An integer solution of the master: one column per vehicle."""

    chosen: dict[int, Column]  # vid -> column
    objective: float
    unserved: tuple[int, ...]


class MasterProblem:
    """Model 1 for one epoch: rows for ``pending`` and ``vids``, columns added over time.

    With re-assignment, the ``movable`` requests (assigned, not yet picked up, allowed to
    change vehicle) get a row each too, between the request and the vehicle rows, with no
    unserved column: each must be covered by exactly one chosen route.
    """

    def __init__(self, pending: Sequence[int], vids: Sequence[int], penalties: Sequence[float],
                 solver: LPSolver, movable: Sequence[int] = (),
                 rank: dict[int, int] | None = None) -> None:
        self.pending = [int(n) for n in pending]
        self.movable = [int(n) for n in movable]
        self.vids = [int(v) for v in vids]
        self.penalty = {n: float(g) for n, g in zip(self.pending, penalties, strict=True)}
        self.req_row = {n: k for k, n in enumerate([*self.pending, *self.movable])}
        if len(self.req_row) != len(self.pending) + len(self.movable):
            raise ValueError("a request is both pending and movable")
        self.veh_row = {v: len(self.req_row) + k for k, v in enumerate(self.vids)}
        # ties between vehicles go to the earlier one in ``vids`` (docs/design.md §5, "ties
        # between vehicles"): each request a route covers costs TIE_S x the vehicle's rank
        # (a part of a decomposed master keeps the ranks of the whole: ``rank``)
        self.rank = {v: k for k, v in enumerate(self.vids)} if rank is None else {
            v: rank[v] for v in self.vids}
        self.solver = solver
        self.columns: list[Column] = []
        self.keys: set[tuple[int, tuple[int, ...]]] = set()
        self.lp_iterations = 0
        n_rows = len(self.req_row) + len(self.vids)
        solver.add_rows([1.0] * n_rows, [1.0] * n_rows)
        P = len(self.pending)
        solver.add_columns([self.penalty[n] for n in self.pending], list(range(P)),
                           list(range(P)), [1.0] * P)

    @property
    def n_x(self) -> int:
        """The number of unserved columns ``x_n`` (one per pending request); the route columns
        follow them."""
        return len(self.pending)

    def add(self, columns: Sequence[Column]) -> int:
        """Append the columns not already in the model; returns how many were new."""
        new = [c for c in columns if (c.vid, c.codes) not in self.keys]
        if not new:
            return 0
        cost: list[float] = []
        starts: list[int] = []
        index: list[int] = []
        for c in new:
            self.keys.add((c.vid, c.codes))
            cost.append(self.objective_cost(c))
            starts.append(len(index))
            index.extend(self.req_row[n] for n in c.requests)
            index.append(self.veh_row[c.vid])
        self.solver.add_columns(cost, starts, index, [1.0] * len(index))
        self.columns.extend(new)
        return len(new)

    def solve_lp(self, time_limit_s: float) -> tuple[float, dict[int, float], dict[int, float],
                                                     list[float]]:
        """Solve the LP relaxation: objective, ``pi_n``, ``mu_v`` and the route values."""
        out = self.solver.solve_lp(time_limit_s)
        self.lp_iterations += out.iterations
        n_cols = self.n_x + len(self.columns)
        n_rows = len(self.req_row) + len(self.vids)
        if not out.ok:
            raise SolverError(f"LP not solved: {out.message}")
        if len(out.col_value) != n_cols or len(out.row_dual) != n_rows or not all(
                math.isfinite(x) for x in out.row_dual):
            raise SolverError("LP solution has the wrong shape or non-finite duals")
        pi = {n: out.row_dual[k] for n, k in self.req_row.items()}
        mu = {v: out.row_dual[k] for v, k in self.veh_row.items()}
        return out.objective, pi, mu, out.col_value[self.n_x:]

    def start_vector(self, sel: Selection) -> list[float]:
        """``sel`` as a MIP start: one 0/1 value per column (``x_n`` first, then the routes)."""
        chosen = {(c.vid, c.codes) for c in sel.chosen.values()}
        x = [1.0 if n in sel.unserved else 0.0 for n in self.pending]
        return x + [1.0 if (c.vid, c.codes) in chosen else 0.0 for c in self.columns]

    def solve_mip(self, time_limit_s: float, start: Selection | None) -> tuple[str, Selection]:
        """Solve the master over the generated columns as a MIP; raises SolverError when no
        valid integer solution comes back."""
        vec = None if start is None else self.start_vector(start)
        out = self.solver.solve_mip(time_limit_s, vec)
        if out.col_value is None or out.status == "failed":
            raise SolverError(f"MIP not solved: {out.message}")
        if len(out.col_value) != self.n_x + len(self.columns):
            raise SolverError("MIP solution has the wrong shape")
        values = out.col_value[self.n_x:]
        chosen: dict[int, Column] = {}
        for c, y in zip(self.columns, values, strict=True):
            if y > 0.5:
                if c.vid in chosen:
                    raise SolverError(f"MIP chose two routes for vehicle {c.vid}")
                chosen[c.vid] = c
        sel = self.selection(chosen)
        status = out.status
        # whatever the backend: the objective it reports must be the chosen columns'
        ties = sum(self.tie_cost(c) for c in sel.chosen.values())
        if objective_mismatch(out.objective - ties, sel.objective):
            log.warning("final MIP: the solver reports objective %.10g but the chosen routes "
                        "and penalties cost %.10g; not proven optimal (%s)",
                        out.objective, sel.objective, out.message)
            if status == "optimal":
                status = "time_limit"
        return status, sel

    def components(self) -> list[tuple[list[int], list[int]]]:
        """The independent parts of the master: the connected components of the graph whose
        nodes are the vehicles and the requests and whose edges are the columns (a route
        joins its vehicle to every request it covers).

        Returns, per component with a vehicle, (its vehicles, its requests: pending and
        movable), in the order of the first vehicle of each; requests no column covers
        belong to none (they can only stay unserved).
        """
        parent = list(range(len(self.req_row) + len(self.vids)))

        def find(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        for c in self.columns:
            root = find(self.veh_row[c.vid])
            for n in c.requests:
                other = find(self.req_row[n])
                if other != root:
                    parent[other] = root
        parts: dict[int, tuple[list[int], list[int]]] = {}
        for v in self.vids:
            parts.setdefault(find(self.veh_row[v]), ([], []))[0].append(v)
        for n, row in self.req_row.items():
            part = parts.get(find(row))
            if part is not None:
                part[1].append(n)
        return list(parts.values())

    def solve_mip_by_components(self, time_limit_s: float, start: Selection | None,
                                solver_factory: Callable[[], LPSolver],
                                ) -> tuple[str, Selection, int]:
        """Solve the master as a MIP one independent part at a time (:meth:`components`).

        The parts share no row, so the sum of their optima is the optimum of the whole and
        their optimal selections together are an optimal selection of the whole (the same
        objective; among equally cheap selections it may choose another). Each part is a
        master of its own on ``solver_factory()``, with the whole's columns in their order,
        its ranks (so the same tie-breaking costs) and ``start`` restricted to it; a part
        with one vehicle is solved by enumerating its columns (exact, and no solver call:
        most parts of a large fleet are one vehicle with its own requests). The parts run
        one after the other within ``time_limit_s`` in all. Returns (status: "optimal" when
        every part is, else "time_limit"; the selection; the number of parts).
        """
        t_end = time.monotonic() + time_limit_s
        parts = self.components()
        by_vid: dict[int, list[Column]] = {v: [] for v in self.vids}
        position = {id(c): k for k, c in enumerate(self.columns)}
        for c in self.columns:
            by_vid[c.vid].append(c)
        movable = set(self.movable)
        chosen: dict[int, Column] = {}
        status = "optimal"
        for vids, requests in parts:
            if len(vids) == 1:  # one vehicle: its cheapest column, by enumeration
                chosen[vids[0]] = self._cheapest_alone(vids[0], requests, by_vid[vids[0]])
                continue
            pend = [n for n in requests if n not in movable]
            sub = MasterProblem(pend, vids, [self.penalty[n] for n in pend], solver_factory(),
                                [n for n in requests if n in movable], rank=self.rank)
            cols = sorted((c for v in vids for c in by_vid[v]),
                          key=lambda c: position[id(c)])
            sub.add(cols)
            sub_start = None if start is None else sub.selection(
                {v: start.chosen[v] for v in vids})
            left = max(t_end - time.monotonic(), 1e-3)
            part_status, sel = sub.solve_mip(left, sub_start)
            if part_status != "optimal":
                status = "time_limit"
            chosen.update(sel.chosen)
        return status, self.selection(chosen), len(parts)

    def _cheapest_alone(self, vid: int, requests: Sequence[int],
                        columns: Sequence[Column]) -> Column:
        """The optimum of a part with one vehicle: of its columns that cover every movable
        request of the part, the one whose cost (tie-breaking term included) plus the
        penalties of the part's pending requests it leaves is least; the first of equals."""
        movable = [n for n in requests if n in set(self.movable)]
        pending = [n for n in requests if n in self.penalty]
        best: tuple[float, Column] | None = None
        for c in columns:
            covered = set(c.requests)
            if not all(n in covered for n in movable):
                continue
            value = self.objective_cost(c) + sum(self.penalty[n] for n in pending
                                                 if n not in covered)
            if best is None or value < best[0]:
                best = (value, c)
        if best is None:
            raise SolverError(f"vehicle {vid}: no column covers its movable requests")
        return best[1]

    def selection(self, chosen: dict[int, Column]) -> Selection:
        """Check that ``chosen`` is an integer solution and price it."""
        missing = [v for v in self.vids if v not in chosen]
        if missing:
            raise SolverError(f"no route chosen for vehicle {missing[0]}")
        covered: set[int] = set()
        for v in self.vids:
            for n in chosen[v].requests:
                if n in covered:
                    raise SolverError(f"request {n} served twice")
                covered.add(n)
        lost = [n for n in self.movable if n not in covered]
        if lost:
            raise SolverError(f"assigned request {lost[0]} left without a vehicle")
        unserved = tuple(n for n in self.pending if n not in covered)
        obj = sum(chosen[v].cost for v in self.vids) + sum(self.penalty[n] for n in unserved)
        return Selection({v: chosen[v] for v in self.vids}, obj, unserved)

    def objective_cost(self, c: Column) -> float:
        """The column's coefficient in the master: its cost plus the tie-breaking term."""
        return c.cost + self.tie_cost(c)

    def tie_cost(self, c: Column) -> float:
        """The tie-breaking term of a column (not part of any reported objective)."""
        return TIE_S * self.rank[c.vid] * len(c.requests)

    def greedy(self, base: dict[int, Column]) -> Selection:
        """A quick integer solution from the columns: starting from ``base`` (one column per
        vehicle), take routes by decreasing saving while they stay disjoint."""
        best = self.selection(base)
        by_vid: dict[int, list[Column]] = {v: [] for v in self.vids}
        for c in self.columns:  # one pass, in generation order (not vehicles x columns)
            if c.vid in by_vid:
                by_vid[c.vid].append(c)
        chosen = dict(base)
        taken: set[int] = set()
        scored = []
        movable = set(self.movable)
        for v in self.vids:
            own = {n for n in base[v].requests if n in movable}
            for c in by_vid[v]:
                if {n for n in c.requests if n in movable} != own:
                    continue  # moving assigned requests needs two routes to change at once
                saving = sum(self.penalty.get(n, 0.0) for n in c.requests) \
                    - (c.cost - base[v].cost)
                if saving > 1e-9:
                    scored.append((-saving, v, c.codes, c))
        scored.sort(key=lambda s: (s[0], s[1], s[2]))
        done: set[int] = set()
        for _, v, _, c in scored:
            if v in done or any(n in taken for n in c.requests):
                continue
            chosen[v] = c
            done.add(v)
            taken.update(c.requests)
        sel = self.selection(chosen)
        return sel if sel.objective < best.objective - 1e-9 else best


def unique_partition(masks: Sequence[int], costs: Sequence[float], n_rows: int,
                     node_limit: int, margin: Callable[[float], float]) -> list[int] | None:
    """The cheapest set of columns that covers each of ``n_rows`` rows exactly once, when
    every other such set costs more than ``margin(optimum)`` above it; None when another
    comes that close, none exists, a cost is negative, or the search needs more than
    ``node_limit`` nodes.

    Column ``j`` covers the rows of the bit mask ``masks[j]`` at ``costs[j]``. Depth first:
    the uncovered row with the fewest columns first (a fixed order), cheapest column first;
    a node is cut when its cost plus a lower bound on covering the rows left (each row's
    least cost per row covered, summed) exceeds the best found by more than the margin, so
    every set within the margin of the optimum is visited.
    """
    if n_rows == 0 or any(not c >= 0.0 for c in costs) or any(m == 0 for m in masks):
        return None
    by_row: list[list[int]] = [[] for _ in range(n_rows)]
    for j, m in enumerate(masks):
        while m:
            low = m & -m  # the lowest row of the column left
            by_row[low.bit_length() - 1].append(j)
            m ^= low
    if any(not cols for cols in by_row):
        return None  # infeasible
    search = _PartitionSearch(masks, costs, by_row, node_limit, margin)
    if not search.run(0, 0.0, 0) or not math.isfinite(search.best[0]):
        return None
    if search.best[1] <= search.best[0] + margin(search.best[0]):
        return None  # another set within the margin
    return sorted(search.best_cols)


class _PartitionSearch:
    """The depth-first search of :func:`unique_partition`."""

    def __init__(self, masks: Sequence[int], costs: Sequence[float], by_row: list[list[int]],
                 node_limit: int, margin: Callable[[float], float]) -> None:
        n_rows = len(by_row)
        self.masks, self.costs, self.margin = masks, costs, margin
        self.share = [min(costs[j] / masks[j].bit_count() for j in cols) for cols in by_row]
        self.order = sorted(range(n_rows), key=lambda r: (len(by_row[r]), r))
        self.by_row = [sorted(cols, key=lambda j: (costs[j], j)) for cols in by_row]
        self.full = (1 << n_rows) - 1
        self.nodes_left = node_limit
        self.best = [math.inf, math.inf]  # the best and the second best cost found
        # the best plus its margin: a node above it is cut (updated with the best)
        self.limit = self.best[0] + margin(self.best[0])
        self.best_cols: list[int] = []
        self.chosen: list[int] = []
        # the lower bound on covering the rows a mask leaves, per mask met
        self.left: dict[int, float] = {}

    def run(self, covered: int, value: float, k: int) -> bool:
        """Search below a node; False once the node limit is reached."""
        self.nodes_left -= 1
        if self.nodes_left < 0:
            return False
        best = self.best
        if covered == self.full:
            if value < best[0]:
                best[1], best[0] = best[0], value
                self.limit = value + self.margin(value)
                self.best_cols = list(self.chosen)
            elif value < best[1]:
                best[1] = value
            return True
        order, masks, lefts = self.order, self.masks, self.left
        while covered >> order[k] & 1:
            k += 1
        for j in self.by_row[order[k]]:
            if masks[j] & covered:
                continue
            after = covered | masks[j]
            z = value + self.costs[j]
            left = lefts.get(after)
            if left is None:
                left = lefts[after] = self._left(after)
            if z + left > self.limit:
                continue
            self.chosen.append(j)
            ok = self.run(after, z, k + 1)
            self.chosen.pop()
            if not ok:
                return False
        return True

    def _left(self, after: int) -> float:
        """The lower bound on covering the rows ``after`` leaves: their least costs per row
        covered, summed lowest row first (the same sum, in the same order, as over every
        row skipping the covered ones)."""
        share = self.share
        rest = self.full & ~after
        left = 0.0
        while rest:
            low = rest & -rest
            left += share[low.bit_length() - 1]
            rest ^= low
        return left
