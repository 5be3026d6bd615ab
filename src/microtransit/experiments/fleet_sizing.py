"""Fleet planning: the smallest fleet per SFL that meets a service target (docs/experiments.md,
"Fleet planning").

The paper's grid (Sec. 4.2) answers "how do waits look with 3, 4 or 5 shuttles"; an agency
asks the inverse: how many shuttles does each functionality level need so that, say, the
95th percentile wait is at most 15 minutes, and what does each fleet cost per user at the
paper's hourly costs (Sec. 4.8)?

What "meets over N seeds" means
    Only SFL I is random (sampled driver response delays, docs/design.md §6); SFLs II-IV
    are deterministic and are run once (seed 0), as in the sweeps. With ``over="every"``
    (the default) a fleet meets the target when the KPI is within it on *every* one of the
    N seeds, i.e. the worst seed decides: an agency lives through single days, and a mean
    lets a bad day hide behind good ones. ``over="mean"`` uses the mean over seeds of the
    per-seed KPI (what the paper's tables report).

The search
    Per SFL: gallop from a start fleet (1, 2, 4, ... steps up while the target is missed,
    or down while it is met) until a missing fleet and a meeting fleet bracket the answer,
    then bisect. It assumes the KPI meets the target monotonically in the fleet (one more
    shuttle never breaks a met target). Waits fall with the fleet only roughly, not
    strictly, so the answer is guaranteed to be a fleet ``f`` that meets the target with
    ``f - 1`` evaluated and missing it (always evaluated unless ``f`` is 1); a still
    smaller fleet meeting it again would contradict the assumption and is not searched
    for. The first SFL starts at ``start``; the others start from its answer (the levels
    usually need similar fleets; from ``start`` again if it found none) and are searched
    side by side, so their runs share the executor. Every simulated (SFL, fleet, seed) is
    cached, and a rerun replacing an earlier plan directory (``--force``) reuses its runs
    whose scenario is unchanged.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import math
import re
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from microtransit.config import SFLS, Scenario, check_whole_day
from microtransit.errors import InputError
from microtransit.experiments.executors import Executor, SerialExecutor
from microtransit.experiments.grids import MAX_SEEDS, is_stochastic
from microtransit.experiments.store import scenario_hash
from microtransit.fleet import scale_groups
from microtransit.metrics.summary import cost_per_user, cost_per_user_cents
from microtransit.paper import DAILY_SERVICE_HOURS, HOURLY_COSTS
from microtransit.schema import rule_of

log = logging.getLogger("microtransit")

#: KPIs a target may bound: option name -> summary field (seconds).
METRICS: dict[str, str] = {
    "wait_p95": "wait_p95_s",
    "wait_mean": "wait_mean_s",
    "wait_max": "wait_max_s",
    "travel_p95": "travel_p95_s",
    "travel_mean": "travel_mean_s",
}
METRIC_LABELS = {"wait_p95": "p95 wait", "wait_mean": "mean wait", "wait_max": "max wait",
                 "travel_p95": "p95 travel", "travel_mean": "mean travel"}
#: The summary fields a plan keeps of every run.
RUN_FIELDS = ("requests", "users", *METRICS.values())
#: Kept with a run when its summary has it nonzero: a run that rejected requests (a
#: promise it could not give, a request no shift could serve) misses every target.
REJECTED_FIELD = "requests_rejected"
#: The paper's estimate of a six-seat minivan shuttle's hourly cost, $35 to $50 (Sec. 4.8).
PLAN_HOURLY: tuple[int, ...] = (35, 50)
#: The largest fleet a scenario may have (Scenario.fleet's bound): the plan's fleet bound.
MAX_FLEET = int(getattr(rule_of(Scenario, "fleet"), "hi", 0))
#: runs.json's layout: ``{"format": 2, "sha256": <of the runs' canonical JSON>, "runs":
#: {scenario hash: the RUN_FIELDS of its summary}}`` (1, the bare mapping, had no checksum).
CACHE_FORMAT = 2

RunSummary = Callable[[Scenario], Mapping[str, Any]]


@dataclass(frozen=True)
class Target:
    """A service target: ``metric`` at most ``minutes``, on every seed or on their mean."""

    metric: str = "wait_p95"
    minutes: float = 15.0
    over: Literal["every", "mean"] = "every"

    @property
    def metric_label(self) -> str:
        """The KPI in words (``"p95 wait"``)."""
        return METRIC_LABELS[self.metric]

    def __post_init__(self) -> None:
        if self.metric not in METRICS:
            raise ValueError(f"metric must be one of {', '.join(METRICS)}, not {self.metric!r}")
        if isinstance(self.minutes, bool) or not (
                isinstance(self.minutes, int | float) and math.isfinite(self.minutes)
                and self.minutes > 0):
            raise ValueError(f"the target must be a positive number of minutes, not "
                             f"{self.minutes!r}")
        if self.over not in ("every", "mean"):
            raise ValueError(f"over must be 'every' or 'mean', not {self.over!r}")

    @property
    def field(self) -> str:
        """The run summary field the metric is read from (seconds), e.g. ``wait_p95_s``."""
        return METRICS[self.metric]

    @property
    def label(self) -> str:
        """The target in words, e.g. ``p95 wait <= 15 min (on every seed)``."""
        agg = "on every seed" if self.over == "every" else "mean over seeds"
        return f"{METRIC_LABELS[self.metric]} <= {self.minutes:g} min ({agg})"

    def aggregate(self, values_s: Sequence[float]) -> float:
        """The seeds' KPI values (seconds) as one number: the worst, or the mean."""
        arr = np.asarray(values_s, dtype=float)
        return float(arr.max() if self.over == "every" else arr.mean())

    def meets(self, value_s: float) -> bool:
        """Whether an aggregated KPI (seconds) is within the target (NaN never is)."""
        return bool(value_s <= self.minutes * 60.0)


