"""Fleet groups: vehicle types, places per kind, shifts, breaks and depots (``[[fleet]]``).

A scenario's fleet is either ``fleet = N`` (the paper: N identical shuttles of
``dispatch.capacity`` seats, in service all day) or a list of groups (docs/operating-rules.md
"Fleet groups")::

    [[fleet]]
    type = "van"             # a known type (VEHICLE_TYPES): its seats and wheelchair places
    count = 2
    seats = 6                # optional: overrides the type's
    wheelchair_places = 1    # optional: overrides the type's
    shift = [21600, 46800]   # optional: [start, end] s, or a list of such (one per driver)
    start_stop = "S12"       # optional: the stop each shift starts at (the depot)
    end_stop = "S12"         # optional: the stop each shift ends at (default: start_stop)
    breaks = [{length_s = 1800, earliest_s = 36000, latest_s = 43200}]
    break_rule = "when-idle" # or "staggered" (docs/operating-rules.md "Shifts and breaks")

Each group expands to ``count`` vehicles (:class:`VehicleSpec`), numbered group by group.
Stop ids are the zone's; they are resolved (and checked) when the zone is known
(:func:`vehicle_specs`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from microtransit import paper
from microtransit.errors import InputError

#: Known vehicle types: (seats, wheelchair places). ``shuttle`` is the paper's vehicle.
VEHICLE_TYPES: dict[str, tuple[int, int]] = {
    "shuttle": (paper.CAPACITY, 0),
    "van": (6, 1),
    "sedan": (4, 0),
    "minibus": (12, 2),
}

#: The latest a shift may end: two days after midnight (the engine's day limit).
MAX_SHIFT_S = 48 * 3600.0


@dataclass(frozen=True)
class Break:
    """A break of ``length_s`` seconds starting between ``earliest_s`` and ``latest_s``."""

    length_s: float
    earliest_s: float
    latest_s: float


@dataclass(frozen=True)
class FleetGroup:
    """One ``[[fleet]]`` entry, validated (stop ids not yet resolved)."""

    type: str
    count: int
    seats: int
    wheelchair_places: int
    shifts: tuple[tuple[float, float], ...] = ()  # () = in service all day
    start_stop: str | None = None
    end_stop: str | None = None
    breaks: tuple[Break, ...] = ()
    # what the file gave for seats / wheelchair_places (None: the type's), for to_dict
    seats_given: int | None = None
    wheelchair_given: int | None = None
    # when its drivers break: at the first idle moment from the earliest start, or with
    # the group's earliest starts spread evenly over the window (sim/roster.py)
    break_rule: str = "when-idle"

    def to_dict(self) -> dict[str, Any]:
        """The group as a ``[[fleet]]`` table, as it was given."""
        out: dict[str, Any] = {"type": self.type, "count": self.count}
        if self.seats_given is not None:
            out["seats"] = self.seats_given
        if self.wheelchair_given is not None:
            out["wheelchair_places"] = self.wheelchair_given
        if self.shifts:
            out["shift"] = (list(self.shifts[0]) if len(self.shifts) == 1
                            else [list(s) for s in self.shifts])
        if self.start_stop is not None:
            out["start_stop"] = self.start_stop
        if self.end_stop is not None:
            out["end_stop"] = self.end_stop
        if self.breaks:
            out["breaks"] = [{"length_s": b.length_s, "earliest_s": b.earliest_s,
                              "latest_s": b.latest_s} for b in self.breaks]
        if self.break_rule != "when-idle":
            out["break_rule"] = self.break_rule
        return out


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle of the fleet, as the engine and dispatchers use it.

    ``shifts`` is empty for a vehicle in service all day; ``start_stop`` / ``end_stop`` are
    zone stop indices, ``-1`` when not given (then the engine's ``fleet_start`` rule places
    it, and its shift ends where it is).
    """

    vid: int
    type: str
    group: int
    seats: int
    wheelchair_places: int
    shifts: tuple[tuple[float, float], ...] = ()
    start_stop: int = -1
    end_stop: int = -1
    breaks: tuple[Break, ...] = ()
    break_rule: str = "when-idle"


