"""CPU time of two parts of a sweep's runs on recorded inputs: the audit and the master's
HiGHS solver, so that two versions of the code are compared on the same work whatever
else the machine runs.

    python benchmarks/bench_run_parts.py record FILE [--every 20] [--data DIR]
    python benchmarks/bench_run_parts.py time FILE [--repeat 5] [--data DIR]

``record`` simulates every K-th run of the paper grid and keeps, per run, the audit's
inputs (the run's tables and what was simulated) and every ``HighsSolver`` call sequence
of its epochs (rows, columns, LP and MIP solves with their arguments), pickled to FILE.
``time`` runs those audits and replays those call sequences ``--repeat`` times in this
process and prints the best and the median CPU time (``time.process_time``) of each, and
a digest of every result (the violations; every LP and MIP outcome): equal digests mean
the two versions computed the same. Run ``time`` once per version (e.g. with
``PYTHONPATH=OTHER/src``) on the same FILE, alternating, back to back.
"""

from __future__ import annotations

import argparse
import hashlib
import pickle
import time
from pathlib import Path
from typing import Any

from microtransit.dispatch import master
from microtransit.experiments import paper_grid
from microtransit.experiments.sweep import RUN_INPUTS


def record(out: Path, every: int, data: str | None) -> None:
    """Simulate every ``every``-th run of the paper grid; pickle its parts' inputs to ``out``."""
    import microtransit.sim.run as run

    audits: list[Any] = []
    solvers: list[list[Any]] = []
    audit_run = run.audit_run
    highs_init = master.HighsSolver.__init__

    def audit(zone: Any, trips: Any, legs: Any, **kw: Any) -> list[str]:
        audits.append((trips, legs, {k: v for k, v in kw.items() if k != "demand"}))
        return audit_run(zone, trips, legs, **kw)

    def init(self: Any, *args: Any, **kw: Any) -> None:
        highs_init(self, *args, **kw)
        self._calls = [("init", args, kw)]
        solvers.append(self._calls)

    def recorded(name: str) -> Any:
        method = getattr(master.HighsSolver, name)

        def call(self: Any, *args: Any) -> Any:
            self._calls.append((name, tuple(list(a) if isinstance(a, list | tuple) else a
                                            for a in args)))
            return method(self, *args)
        return call

    run.audit_run = audit  # type: ignore[assignment]
    master.HighsSolver.__init__ = init  # type: ignore[method-assign]
    for name in ("add_rows", "add_columns", "solve_lp", "solve_mip"):
        setattr(master.HighsSolver, name, recorded(name))
    grid = paper_grid(10)[::every]
    for s in grid:
        zone = RUN_INPUTS.zone("bench", s, data)
        run.run_scenario(s, zone=zone, demand=RUN_INPUTS.demand("bench", s, zone, data))
    with open(out, "wb") as fh:
        pickle.dump({"scenarios": grid, "audits": audits, "solvers": solvers}, fh)
    print(f"{len(grid)} runs, {len(audits)} audits, {len(solvers)} solvers -> {out}")


def _stats(times: list[float]) -> str:
    times = sorted(times)
    return f"best {times[0]:.3f} s, median {times[len(times) // 2]:.3f} s"


def time_parts(path: Path, repeat: int, data: str | None) -> None:
    """Time the recorded audits and solver sequences in this process's code."""
    from microtransit.audit import audit_run

    with open(path, "rb") as fh:
        rec = pickle.load(fh)
    cases = []
    for s, (trips, legs, kw) in zip(rec["scenarios"], rec["audits"], strict=True):
        zone = RUN_INPUTS.zone("bench", s, data)
        cases.append((zone, trips, legs, {**kw, "demand": RUN_INPUTS.demand("bench", s, zone,
                                                                            data)}))
    for zone, trips, legs, kw in cases:  # the zones' path caches, as in a sweep's worker
        audit_run(zone, trips, legs, **kw)
    audit_times, solver_times = [], []
    for _ in range(repeat):
        t0 = time.process_time()
        found = [audit_run(zone, trips, legs, **kw) for zone, trips, legs, kw in cases]
        audit_times.append(time.process_time() - t0)
        t0 = time.process_time()
        outcomes = _replay(rec["solvers"])
        solver_times.append(time.process_time() - t0)
    audit_digest = hashlib.sha256(repr(found).encode()).hexdigest()[:16]
    solver_digest = hashlib.sha256(repr(outcomes).encode()).hexdigest()[:16]
    print(f"audit of {len(cases)} runs: {_stats(audit_times)}, digest {audit_digest}")
    print(f"{len(rec['solvers'])} HighsSolver sequences: {_stats(solver_times)}, "
          f"digest {solver_digest}")


def _replay(solvers: list[list[Any]]) -> list[Any]:
    out: list[Any] = []
    for calls in solvers:
        _, args, kw = calls[0]
        s = master.HighsSolver(*args, **kw)
        for name, call_args in calls[1:]:
            result = getattr(s, name)(*call_args)
            if name.startswith("solve"):
                out.append(repr(result))
        out.append((s.enumerated, s.objective_mismatches))
        del s  # its HiGHS object goes back to the idle ones, as in a run
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("what", choices=("record", "time"))
    ap.add_argument("file", type=Path)
    ap.add_argument("--every", type=int, default=20, help="every K-th run of the grid")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--data", default=None)
    args = ap.parse_args()
    if args.what == "record":
        record(args.file, args.every, args.data)
    else:
        time_parts(args.file, args.repeat, args.data)


if __name__ == "__main__":
    main()