@dataclass(frozen=True)
class Evaluation:
    """One (SFL, fleet) over its seeds."""

    sfl: str
    fleet: int
    values_s: tuple[float, ...]  # the KPI per seed
    value_s: float  # aggregated by the target
    meets: bool
    users: float  # mean over seeds
    requests: int


class FleetSearch:
    """The smallest fleet in ``1..max_fleet`` that meets a target, assumed monotone.

    Call :meth:`next` for the fleet to evaluate (None when done) and :meth:`record` with
    whether it met the target. ``lo`` is the largest fleet known to miss (0: no shuttle at
    all, which misses by definition) and ``hi`` the smallest known to meet (None: none yet).
    """

    def __init__(self, start: int, max_fleet: int) -> None:
        if max_fleet < 1:
            raise ValueError("max_fleet must be at least 1")
        self.max_fleet = max_fleet
        self.start = min(max(start, 1), max_fleet)
        self.lo = 0
        self.hi: int | None = None
        self.probes: list[int] = []
        self._step = 1
        self._missed = False

    @property
    def done(self) -> bool:
        """Whether the search is over (no fleet left to evaluate)."""
        return self.next() is None

    @property
    def answer(self) -> int | None:
        """The fleet found, or None if not even ``max_fleet`` meets the target."""
        return self.hi if self.done else None

    def next(self) -> int | None:
        """The fleet to evaluate next, or None when done.

        First ``start``; then galloping (steps 1, 2, 4, ...) up from the largest miss until a
        fleet meets, or down from a meeting fleet until one misses; then bisection of
        ``(lo, hi)``. Done when ``hi - lo <= 1`` or ``max_fleet`` misses.
        """
        if not self.probes:
            return self.start
        if self.hi is None:  # gallop up
            return None if self.lo >= self.max_fleet else min(self.lo + self._step,
                                                               self.max_fleet)
        if self.hi - self.lo <= 1:
            return None
        if not self._missed:  # gallop down from a meeting fleet
            return max(self.hi - self._step, self.lo + 1)
        return (self.lo + self.hi) // 2

    def record(self, fleet: int, meets: bool) -> None:
        """Record whether ``fleet`` met the target; it must lie strictly inside ``(lo, hi)``
        (ValueError otherwise)."""
        if not (self.lo < fleet and (self.hi is None or fleet < self.hi)):
            raise ValueError(f"fleet {fleet} is outside the open bracket ({self.lo}, {self.hi})")
        galloping = self.hi is None or not self._missed
        self.probes.append(fleet)
        if meets:
            self.hi = fleet
        else:
            self.lo = fleet
            self._missed = True
        if galloping and len(self.probes) > 1:
            self._step *= 2