# ----- parsing ---------------------------------------------------------------------------
_GROUP_KEYS = ("type", "count", "seats", "wheelchair_places", "shift", "start_stop",
               "end_stop", "breaks", "break_rule")
BREAK_RULES = ("when-idle", "staggered")
_BREAK_KEYS = ("length_s", "earliest_s", "latest_s")


def parse_fleet(value: Any, *, file: Any = None) -> tuple[FleetGroup, ...]:
    """The ``[[fleet]]`` array of tables as groups; any bad key or value is one
    :class:`~microtransit.errors.InputError` naming ``fleet[k].key`` (k from 1)."""
    if not isinstance(value, Sequence) or isinstance(value, str) or not value:
        raise InputError("expected a shuttle count or a non-empty array of [[fleet]] tables",
                         file=file, field="fleet")
    groups = tuple(_parse_group(g, k + 1, file) for k, g in enumerate(value))
    if sum(g.count for g in groups) < 1:
        raise InputError("the fleet groups hold no vehicle (every count is 0)", file=file,
                         field="fleet")
    return groups


def _parse_group(g: Any, k: int, file: Any) -> FleetGroup:
    where = f"fleet[{k}]"
    if not isinstance(g, Mapping):
        raise InputError("expected a table", file=file, field=where)
    for key in g:
        if key not in _GROUP_KEYS:
            raise InputError(f"unknown key (known: {', '.join(_GROUP_KEYS)})", file=file,
                             field=f"{where}.{key}")
    if "type" not in g:
        raise InputError("missing key (a vehicle type: " + ", ".join(VEHICLE_TYPES) + ")",
                         file=file, field=f"{where}.type")
    vtype = g["type"]
    if vtype not in VEHICLE_TYPES:
        raise InputError(f"unknown vehicle type {vtype!r} (known: "
                         + ", ".join(VEHICLE_TYPES) + ")", file=file, field=f"{where}.type")
    if "count" not in g:
        raise InputError("missing key (how many vehicles)", file=file, field=f"{where}.count")
    count = _int(g["count"], f"{where}.count", file, lo=0)
    seats_given = (None if "seats" not in g else
                   _int(g["seats"], f"{where}.seats", file, lo=0))
    wc_given = (None if "wheelchair_places" not in g else
                _int(g["wheelchair_places"], f"{where}.wheelchair_places", file, lo=0))
    seats = VEHICLE_TYPES[vtype][0] if seats_given is None else seats_given
    wheel = VEHICLE_TYPES[vtype][1] if wc_given is None else wc_given
    if seats + wheel < 1:
        raise InputError("a vehicle needs at least one place (seats + wheelchair_places)",
                         file=file, field=f"{where}.seats")
    shifts = _shifts(g.get("shift"), f"{where}.shift", file)
    breaks = tuple(_break(b, f"{where}.breaks[{i + 1}]", file, shifts)
                   for i, b in enumerate(_list(g.get("breaks", []), f"{where}.breaks", file)))
    stops = {}
    for key in ("start_stop", "end_stop"):
        v = g.get(key)
        if (v is not None and not isinstance(v, str | int)) or isinstance(v, bool):
            raise InputError(f"expected a stop id, got {v!r}", file=file, field=f"{where}.{key}")
        stops[key] = None if v is None else str(v)
    rule = g.get("break_rule", "when-idle")
    if rule not in BREAK_RULES:
        raise InputError(f"expected one of {', '.join(BREAK_RULES)}, got {rule!r}", file=file,
                         field=f"{where}.break_rule")
    return FleetGroup(vtype, count, seats, wheel, shifts, stops["start_stop"],
                      stops["end_stop"], breaks, seats_given, wc_given, rule)


