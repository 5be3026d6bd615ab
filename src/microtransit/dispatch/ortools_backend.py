"""The master problem's :class:`LPSolver` on OR-Tools (optional extra ``microtransit[ortools]``).

The LP relaxation runs on GLOP through ``pywraplp``. Columns are appended to the same
``MPSolver`` after each pricing round, and GLOP re-solves from its last basis (presolve is
off so that the basis survives). Duals are ``constraint.dual_value()``: for a minimisation
GLOP's reduced cost is ``c - A^T y``, the same convention as HiGHS's ``row_dual``.

The final MIP is a separate ``MPSolver`` (SCIP by default, or CBC) built from the same
rows and columns, every column integer, with the best known integer solution as a hint.
CBC ignores hints through ``pywraplp``, so when the MIP solver returns no incumbent (or a
worse one) at the time limit, the start itself is returned as the time-out incumbent, as
HiGHS's ``setSolution`` would give.

``ortools`` is imported inside :class:`OrToolsSolver`, so the package works without it.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from typing import Any

from microtransit.dispatch.master import (
    HighsSolver,
    LPOutcome,
    LPSolver,
    MIPOutcome,
    objective_mismatch,
)
from microtransit.errors import InputError, SolverError

log = logging.getLogger("microtransit")

_INSTALL = "pip install 'microtransit[ortools]'"
_FEAS_TOL = 1e-6


def _pywraplp() -> Any:
    try:
        from ortools.linear_solver import pywraplp
    except ImportError as exc:
        raise SolverError(f"OR-Tools is not installed ({_INSTALL})") from exc
    return pywraplp


def _ms(seconds: float) -> int:
    return max(1, math.ceil(max(float(seconds), 1e-3) * 1000.0))


class OrToolsSolver:
    """:class:`LPSolver` on OR-Tools ``pywraplp``: GLOP for the LP, SCIP or CBC for the MIP.

    Parameters
    ----------
    mip_solver
        ``"SCIP"`` (default; uses the start as a hint) or ``"CBC"``.
    mip_rel_gap, mip_abs_gap
        Optimality gaps of the MIP (the absolute gap is passed to SCIP only).
    """

    def __init__(self, *, mip_solver: str = "SCIP", mip_rel_gap: float = 1e-6,
                 mip_abs_gap: float = 1e-6) -> None:
        self._pw = _pywraplp()
        if mip_solver not in ("SCIP", "CBC"):
            raise SolverError(f"unknown OR-Tools MIP solver {mip_solver!r} (SCIP or CBC)")
        self.mip_solver = mip_solver
        self.mip_rel_gap = mip_rel_gap
        self.mip_abs_gap = mip_abs_gap
        self._lp = self._new("GLOP")
        self._rows: list[Any] = []
        self._bounds: list[tuple[float, float]] = []
        self._vars: list[Any] = []
        # the columns as given, to build the MIP and to check a start vector
        self._cost: list[float] = []
        self._entries: list[list[tuple[int, float]]] = []
        self.n_cols = 0

    def _new(self, kind: str) -> Any:
        s = self._pw.Solver.CreateSolver(kind)
        if s is None:
            raise SolverError(f"OR-Tools solver {kind} is not available")
        s.SuppressOutput()
        s.SetNumThreads(1)  # deterministic, and the machine's cores belong to the simulation
        return s

    def add_rows(self, lower: Sequence[float], upper: Sequence[float]) -> None:
        """Append rows ``lower <= a x <= upper`` to the GLOP model (bounds kept for the MIP)."""
        for lo, up in zip(lower, upper, strict=True):
            self._rows.append(self._lp.RowConstraint(float(lo), float(up), ""))
            self._bounds.append((float(lo), float(up)))

    def add_columns(self, cost: Sequence[float], starts: Sequence[int], index: Sequence[int],
                    value: Sequence[float]) -> None:
        """Append columns in compressed sparse column form (as :meth:`LPSolver.add_columns`),
        kept for the MIP too; raises SolverError for a row that does not exist."""
        n = len(cost)
        if len(starts) != n:
            raise SolverError("OR-Tools add_columns: starts and cost differ in length")
        objective = self._lp.Objective()
        inf = self._lp.infinity()
        for j in range(n):
            end = starts[j + 1] if j + 1 < n else len(index)
            entries = [(int(index[k]), float(value[k])) for k in range(starts[j], end)]
            var = self._lp.NumVar(0.0, inf, "")
            objective.SetCoefficient(var, float(cost[j]))
            for i, a in entries:
                if not 0 <= i < len(self._rows):
                    raise SolverError(f"OR-Tools add_columns: row {i} does not exist")
                self._rows[i].SetCoefficient(var, a)
            self._vars.append(var)
            self._cost.append(float(cost[j]))
            self._entries.append(entries)
        objective.SetMinimization()
        self.n_cols += n

    def solve_lp(self, time_limit_s: float) -> LPOutcome:
        """Re-solve on GLOP from its last basis (presolve off, incremental), within
        ``time_limit_s`` seconds rounded up to whole milliseconds."""
        pw, lp = self._pw, self._lp
        lp.SetTimeLimit(_ms(time_limit_s))
        prm = pw.MPSolverParameters()
        # presolve would rebuild the problem each time; without it GLOP keeps its basis
        prm.SetIntegerParam(prm.PRESOLVE, prm.PRESOLVE_OFF)
        prm.SetIntegerParam(prm.INCREMENTALITY, prm.INCREMENTALITY_ON)
        status = lp.Solve(prm)
        iterations = int(lp.iterations())
        if status != pw.Solver.OPTIMAL:
            return LPOutcome(False, math.nan, [], [], iterations, _status_text(pw, status))
        return LPOutcome(True, float(lp.Objective().Value()),
                         [float(v.solution_value()) for v in self._vars],
                         [float(c.dual_value()) for c in self._rows], iterations)

    def solve_mip(self, time_limit_s: float, start: Sequence[float] | None) -> MIPOutcome:
        """Solve a fresh SCIP or CBC model of the same rows and columns, every column
        integer, within ``time_limit_s`` seconds.

        A feasible ``start`` is a hint; when the solver returns nothing better by the time
        limit, the start itself comes back as the "time_limit" incumbent (CBC ignores hints).
        The objective is recomputed from the solution (:class:`MIPOutcome`).
        """
        pw = self._pw
        m = self._new(self.mip_solver)
        inf = m.infinity()
        rows = [m.RowConstraint(lo, up, "") for lo, up in self._bounds]
        xs = [m.IntVar(0.0, inf, "") for _ in range(self.n_cols)]
        objective = m.Objective()
        for x, c, entries in zip(xs, self._cost, self._entries, strict=True):
            objective.SetCoefficient(x, c)
            for i, a in entries:
                rows[i].SetCoefficient(x, a)
        objective.SetMinimization()
        start_obj = None
        if start is not None:
            if len(start) != self.n_cols:
                raise SolverError("MIP start has the wrong length")
            start_obj = self._check_start(start)
            if start_obj is not None:
                m.SetHint(xs, [float(s) for s in start])
        if self.mip_solver == "SCIP":
            m.SetSolverSpecificParametersAsString(
                f"limits/absgap = {self.mip_abs_gap!r}\nrandomization/randomseedshift = 0\n")
        m.SetTimeLimit(_ms(time_limit_s))
        prm = pw.MPSolverParameters()
        prm.SetDoubleParam(prm.RELATIVE_MIP_GAP, self.mip_rel_gap)
        status = m.Solve(prm)
        text = _status_text(pw, status)
        if status in (pw.Solver.OPTIMAL, pw.Solver.FEASIBLE):
            values = [float(x.solution_value()) for x in xs]
            # never trust the reported objective alone: recompute it from the solution
            obj = math.fsum(c * x for c, x in zip(self._cost, values, strict=True))
            reported = float(objective.Value())
            mismatch = objective_mismatch(reported, obj)
            if status == pw.Solver.OPTIMAL and not mismatch:
                return MIPOutcome("optimal", obj, values, text)
            if mismatch:
                text = (f"objective mismatch: {self.mip_solver} reported {reported:.10g} "
                        f"({text}) but its solution costs {obj:.10g}: not proven optimal")
                log.warning("final MIP: %s", text)
            if start_obj is None or obj <= start_obj + 1e-9:
                return MIPOutcome("time_limit", obj, values, text)
        if start_obj is not None and status in (pw.Solver.OPTIMAL, pw.Solver.FEASIBLE,
                                                pw.Solver.NOT_SOLVED):
            # no (better) incumbent by the time limit: the start is one
            assert start is not None
            return MIPOutcome("time_limit", start_obj, [float(s) for s in start],
                              f"{text}; returned the start")
        return MIPOutcome("failed", math.nan, None, text)

    def _check_start(self, start: Sequence[float]) -> float | None:
        """The start's objective if it is integral, non-negative and satisfies every row."""
        act = [0.0] * len(self._rows)
        obj = 0.0
        for s, c, entries in zip(start, self._cost, self._entries, strict=True):
            s = float(s)
            if s < -_FEAS_TOL or abs(s - round(s)) > _FEAS_TOL:
                return None
            obj += c * s
            for i, a in entries:
                act[i] += a * s
        for a, (lo, up) in zip(act, self._bounds, strict=True):
            if a < lo - _FEAS_TOL or a > up + _FEAS_TOL:
                log.debug("OR-Tools MIP start violates a row; not used")
                return None
        return obj