@dataclass
class SflPlan:
    """What the plan found for one SFL."""

    sfl: str
    fleet: int | None  # None: not met up to max_fleet
    evaluations: list[Evaluation]  # by fleet
    runs: int  # simulations this SFL needed (cached ones included)

    def at(self, fleet: int | None) -> Evaluation | None:
        """The evaluation of ``fleet`` (None when it was not evaluated)."""
        return next((e for e in self.evaluations if e.fleet == fleet), None)

    @property
    def found(self) -> Evaluation | None:
        """The evaluation of the fleet found (None when no fleet met the target)."""
        return self.at(self.fleet)

    @property
    def below(self) -> Evaluation | None:
        """The fleet one smaller than the answer (None when the answer is 1 or not found)."""
        return None if self.fleet is None else self.at(self.fleet - 1)

    def cost_per_user(self, hourly: float) -> float:
        """Dollars per user at ``hourly`` $/h for the fleet found (NaN when not found)."""
        found = self.found
        if self.fleet is None or found is None or not found.users > 0:
            return float("nan")
        if float(found.users).is_integer() and float(hourly).is_integer():
            return float(cost_per_user_cents(int(hourly), self.fleet, int(found.users)))
        return round(cost_per_user(hourly, self.fleet, found.users), 2)


@dataclass
class Plan:
    """The answer of :func:`plan_fleets` for every SFL asked about."""

    base: Scenario
    target: Target
    seeds: int
    max_fleet: int
    hourly: tuple[int, ...]
    sfls: list[SflPlan]
    simulated: int  # runs simulated by this call
    reused: int  # runs taken from an earlier plan
    wall_s: float
    runs: dict[str, dict[str, Any]] = field(default_factory=dict)  # summaries by scenario hash

    def table(self) -> pd.DataFrame:
        """One row per SFL: plan.csv (no timing, so equal inputs give an equal file)."""
        rows = []
        for p in self.sfls:
            found, below = p.found, p.below
            row: dict[str, Any] = {
                "sfl": p.sfl,
                "fleet": p.fleet,
                "met": p.fleet is not None,
                f"{self.target.metric}_min": _minutes(found),
                "fleet_below": None if p.fleet is None or p.fleet == 1 else p.fleet - 1,
                f"{self.target.metric}_below_min": _minutes(below),
                "users": None if found is None else found.users,
            }
            for h in self.hourly:
                row[f"cost_per_user_{h}"] = p.cost_per_user(h)
            row["fleets_evaluated"] = " ".join(str(e.fleet) for e in p.evaluations)
            row["runs"] = p.runs
            rows.append(row)
        return pd.DataFrame(rows)

    def evaluations_table(self) -> pd.DataFrame:
        """Every evaluated (SFL, fleet): its aggregated KPI and the per-seed values."""
        rows = [{"sfl": p.sfl, "fleet": e.fleet, f"{self.target.metric}_min": e.value_s / 60,
                 "meets": e.meets, "seed_values_min": " ".join(f"{v / 60:.3f}" for v in e.values_s),
                 "users": e.users, "requests": e.requests}
                for p in self.sfls for e in p.evaluations]
        return pd.DataFrame(rows)

    def to_dict(self) -> dict[str, Any]:
        """The content of plan.json: the base scenario, target, search settings, and per
        SFL the fleet found, its cost per user at the paper's hourly costs (paper Section
        4.8) and every evaluation; then the timing."""
        return {
            "scenario": self.base.to_dict(),
            "target": {"metric": self.target.metric, "minutes": self.target.minutes,
                       "over": self.target.over, "field": self.target.field},
            "seeds": self.seeds,
            "max_fleet": self.max_fleet,
            "hourly_costs": list(self.hourly),
            "service_hours": DAILY_SERVICE_HOURS,
            "plans": [{
                "sfl": p.sfl, "fleet": p.fleet, "runs": p.runs,
                "cost_per_user": {str(h): p.cost_per_user(h) for h in HOURLY_COSTS},
                "evaluations": [{"fleet": e.fleet, "value_s": e.value_s, "meets": e.meets,
                                 "values_s": list(e.values_s), "users": e.users,
                                 "requests": e.requests} for e in p.evaluations],
            } for p in self.sfls],
            "timing": {"wall_s": self.wall_s, "simulated": self.simulated,
                       "reused": self.reused},
        }


