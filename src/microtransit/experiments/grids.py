"""Scenario grids: the paper's 72 scenarios, and any grid read from a TOML file.

A grid is an ordered list of :class:`~microtransit.config.Scenario` without duplicates.
Only SFL I is random (driver response delays, docs/design.md §6), so it is the only level that
is replicated over seeds; SFLs II-IV are deterministic and run with seed 0.

TOML grid format (see docs/experiments.md)::

    seeds = 10                 # optional: seeds 0..K-1 for stochastic scenarios (SFL I);
                               # a product (or base) that sets `seed` itself is not expanded

    [base]                     # optional: Scenario fields shared by every scenario
    dispatcher = "cg"
    rebalance = { mode = "paper" }

    [[product]]                # one or more: the Cartesian product of the listed values
    zone = "belvedere"
    fleet = [3, 4, 5]
    sfl = ["I", "II", "III", "IV"]
    ridership = [1, 2, 3]
    "rebalance.mode" = ["paper", "parked-aware"]   # a nested field, dotted
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from microtransit.base.toml import read_toml
from microtransit.config import SFLS, Scenario, flatten
from microtransit.errors import InputError
from microtransit.paper import PAPER_FLEETS, RIDERSHIP_LEVELS

DEFAULT_SEEDS = 10
#: The most seeds SFL I is replicated over, in a grid or a plan: each seed is a simulated
#: day (more is a typing slip that would enumerate runs for hours, not a study).
MAX_SEEDS = 1000


def is_stochastic(scenario: Scenario) -> bool:
    """Whether the scenario's outcome depends on its seed (SFL I: sampled driver delays)."""
    return scenario.response_delay


def expand_seeds(scenarios: Iterable[Scenario], seeds: int) -> list[Scenario]:
    """Replicate every stochastic scenario over seeds ``0..seeds-1``; keep others at seed 0.

    Duplicates (by their dict) are dropped, keeping the first occurrence.
    """
    if isinstance(seeds, bool) or not isinstance(seeds, int) or not 1 <= seeds <= MAX_SEEDS:
        raise ValueError(f"seeds must be an integer from 1 to {MAX_SEEDS}, not {seeds!r}")
    out: list[Scenario] = []
    for sc in scenarios:
        if is_stochastic(sc):
            out.extend(sc.replace(seed=k) for k in range(seeds))
        else:
            out.append(sc.replace(seed=0))
    return dedupe(out)


def dedupe(scenarios: Iterable[Scenario]) -> list[Scenario]:
    """Drop repeated scenarios, keeping the first occurrence and the order."""
    seen: set[str] = set()
    out: list[Scenario] = []
    for sc in scenarios:
        key = repr(sorted(flatten(sc.to_dict()).items()))
        if key not in seen:
            seen.add(key)
            out.append(sc)
    return out


def paper_grid(seeds: int = DEFAULT_SEEDS, *, base: Scenario | None = None) -> list[Scenario]:
    """The paper's 72 scenarios (docs/design.md §9), SFL I expanded over ``seeds`` seeds.

    Order: zone (Belvedere, West Atlanta), fleet, SFL, ridership, seed. With the default
    10 seeds that is 18 x 10 + 54 = 234 runs.

    Parameters
    ----------
    seeds
        Number of seeds for SFL I (seeds ``0..seeds-1``).
    base
        Fields shared by every scenario (dispatch, rebalancing, ...); its zone, fleet,
        SFL, ridership and seed are overridden.
    """
    base = base or Scenario()
    # one demand per (zone, ridership) for every SFL and seed, as the pilot's record was
    # one: the seeds replicate the driver response delays only (docs/design.md §9)
    grid = [
        base.replace(zone=zone, fleet=fleet, sfl=sfl, ridership=rid, seed=0, demand_seed=0)
        for zone, fleets in PAPER_FLEETS.items()
        for fleet in fleets
        for sfl in SFLS
        for rid in RIDERSHIP_LEVELS
    ]
    return expand_seeds(grid, seeds)


def grid_from_toml(path: str | Path, *, seeds: int | None = None) -> list[Scenario]:
    """Read a grid from a TOML file (format in the module docstring).

    Parameters
    ----------
    path
        The TOML file.
    seeds
        Overrides the file's ``seeds``.

    Raises
    ------
    InputError
        Naming the file and the offending field (e.g. ``product[2].fleet``).
    """
    data = read_toml(path)
    return grid_from_dict(data, file=path, seeds=seeds)