def _int(v: Any, key: str, file: Any, *, lo: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise InputError(f"expected an integer, got {v!r}", file=file, field=key)
    if v < lo or v > 100_000:
        raise InputError(f"expected an integer in {lo}..100000, got {v}", file=file, field=key)
    return int(v)


def _seconds(v: Any, key: str, file: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise InputError(f"expected seconds (a number), got {v!r}", file=file, field=key)
    if not 0 <= v <= MAX_SHIFT_S:
        raise InputError(f"expected seconds in 0..{MAX_SHIFT_S:g}, got {v:g}", file=file,
                         field=key)
    return float(v)


def _list(v: Any, key: str, file: Any) -> list[Any]:
    if not isinstance(v, list):
        raise InputError(f"expected an array, got {v!r}", file=file, field=key)
    return v


def _shifts(v: Any, key: str, file: Any) -> tuple[tuple[float, float], ...]:
    """``[start, end]`` or ``[[start, end], ...]``: sorted, non-overlapping."""
    if v is None:
        return ()
    items = _list(v, key, file)
    pairs = items if items and isinstance(items[0], list) else [items]
    out = []
    for i, p in enumerate(pairs):
        where = key if len(pairs) == 1 else f"{key}[{i + 1}]"
        if not isinstance(p, list) or len(p) != 2:
            raise InputError(f"expected [start, end] in seconds, got {p!r}", file=file,
                             field=where)
        s, e = _seconds(p[0], where, file), _seconds(p[1], where, file)
        if not s < e:
            raise InputError(f"shift start {s:g} s is not before its end {e:g} s", file=file,
                             field=where)
        out.append((s, e))
    order = sorted(range(len(out)), key=lambda i: out[i])
    for a, b in itertools.pairwise(order):
        if out[b][0] < out[a][1]:
            raise InputError(f"shifts [{out[a][0]:g}, {out[a][1]:g}] and [{out[b][0]:g}, "
                             f"{out[b][1]:g}] of one vehicle overlap", file=file, field=key)
    return tuple(out[i] for i in order)


def _break(b: Any, key: str, file: Any, shifts: tuple[tuple[float, float], ...]) -> Break:
    if not isinstance(b, Mapping):
        raise InputError("expected a table {length_s, earliest_s, latest_s}", file=file,
                         field=key)
    for k in b:
        if k not in _BREAK_KEYS:
            raise InputError(f"unknown key (known: {', '.join(_BREAK_KEYS)})", file=file,
                             field=f"{key}.{k}")
    for k in _BREAK_KEYS:
        if k not in b:
            raise InputError("missing key", file=file, field=f"{key}.{k}")
    length = _seconds(b["length_s"], f"{key}.length_s", file)
    early = _seconds(b["earliest_s"], f"{key}.earliest_s", file)
    late = _seconds(b["latest_s"], f"{key}.latest_s", file)
    if length <= 0:
        raise InputError("a break lasts more than 0 s", file=file, field=f"{key}.length_s")
    if late < early:
        raise InputError(f"latest_s {late:g} is before earliest_s {early:g}", file=file,
                         field=f"{key}.latest_s")
    if not shifts:
        raise InputError("a break needs a shift (fleet[k].shift) to fall in", file=file,
                         field=key)
    inside = [s for s in shifts if s[0] <= early and late + length <= s[1]]
    if not inside:
        longest = max(e - s for s, e in shifts)
        why = (f"it is longer ({length:g} s) than the shift ({longest:g} s)"
               if length > longest else
               f"[{early:g}, {late:g} + {length:g}] s does not fall within one shift")
        raise InputError(f"break outside every shift: {why}", file=file, field=key)
    return Break(length, early, late)


def scale_groups(groups: Sequence[FleetGroup], n: int) -> tuple[FleetGroup, ...]:
    """``groups`` as a pattern for a fleet of ``n`` (``plan``'s fleet sizes): each group's
    count in proportion to its share (largest remainder, ties to the first group), and at
    least one vehicle of each group when ``n`` allows; everything else of a group kept."""
    if n < 1:
        raise ValueError("a fleet has at least one vehicle")
    counts = [g.count for g in groups]
    total = sum(counts)
    exact = [n * c / total for c in counts]
    out = [math.floor(x) for x in exact]
    if n >= sum(1 for c in counts if c):
        out = [max(o, 1) if c else 0 for o, c in zip(out, counts, strict=True)]
    while sum(out) > n:  # the minimum of one took too many: from the largest
        k = max(range(len(out)), key=lambda i: (out[i] - exact[i], -i))
        out[k] -= 1
    order = sorted(range(len(out)), key=lambda i: (-(exact[i] - out[i]), i))
    for k in order[:n - sum(out)]:
        out[k] += 1
    return tuple(dataclasses.replace(g, count=c) for g, c in zip(groups, out, strict=True))


# ----- per vehicle -----------------------------------------------------------------------
def vehicle_specs(groups: Sequence[FleetGroup], *, fleet: int, seats: int,
                  stop_index: Mapping[str, int] | None = None,
                  zone_name: str = "") -> list[VehicleSpec]:
    """Every vehicle of the fleet: ``fleet`` paper shuttles of ``seats`` when ``groups`` is
    empty, else the groups expanded in order, with stop ids resolved by ``stop_index``
    (an unknown one is an InputError naming ``fleet[k].start_stop``)."""
    if not groups:
        return [VehicleSpec(v, "shuttle", 0, seats, 0) for v in range(fleet)]
    out: list[VehicleSpec] = []
    for k, g in enumerate(groups):
        ends = {}
        for key in ("start_stop", "end_stop"):
            sid = getattr(g, key)
            if sid is None or stop_index is None:
                ends[key] = -1
            elif sid not in stop_index:
                raise InputError(f"unknown stop id {sid!r} in zone {zone_name!r}",
                                 field=f"fleet[{k + 1}].{key}")
            else:
                ends[key] = int(stop_index[sid])
        start, end = ends["start_stop"], ends["end_stop"]
        if end < 0:
            end = start  # a shift ends where it started: its depot
        for _ in range(g.count):
            out.append(VehicleSpec(len(out), g.type, k, g.seats, g.wheelchair_places,
                                   g.shifts, start, end, g.breaks, g.break_rule))
    return out


@contextmanager
def naming_the_scenario_file(file: str | Path | None) -> Iterator[None]:
    """Name ``file`` in an InputError about a ``fleet[k]`` key raised without a file.

    A group's ``start_stop`` / ``end_stop`` can only be checked against the zone, which is
    loaded after the scenario file was read (:func:`vehicle_specs`); the key still comes
    from that file."""
    try:
        yield
    except InputError as exc:
        if file is None or exc.file is not None or not (exc.field or "").startswith("fleet"):
            raise
        raise InputError(exc.reason, file=file, row=exc.row, field=exc.field) from None


def check_places(passengers: Sequence[int], wheelchair: Sequence[bool],
                 specs: Sequence[VehicleSpec], request_ids: Sequence[str], *,
                 field: str | None = None) -> None:
    """InputError naming the first request no vehicle can carry: ``passengers`` seats, or a
    wheelchair place and ``passengers - 1`` seats (docs/operating-rules.md "Places").

    ``field`` names what to change (a generated day: ``"fleet"``, the groups); by default
    the request's column."""
    kinds = sorted({(s.seats, s.wheelchair_places) for s in specs})
    for i, (p, w) in enumerate(zip(passengers, wheelchair, strict=True)):
        need_w = 1 if w else 0
        if any(seats >= p - need_w and wc >= need_w for seats, wc in kinds):
            continue
        what = (f"a wheelchair place and {p - 1} seat(s)" if w else f"{p} seat(s)")
        have = ", ".join(f"{s} seats + {wc} wheelchair" for s, wc in kinds)
        raise InputError(f"request {request_ids[i]} needs {what}, which no vehicle of the "
                         f"fleet has ({have}): it can never be served",
                         field=field or ("wheelchair" if w else "passengers"))