def _minutes(e: Evaluation | None) -> float | None:
    return None if e is None else e.value_s / 60


def run_summary(scenario: Scenario, *, data_dir: str | None = None) -> dict[str, Any]:
    """The default run function: simulate with :func:`microtransit.sim.run_scenario`
    (nothing written) and keep the fields a plan needs."""
    from microtransit.sim import run_scenario  # type: ignore[attr-defined,unused-ignore]

    s = run_scenario(scenario, data_dir=data_dir).summary
    return {k: s[k] for k in (*RUN_FIELDS, REJECTED_FIELD, "wall_s") if k in s}


def day_counts(scenario: Scenario, *, data_dir: str | None = None) -> tuple[int, int]:
    """``(requests, users)`` of the scenario's day of requests, from the demand itself
    (what a cached run of that scenario must show)."""
    from microtransit.sim.run import scenario_demand
    from microtransit.zone import load_zone

    demand = scenario_demand(scenario, load_zone(scenario.zone, data_dir=data_dir),
                             data_dir=data_dir)
    return len(demand.request_id), int(demand.passengers.sum())


def run_function(data_dir: str | Path | None = None) -> RunSummary:
    """:func:`run_summary` bound to a data directory (picklable, for worker processes)."""
    return functools.partial(run_summary, data_dir=None if data_dir is None else str(data_dir))