def grid_from_dict(
    data: Mapping[str, Any], *, file: str | Path | None = None, seeds: int | None = None
) -> list[Scenario]:
    """Build a grid from the parsed TOML structure (see :func:`grid_from_toml`)."""
    unknown = set(data) - {"seeds", "base", "product", "name", "description"}
    if unknown:
        raise InputError("unknown grid key", file=file, field=sorted(unknown)[0])
    if seeds is None:
        seeds = data.get("seeds", 1)
        if not isinstance(seeds, int) or isinstance(seeds, bool) or not 1 <= seeds <= MAX_SEEDS:
            raise InputError(f"seeds must be an integer from 1 to {MAX_SEEDS}", file=file,
                             field="seeds")
    base = data.get("base", {})
    if not isinstance(base, dict):
        raise InputError("must be a table", file=file, field="base")
    base_flat = flatten(base)
    _check_fields(base_flat, file=file, where="base")
    _build(base_flat, {}, file=file, where="base")

    if "product" not in data:
        raise InputError("a grid needs at least one [[product]] table (see docs/experiments.md)",
                         file=file, field="product")
    products = data["product"]
    if not isinstance(products, list) or not products or not all(
            isinstance(p, dict) for p in products):
        raise InputError("must be an array of tables ([[product]])", file=file, field="product")
    scenarios: list[Scenario] = []
    for i, product in enumerate(products, start=1):
        explicit_seed = "seed" in base_flat or "seed" in product
        where = f"product[{i}]"
        axes = flatten(product)
        _check_fields(axes, file=file, where=where)
        names = list(axes)
        values: list[list[Any]] = []
        for name in names:
            vals = axes[name] if isinstance(axes[name], list) else [axes[name]]
            if not vals:
                raise InputError("empty list", file=file, field=f"{where}.{name}")
            values.append(vals)
        # each combination is checked as a whole, as one TOML table would be: values valid
        # only together (wait_weight 0 with ride_weight 1) are accepted together
        built = [_build(base_flat, dict(zip(names, combo, strict=True)), file=file, where=where)
                 for combo in itertools.product(*values)]
        # seeds given explicitly are kept as they are; otherwise SFL I gets 0..K-1
        scenarios.extend(built if explicit_seed else expand_seeds(built, seeds))
    if not scenarios:
        raise InputError("the grid has no scenario", file=file, field="product")
    return dedupe(scenarios)


# --- helpers -------------------------------------------------------------------------------

_TOP_FIELDS = set(Scenario.__dataclass_fields__)
_TABLE_FIELDS = {"dispatch", "engine", "rebalance", "driver"}
_INT_FIELDS = {"fleet", "ridership", "seed"}
_STR_FIELDS = {"zone", "sfl", "dispatcher", "rebalancer", "day", "requests_file"}


def _check_fields(flat: Mapping[str, Any], *, file: str | Path | None, where: str) -> None:
    for name, value in flat.items():
        head, _, tail = name.partition(".")
        if head not in _TOP_FIELDS:
            raise InputError("unknown scenario field", file=file, field=f"{where}.{name}")
        if not tail and head in _TABLE_FIELDS:
            raise InputError("must be a table", file=file, field=f"{where}.{name}")
        at = f"{where}.{name}"
        for v in value if isinstance(value, list) else [value]:
            if head in _INT_FIELDS and not tail and (not isinstance(v, int) or isinstance(v, bool)):
                raise InputError(f"must be an integer, not {v!r}", file=file, field=at)
            if head in _STR_FIELDS and not tail and not isinstance(v, str):
                raise InputError(f"must be a string, not {v!r}", file=file, field=at)


def _build(base: Mapping[str, Any], point: Mapping[str, Any], *, file: str | Path | None,
           where: str) -> Scenario:
    """The scenario of one grid point: ``base`` and the point's values over the defaults,
    in one step (:meth:`Scenario.with_overrides`); an error names the point's field."""
    try:
        return Scenario().with_overrides({**base, **point}, file=file)
    except InputError as exc:
        key = exc.field
        if key is None:  # a rule across fields: blame a value of the point it names
            key = next((k for k in point if k.rsplit(".", 1)[-1] in exc.reason), None)
        field = where if key is None else (
            f"{where}.{key}" if key in point or where == "base" else f"base.{key}")
        raise InputError(exc.reason, file=file, field=field) from None


def describe(scenarios: Sequence[Scenario]) -> str:
    """One line: how many runs and how many distinct scenarios without the seed."""
    distinct = {repr(sorted(flatten(s.replace(seed=0).to_dict()).items())) for s in scenarios}
    return f"{len(scenarios)} runs ({len(distinct)} scenarios)"