def _status_text(pw: Any, status: int) -> str:
    names = {pw.Solver.OPTIMAL: "optimal", pw.Solver.FEASIBLE: "feasible",
             pw.Solver.INFEASIBLE: "infeasible", pw.Solver.UNBOUNDED: "unbounded",
             pw.Solver.ABNORMAL: "abnormal", pw.Solver.NOT_SOLVED: "not solved",
             pw.Solver.MODEL_INVALID: "model invalid"}
    return names.get(status, f"status {status}")


SOLVERS: dict[str, Callable[[], LPSolver]] = {"highs": HighsSolver, "ortools": OrToolsSolver}
"""The solver backends by name; each value makes an :class:`LPSolver`."""


def solver_factory(name: str) -> Callable[[], LPSolver]:
    """The factory of backend ``name`` (a key of :data:`SOLVERS`), for
    ``ColumnGenerationDispatcher(solver_factory=...)``.

    Raises :class:`~microtransit.errors.InputError` for an unknown name, or when the
    backend's package is not installed.
    """
    key = name.strip().lower()
    if key not in SOLVERS:
        raise InputError(f"unknown solver {name!r}; choose one of {', '.join(sorted(SOLVERS))}",
                         field="solver")
    if key == "ortools":
        try:
            _pywraplp()
        except SolverError as exc:
            raise InputError(f"solver 'ortools' needs OR-Tools: {_INSTALL}",
                             field="solver") from exc
    return SOLVERS[key]