def plan_fleets(
    zone: str = "belvedere",
    *,
    target: Target | None = None,
    sfls: Sequence[str] = SFLS,
    seeds: int = 3,
    ridership: int | None = None,
    requests: str | Path | None = None,
    base: Scenario | None = None,
    max_fleet: int = 30,
    start: int = 4,
    hourly: Sequence[int] = PLAN_HOURLY,
    executor: Executor | None = None,
    run: RunSummary | None = None,
    data_dir: str | Path | None = None,
    cache: Mapping[str, Mapping[str, Any]] | None = None,
    on_evaluation: Callable[[Evaluation], None] | None = None,
) -> Plan:
    """For each SFL the smallest fleet meeting ``target`` (the search: module docstring).

    Parameters
    ----------
    zone, ridership, requests
        The demand: the zone's base day x ``ridership`` (default 1), or a request file (the
        whole day: no ``ridership`` with it).
    target
        Default: p95 wait at most 15 minutes on every seed.
    sfls
        The levels to plan, in search order (the first starts at ``start``, the others at
        its answer, or at ``start`` if it has none).
    seeds
        Seeds ``0..seeds-1`` for SFL I; SFLs II-IV are deterministic and run once.
    base
        Every other scenario field (dispatcher, dispatch, rebalancing, ...).
    max_fleet
        The largest fleet tried; an SFL not met there is reported with fleet None.
    hourly
        Hourly shuttle costs ($/h) for the cost per user columns.
    executor
        Runs each round's simulations (default: serially, in this process).
    run
        ``scenario -> summary`` (default :func:`run_function` of ``data_dir``).
    cache
        Run summaries by :func:`~microtransit.experiments.store.scenario_hash`, from an
        earlier plan (:func:`read_plan_cache`); reused instead of simulating.
    on_evaluation
        Called with every (SFL, fleet) as soon as its seeds are done.

    Raises
    ------
    InputError
        For bad arguments (:func:`check_plan`); and whatever a run raises (a failed run
        stops the plan).
    """
    t0 = time.perf_counter()
    target = target or Target()
    levels, base = check_plan(zone, sfls=sfls, seeds=seeds, ridership=ridership,
                              requests=requests, base=base, max_fleet=max_fleet, start=start)
    default_run = run is None
    run = run or run_function(data_dir)
    executor = executor or SerialExecutor()
    results: dict[str, dict[str, Any]] = {}  # run summaries by scenario hash
    known = trusted_runs(cache or {}, source="the cache given")
    # (requests, users) per day of requests: a cached run must show its day's counts, from
    # the demand itself with the default simulator, else from the first run of that day
    counts: dict[tuple[Any, ...], tuple[int, int]] = {}
    truth = (functools.partial(day_counts, data_dir=None if data_dir is None else str(data_dir))
             if default_run and known else None)
    simulated = reused = 0
    demand_field = "requests" if requests is not None else "ridership"

    def scenarios(sfl: str, fleet: int) -> list[Scenario]:
        return _seed_scenarios(base, sfl, fleet, seeds)

    searches: dict[str, FleetSearch] = {levels[0]: FleetSearch(start, max_fleet)}
    evaluations: dict[str, list[Evaluation]] = {s: [] for s in levels}
    while True:
        first = searches[levels[0]]
        if first.done and len(searches) == 1:  # the others start from the first answer
            for s in levels[1:]:
                searches[s] = FleetSearch(first.answer or start, max_fleet)
        probes = {s: f for s, srch in searches.items() if (f := srch.next()) is not None}
        if not probes:
            break
        todo, hits = _reuse_known([sc for s, f in probes.items() for sc in scenarios(s, f)],
                                  results, known, counts, truth)
        reused += hits
        simulated += _simulate(executor, run, todo, results, counts)
        for s, f in probes.items():
            runs = [results[scenario_hash(sc)] for sc in scenarios(s, f)]
            ev = _evaluate(s, f, runs, target, demand_field)
            searches[s].record(f, ev.meets)
            evaluations[s].append(ev)
            if on_evaluation is not None:
                on_evaluation(ev)
    plans = [SflPlan(s, searches[s].answer, sorted(evaluations[s], key=lambda e: e.fleet),
                     sum(len(scenarios(s, e.fleet)) for e in evaluations[s])) for s in levels]
    return Plan(base, target, seeds, max_fleet, tuple(hourly), plans, simulated, reused,
                time.perf_counter() - t0, results)


def check_search_bounds(*, seeds: int, max_fleet: int, start: int,
                        flags: Mapping[str, str] | None = None) -> None:
    """InputError (naming the argument, or its flag in ``flags``) unless ``1 <= seeds <=
    MAX_SEEDS`` and ``1 <= max_fleet, start <= MAX_FLEET``."""
    for name, value, hi in (("seeds", seeds, MAX_SEEDS), ("max_fleet", max_fleet, MAX_FLEET),
                            ("start", start, MAX_FLEET)):
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= hi:
            what = " (the largest fleet a scenario may have)" if hi == MAX_FLEET else ""
            raise InputError(f"must be an integer from 1 to {hi}{what}, not {value!r}",
                             field=(flags or {}).get(name, name))


def check_plan(zone: str, *, sfls: Sequence[str], seeds: int, ridership: int | None,
               requests: str | Path | None, base: Scenario | None, max_fleet: int, start: int,
               file: str | Path | None = None, names: Mapping[str, str] | None = None,
               ) -> tuple[list[str], Scenario]:
    """The checked arguments of :func:`plan_fleets`: the SFLs to plan (upper-cased) and
    the scenario every run varies (SFL, fleet, seed) on, ``base`` (read from ``file``, if
    it was) with the demand (zone x ridership, or a request file) and seed 0.

    Raises
    ------
    InputError
        One per bad argument, naming it (or its flag in ``names``): SFLs that are not
        distinct known levels, search bounds out of range (:func:`check_search_bounds`),
        a ``ridership`` or ``day`` beside a request file
        (:func:`~microtransit.config.check_whole_day`).
    """
    names = names or {}
    levels = [str(s).upper() for s in sfls]
    if not levels or any(s not in SFLS for s in levels) or len(set(levels)) != len(levels):
        raise InputError(f"SFLs must be distinct levels among {', '.join(SFLS)}, not "
                         f"{','.join(map(str, sfls)) or 'none'}", field=names.get("sfl", "sfl"))
    check_search_bounds(seeds=seeds, max_fleet=max_fleet, start=start, flags=names)
    base = base or Scenario()
    file_key = None if requests is None else str(requests)
    check_whole_day(base, {"requests_file": file_key, "ridership": ridership}, file=file,
                    names=names)
    changes: dict[str, Any] = {"zone": zone, "ridership": ridership or 1, "seed": 0}
    if file_key is not None:
        changes["requests_file"] = file_key
    return levels, base.with_overrides(changes, file=file, names=names)


def _seed_scenarios(base: Scenario, sfl: str, fleet: int, seeds: int) -> list[Scenario]:
    """The runs of one (SFL, fleet): seeds ``0..seeds-1`` if the SFL is random, else seed 0."""
    # fleet groups are the fleet's pattern: each group in its share of ``fleet``
    groups = scale_groups(base.fleet_groups, fleet) if base.fleet_groups else ()
    sc = base.replace(sfl=sfl, fleet=fleet, seed=0, fleet_groups=groups)
    return [sc.replace(seed=k) for k in range(seeds)] if is_stochastic(sc) else [sc]


def _demand_of(sc: Scenario) -> tuple[Any, ...]:
    """What fixes a scenario's day of requests (runs sharing it have equal counts)."""
    return (sc.zone, sc.ridership, sc.day, sc.requests_file, sc.demand_seed_used,
            sc.service_window)


def _reuse_known(wanted: Sequence[Scenario], results: dict[str, dict[str, Any]],
                 known: Mapping[str, Mapping[str, Any]],
                 counts: dict[tuple[Any, ...], tuple[int, int]],
                 truth: Callable[[Scenario], tuple[int, int]] | None = None,
                 ) -> tuple[list[Scenario], int]:
    """The ``wanted`` scenarios neither in ``results`` nor in ``known`` (to simulate), and
    how many were in ``known`` (copied into ``results``).

    A known run that does not fit its scenario is not reused (a warning, and it is simulated
    again): more users than its shuttles' seats could carry per request, or request and
    user counts unlike its day's (``counts``, by :func:`_demand_of`: from ``truth``, the
    demand itself, when given; else from the first run of that day reused or simulated).
    """
    reused = 0
    left: list[Scenario] = []
    for sc in wanted:
        h = scenario_hash(sc)
        if h in results:
            continue
        entry = known.get(h)
        if entry is not None and truth is not None and _demand_of(sc) not in counts:
            counts[_demand_of(sc)] = truth(sc)
        problem = None if entry is None else _misfit(sc, entry, counts)
        if entry is not None and problem is None:
            results[h] = dict(entry)
            counts.setdefault(_demand_of(sc), (int(entry["requests"]), int(entry["users"])))
            reused += 1
            continue
        if problem is not None:
            log.warning("cached run %s (SFL %s, fleet %d, seed %d) not reused, simulated "
                        "again: %s", h, sc.sfl, sc.fleet, sc.seed, problem)
        left.append(sc)
    return left, reused


def _misfit(sc: Scenario, entry: Mapping[str, Any],
            counts: Mapping[tuple[Any, ...], tuple[int, int]]) -> str | None:
    """Why a cached run's summary cannot be ``sc``'s (None: it can)."""
    requests, users = int(entry["requests"]), int(entry["users"])
    if users > requests * sc.dispatch.capacity:
        return (f"{users} users in {requests} requests exceed dispatch.capacity = "
                f"{sc.dispatch.capacity} per request")
    seen = counts.get(_demand_of(sc))
    if seen is not None and seen != (requests, users):
        return (f"{requests} requests and {users} users, where its day of requests has "
                f"{seen[0]} and {seen[1]}")
    return None


def cached_run_problem(value: object) -> str | None:
    """Why a cached run summary (an entry of runs.json) cannot be trusted; None if it can.

    Every field of :data:`RUN_FIELDS` must be there: ``requests`` and ``users`` integers
    with ``requests <= users`` (every request has a rider), each KPI a finite number of
    seconds >= 0 (null only for a day without requests), the mean and the 95th
    percentile wait at most the largest.
    """
    if not isinstance(value, dict):
        return "not a JSON object"
    missing = [f for f in RUN_FIELDS if f not in value]
    if missing:
        return f"no {', '.join(missing)}"
    for name in ("requests", "users"):
        v = value[name]
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            return f"{name} = {json.dumps(v)}: expected an integer >= 0"
    if value["users"] < value["requests"]:
        return f"users = {value['users']} below requests = {value['requests']}"
    for name in METRICS.values():
        v = value[name]
        if v is None and value["requests"] == 0:
            continue
        if (isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)
                or v < 0):
            return f"{name} = {json.dumps(v)}: expected a finite number of seconds >= 0"
    if value["requests"] and max(value["wait_mean_s"], value["wait_p95_s"]) > \
            value["wait_max_s"] * (1 + 1e-9) + 1e-9:
        return "a mean or 95th percentile wait above the largest wait"
    return None


def trusted_runs(runs: Mapping[Any, Any], *, source: str) -> dict[str, dict[str, Any]]:
    """The entries of a run cache whose key is a scenario hash and whose summary passes
    :func:`cached_run_problem`; the others are left out with one warning naming
    ``source``, the count and the first entry's problem (they are simulated again)."""
    out: dict[str, dict[str, Any]] = {}
    bad: list[str] = []
    for key, value in runs.items():
        problem = (cached_run_problem(value) if isinstance(key, str)
                   and re.fullmatch(r"[0-9a-f]{16}", key) else "not a scenario hash")
        if problem is None:
            out[key] = _kept_fields(value)
        else:
            bad.append(f"{str(key)[:40]}: {problem}")
    if bad:
        log.warning("%s: %d cached run(s) not trusted, simulated again if needed (%s%s)",
                    source, len(bad), bad[0], "; ..." if len(bad) > 1 else "")
    return out


def _kept_fields(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The fields of a run summary a plan keeps: :data:`RUN_FIELDS`, and the rejections
    when there were any (:data:`REJECTED_FIELD`)."""
    out = {k: summary[k] for k in RUN_FIELDS}
    rejected = summary.get(REJECTED_FIELD, 0)
    if isinstance(rejected, int) and not isinstance(rejected, bool) and rejected > 0:
        out[REJECTED_FIELD] = rejected
    return out


def _runs_digest(runs: Mapping[str, Any]) -> str:
    """sha256 of the runs' canonical JSON (a NaN an editor put in is hashed as ``NaN``)."""
    text = json.dumps(runs, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _simulate(executor: Executor, run: RunSummary, todo: Sequence[Scenario],
              results: dict[str, dict[str, Any]],
              counts: dict[tuple[Any, ...], tuple[int, int]]) -> int:
    """Run ``todo`` on ``executor`` into ``results`` (the plan's fields) and ``counts``;
    returns how many ran. The first failed run's error is raised."""
    simulated = 0
    for sc, summary, error in executor.imap_unordered(run, todo):
        if error is not None:
            raise error
        assert summary is not None
        results[scenario_hash(sc)] = _kept_fields(summary)
        counts.setdefault(_demand_of(sc), (int(summary["requests"]), int(summary["users"])))
        simulated += 1
    return simulated


def _evaluate(sfl: str, fleet: int, runs: Sequence[Mapping[str, Any]], target: Target,
              demand_field: str) -> Evaluation:
    """One (SFL, fleet) against ``target``, from its seeds' run summaries; InputError
    (naming ``demand_field``) if the demand has no requests."""
    if any(int(r["requests"]) == 0 for r in runs):
        raise InputError("the demand has no requests: there is nothing to plan for",
                         field=demand_field)
    values = tuple(float(r[target.field]) for r in runs)
    value = target.aggregate(values)
    # the KPIs are over the served riders: a fleet that rejects some misses the target
    rejected = any(int(r.get(REJECTED_FIELD, 0)) > 0 for r in runs)
    return Evaluation(sfl, fleet, values, value, target.meets(value) and not rejected,
                      float(np.mean([float(r["users"]) for r in runs])), int(runs[0]["requests"]))


# --- the plan directory ------------------------------------------------------------------------


def check_plan_dir(out: str | Path, *, force: bool = False) -> Path:
    """Refuse, before any run, a ``--out`` the plan may not write: anything but a new or
    empty directory, or an earlier plan with ``force`` (:mod:`microtransit.base.outputs`)."""
    from microtransit.base.outputs import check_output_dir

    return check_output_dir(out, "plan", force=force)


def read_plan_cache(out: str | Path) -> dict[str, dict[str, Any]]:
    """Run summaries by scenario hash from an earlier plan in ``out`` (empty if none).

    Nothing in ``runs.json`` is taken on trust: a file that is unreadable, of another
    format, or whose checksum no longer matches its runs (edited since the plan wrote it)
    is ignored whole, and an entry failing :func:`cached_run_problem` is left out, each
    with a warning; what is ignored is simulated again (it only costs time).
    """
    from microtransit.base.outputs import read_marker

    marker = read_marker(Path(out)) if Path(out).is_dir() else None
    path = Path(out) / "runs.json"
    if marker is None or marker["kind"] != "plan" or not path.is_file():
        return {}
    why = ""
    runs: Any = None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        runs = data.get("runs") if isinstance(data, dict) else None
        if not isinstance(data, dict) or data.get("format") != CACHE_FORMAT or \
                not isinstance(runs, dict):
            why = f"not a format {CACHE_FORMAT} run cache"
        elif data.get("sha256") != _runs_digest(runs):
            why = "its checksum does not match its runs (edited since the plan wrote it)"
    except (OSError, ValueError) as exc:  # unreadable, not UTF-8 JSON
        why = f"unreadable ({type(exc).__name__})"
    if why or not isinstance(runs, dict):
        log.warning("%s: %s; its runs are simulated again", path, why)
        return {}
    return trusted_runs(runs, source=str(path))


def write_plan(plan: Plan, out: str | Path, *, force: bool = False) -> Path:
    """Write plan.csv, evaluations.csv, plan.json, plan.html and runs.json into ``out``, all
    or nothing: a temporary sibling, marked and renamed into place when complete. An
    earlier plan in ``out`` is replaced only with ``force``."""
    from microtransit.base.outputs import output_dir
    from microtransit.report.fleet_sizing import plan_html
    from microtransit.sim.run import json_safe

    with output_dir(out, "plan", force=force) as tmp:
        plan.table().to_csv(tmp / "plan.csv", index=False)
        plan.evaluations_table().to_csv(tmp / "evaluations.csv", index=False)
        (tmp / "plan.json").write_text(
            json.dumps(json_safe(plan.to_dict()), indent=2, sort_keys=True) + "\n")
        runs = json_safe(plan.runs)
        cache = {"format": CACHE_FORMAT, "sha256": _runs_digest(runs), "runs": runs}
        (tmp / "runs.json").write_text(  # the rerun cache: read_plan_cache
            json.dumps(cache, indent=1, sort_keys=True) + "\n")
        (tmp / "plan.html").write_text(plan_html(plan), encoding="utf-8")
    return Path(out)
