"""Frozen parameter dataclasses for every part of the system, with TOML in and out.

Defaults are those of the paper (Table "Relevant Experimental Parameters") and of
docs/design.md §1-§10; each field's comment says where a value comes from.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar

import tomli_w

from microtransit import paper
from microtransit.base.registry import DISPATCHERS, REBALANCERS
from microtransit.base.toml import read_toml
from microtransit.errors import InputError
from microtransit.fleet import FleetGroup, parse_fleet
from microtransit.schema import SettingError, check_fields, setting, toml_repr

log = logging.getLogger("microtransit")

HOUR = 3600.0

SFL = Literal["I", "II", "III", "IV"]
SFLS: tuple[SFL, ...] = ("I", "II", "III", "IV")

#: Q_shuttle, persons per shuttle: the one default every module uses (microtransit.paper).
CAPACITY = paper.CAPACITY
#: Service hours of the MARTA Reach pilot zones, 06:00-19:00 (microtransit.paper).
SERVICE_HOURS: tuple[float, float] = paper.SERVICE_HOURS


@dataclass(frozen=True)
class PricingParams:
    """Search limits of the pricing heuristic (``[dispatch.pricing]``), read by
    :mod:`microtransit.dispatch.pricing` and :mod:`microtransit.dispatch.cg`, and how many
    processes share the work (:mod:`microtransit.dispatch.workers`)."""

    # new requests a priced route may add (search depth)
    max_insertions: int = setting(3, "int", lo=1, hi=10)
    # requests tried per vehicle, ranked by dual and proximity
    candidates: int = setting(12, "int", lo=1, hi=10_000)
    # negative columns added per vehicle per pricing round
    columns_per_vehicle: int = setting(5, "int", lo=1, hi=10_000)
    beam_width: int = setting(6, "int", lo=1, hi=1_000_000)  # partial routes kept per depth
    # cheapest position pairs kept per (route, request)
    positions: int = setting(3, "int", lo=1, hi=1_000_000)
    # cheapest mandatory orderings used as bases, and the DFS budget enumerating them
    ordering_bases: int = setting(2, "int", lo=1, hi=1_000_000)
    ordering_node_limit: int = setting(5000, "int", lo=1, hi=10_000_000)
    # a column enters when its reduced cost is below -eps
    eps: float = setting(1e-6, "float", lo=0.0, hi=1.0)
    # a pending request is a pricing candidate of this many vehicles that reach it first
    # (0: all); a heuristic limit for large fleets that never binds on fleets up to 12
    vehicles_per_request: int = setting(12, "int", lo=0, hi=100_000)
    # processes that share out each epoch's orderings, bases and pricing by vehicle (1:
    # this one alone, the paper); not a search limit: every count decides the same
    processes: int = setting(1, "int", lo=1, hi=64)

    def __post_init__(self) -> None:
        check_fields(self, "dispatch.pricing")


@dataclass(frozen=True)
class EngineParams:
    """Rules of the epoch engine beyond the paper (``[engine]``; docs/dispatch.md "Beyond
    the paper"), read by :mod:`microtransit.sim.engine` and the audit."""

    # when a plan takes effect: "epoch" = at the next epoch start (the paper's l), "none" =
    # at the decision time, the epoch start
    latency: Literal["epoch", "none"] = setting("epoch", "choice", choices=("epoch", "none"))
    # may a request assigned but not yet picked up move to another vehicle?
    # "never" (the paper), "sav" (only at SFL III/IV), "always"
    reassign: Literal["never", "sav", "always"] = setting(
        "never", "choice", choices=("never", "sav", "always"))
    # where the fleet starts: round-robin over the idle stops (the paper), spread evenly
    # over all stops, or vehicle v at stop floor(v * stops / fleet) (other tools' setups)
    fleet_start: Literal["idle-stops", "spread", "index"] = setting(
        "idle-stops", "choice", choices=("idle-stops", "spread", "index"))
    # the order vehicles are offered to the dispatcher, which breaks ties between equally
    # good ones by it: "least-used" (fewest km so far first; the default: the paper says
    # nothing of ties, and its shuttles drive similar distances) or "index" (vehicle id)
    vehicle_order: Literal["least-used", "index"] = setting(
        "least-used", "choice", choices=("least-used", "index"))

    def __post_init__(self) -> None:
        check_fields(self, "engine")

    @classmethod
    def from_preset(cls, name: str, **overrides: Any) -> EngineParams:
        """The engine rules of preset ``name``, then ``overrides``."""
        return cls(**{**_preset(name)["engine"], **overrides})

    def reassigns(self, sfl: str) -> bool:
        """Whether requests assigned but not picked up may move, at this SFL."""
        return self.reassign == "always" or (self.reassign == "sav" and sfl in ("III", "IV"))


@dataclass(frozen=True)
class DispatchParams:
    """RTDARS / RTDARS-SAV column generation (docs/design.md §5)."""

    # l, paper (Riley et al. 2019)
    epoch_s: float = setting(paper.EPOCH_S, "float", lo=1.0, hi=3600.0, unit="s")
    # delta, the penalty scale, paper
    delta_s: float = setting(paper.DELTA_S, "float", lo=0.0, lo_open=True, hi=1e6, unit="s")
    # g_n never above this: keeps the LP well conditioned
    penalty_cap: float = setting(1e6, "float", lo=0.0, lo_open=True, hi=1e12)
    capacity: int = setting(CAPACITY, "int", lo=1, hi=100, unit="persons")  # Q_shuttle
    # ride time <= max(ride_factor * direct, direct + ride_slack_s)
    ride_factor: float = setting(2.0, "float", lo=1.0, hi=100.0)
    ride_slack_s: float = setting(600.0, "float", lo=0.0, hi=86400.0, unit="s")
    # dwell at a stop visit with boarding or alighting
    dwell_s: float = setting(30.0, "float", lo=0.0, hi=3600.0, unit="s")
    # column generation + MIP budget per epoch (= l)
    time_limit_s: float = setting(30.0, "float", lo=0.0, lo_open=True, hi=3600.0, unit="s")
    # the final MIP's own limit inside that budget
    mip_time_limit_s: float = setting(5.0, "float", lo=0.0, lo_open=True, hi=3600.0, unit="s")
    max_cg_iterations: int = setting(50, "int", lo=1, hi=100_000)
    # LP/MIP backend (the OR-Tools one needs the extra microtransit[ortools])
    solver: str = setting("highs", "choice", choices=("highs", "ortools"))
    # ----- beyond the paper (docs/dispatch.md "Beyond the paper") -----
    # the named bundle these values started from: "paper" | "service"
    preset: str = setting("paper", "choice", choices=("paper", "service"))
    # route cost c_r = wait_weight * waiting + ride_weight * in-vehicle time of every
    # request + drive_weight * vehicle driving time (all in seconds; the paper: 1, 0, 0)
    wait_weight: float = setting(1.0, "float", lo=0.0, hi=1000.0)
    ride_weight: float = setting(0.0, "float", lo=0.0, hi=1000.0)
    drive_weight: float = setting(0.0, "float", lo=0.0, hi=1000.0)
    # unserved penalty g_n: "paper" = delta * 2^(age / 10 l); "service" = what serving n
    # next epoch costs at least, plus unserved_s seconds of waiting (never cheaper to defer)
    penalty_rule: Literal["paper", "service"] = setting("paper", "choice",
                                                        choices=("paper", "service"))
    unserved_s: float = setting(3600.0, "float", lo=0.0, hi=1e6, unit="s")
    # the greedy insertion (the insertion dispatcher, and column generation's first
    # columns) tries a request only on this many vehicles with the smallest cost bound
    # (0: all, exact); a heuristic for large fleets (docs/dispatch.md "City scale")
    insertion_vehicles_per_request: int = setting(0, "int", lo=0, hi=100_000)
    # the greedy insertion's relocate pass (re-assignment) tries a movable request on
    # every other vehicle ("any", exact greedy) or only on those that can reach its pickup
    # sooner than its current plan does ("sooner": a heuristic for large fleets, as the
    # master's movers; docs/dispatch.md "City scale")
    relocate_to: str = setting("any", "choice", choices=("any", "sooner"))
    # the final MIP: "whole" (the paper's one model) or "components", one model per
    # independent part of the master (vehicles and requests joined by columns): the same
    # optimum, possibly another of equally cheap selections (docs/dispatch.md "City scale")
    master_split: str = setting("whole", "choice", choices=("whole", "components"))
    # ----- operating rules (docs/operating-rules.md; each off by default) -----
    # the pickup promise: at its first decision a request is assigned with a pickup at
    # most max_wait_s after its request time, or rejected; every later plan keeps it
    # (0: no promise, nothing is rejected: the paper)
    max_wait_s: float = setting(0.0, "float", lo=0.0, hi=86400.0, unit="s")
    # "at-request": when the dispatcher first sees a request it is offered a pickup at once,
    # by cheapest insertion into the current plans, and promised a pickup by that quote
    # plus quote_slack_s (at most max_wait_s after the request, when set), or rejected;
    # "none": no quote (the paper; with max_wait_s, the promise alone)
    quote: Literal["none", "at-request"] = setting("none", "choice",
                                                   choices=("none", "at-request"))
    # how much later than its quote a pickup may be: room for later decisions to add riders
    # before it (docs/operating-rules.md "Promises and rejection")
    quote_slack_s: float = setting(300.0, "float", lo=0.0, hi=86400.0, unit="s")
    # a prebooked request (t_booked before t_request) is promised a pickup in
    # [t_request, t_request + prebook_window_s] (0: the max_wait_s promise, if any)
    prebook_window_s: float = setting(0.0, "float", lo=0.0, hi=86400.0, unit="s")
    # how long a vehicle waits at the stop of a rider who does not show up, then leaves
    no_show_wait_s: float = setting(120.0, "float", lo=0.0, hi=3600.0, unit="s")
    # the pricing heuristic's search limits ([dispatch.pricing])
    pricing: PricingParams = field(default_factory=lambda: PricingParams())

    def __post_init__(self) -> None:
        check_fields(self, "dispatch")
        if not isinstance(self.pricing, PricingParams):
            raise SettingError("dispatch.pricing", self.pricing, "a [dispatch.pricing] table")
        if self.wait_weight + self.ride_weight + self.drive_weight <= 0:
            raise ValueError("at least one of wait_weight, ride_weight, drive_weight must be > 0")

    @classmethod
    def from_preset(cls, name: str, **overrides: Any) -> DispatchParams:
        """The dispatch part of preset ``name`` (``"paper"`` or ``"service"``), then
        ``overrides`` (the preset's engine rules: :meth:`EngineParams.from_preset`)."""
        values = _preset(name)["dispatch"]
        pricing = PricingParams(**values["pricing"])
        rest = {k: v for k, v in values.items() if k != "pricing"}
        return cls(**{**rest, "pricing": pricing, "preset": name, **overrides})


#: Named bundles of settings across tables. ``paper`` is the paper's RTDARS (the case study
#: and ``sweep paper`` use it); ``service`` bundles the options that serve riders best on
#: the nyc-midtown mornings (measured in docs/dispatch.md). A preset is named in
#: ``[dispatch] preset`` (or ``--preset``): its values first, then every key given.
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "paper": {
        "dispatch": {"wait_weight": 1.0, "ride_weight": 0.0, "drive_weight": 0.0,
                     "penalty_rule": "paper", "max_cg_iterations": 50,
                     "pricing": {"max_insertions": 3}},
        "engine": {"latency": "epoch", "reassign": "never", "fleet_start": "idle-stops"},
    },
    "service": {
        "dispatch": {"wait_weight": 1.25, "ride_weight": 1.15, "drive_weight": 0.5,
                     "penalty_rule": "service", "max_cg_iterations": 8,
                     "pricing": {"max_insertions": 2}},
        "engine": {"latency": "none", "reassign": "always", "fleet_start": "spread"},
    },
}


def _preset(name: str) -> dict[str, dict[str, Any]]:
    if name not in PRESETS:
        raise SettingError("dispatch.preset", name, "one of " + ", ".join(f'"{p}"'
                                                                        for p in PRESETS))
    return PRESETS[name]


@dataclass(frozen=True)
class RebalanceParams:
    """MPC rebalancing of idle shuttles (docs/design.md §7)."""

    enabled: bool = setting(True, "bool")
    window_s: float = setting(paper.REBALANCE_WINDOW_S, "float", lo=60.0, hi=86400.0,
                              unit="s")  # L
    mode: Literal["paper", "parked-aware"] = setting("paper", "choice",
                                                     choices=("paper", "parked-aware"))
    # where an idle vehicle may wait: only at idle stops (the paper), or "anywhere" (it
    # stays where it became idle: no repositioning at all, as FleetPy's runs without a
    # repositioning module; only with enabled = false)
    park: Literal["idle-stops", "anywhere"] = setting("idle-stops", "choice",
                                                      choices=("idle-stops", "anywhere"))
    # relocation hysteresis: a vehicle driving to an idle stop keeps that target for at
    # least commit_s after it was set, unless the counts leave no room there (0: the
    # paper, every target re-decided each epoch)
    commit_s: float = setting(0.0, "float", lo=0.0, hi=86400.0, unit="s")
    # may a shuttle parked at an idle stop be sent to another one that needs it more? The
    # paper moves only V_idle_hat (idle and not at an idle stop); with move_parked, parked
    # shuttles join it (staying costs them nothing), so the counts cover the idle fleet
    move_parked: bool = setting(False, "bool")

    def __post_init__(self) -> None:
        check_fields(self, "rebalance")
        if self.park == "anywhere" and self.enabled:
            raise ValueError("park = 'anywhere' needs enabled = false: rebalancing moves idle "
                             "vehicles to idle stops")


@dataclass(frozen=True)
class DriverParams:
    """Human driver response (docs/design.md §6)."""

    response_threshold_s: float = setting(paper.RESPONSE_THRESHOLD_S, "float", lo=0.0,
                                          hi=86400.0, unit="s")  # Delta
    # a CSV of seconds; None = the shipped default set
    response_times_file: str | None = setting(None, "str", optional=True)

    def __post_init__(self) -> None:
        check_fields(self, "driver")


#: What ``ridership`` and ``day`` accept beside a ``requests_file`` (``{}``: the value).
WHOLE_DAY = ("{} (requests_file is the whole day: ridership and day cannot be given "
             "with it)")


@dataclass(frozen=True)
class Scenario:
    """One simulated day: zone, fleet, functionality level, demand and seed."""

    zone: str = setting("belvedere", "str")
    fleet: int = setting(4, "int", lo=1, hi=10_000, unit="shuttles")
    sfl: SFL = setting("I", "choice", choices=SFLS)
    ridership: int = setting(1, "int", lo=1, hi=3)
    seed: int = setting(0, "int", lo=0, hi=2**32 - 1)
    # the seed of the demand's sampling (which earlier-day trips fill a 2x or 3x day):
    # None = ``seed``; the paper's grid fixes it at 0, as the pilot's demand was one record
    demand_seed: int | None = setting(None, "int", lo=0, hi=2**32 - 1, optional=True)
    # a name of the dispatcher registry ("cg", "insertion", or one registered with
    # microtransit.dispatch.registry.register_dispatcher); likewise the rebalancer
    dispatcher: str = setting("cg", "choice", choices=DISPATCHERS)
    rebalancer: str = setting("mpc", "choice", choices=REBALANCERS)
    # a day of the zone's history instead of the scaled base day
    day: str | None = setting(None, "str", optional=True)
    requests_file: str | None = setting(None, "str", optional=True)
    # service hours; None = the zone's (zone.catalog.zone_service_hours: 06:00-19:00,
    # nyc-midtown 06:00-09:00)
    service_start_s: float | None = setting(None, "float", lo=0.0, hi=48 * HOUR, unit="s",
                                            optional=True)
    service_end_s: float | None = setting(None, "float", lo=0.0, hi=48 * HOUR, unit="s",
                                          optional=True)
    dispatch: DispatchParams = field(default_factory=DispatchParams)
    engine: EngineParams = field(default_factory=EngineParams)
    rebalance: RebalanceParams = field(default_factory=RebalanceParams)
    driver: DriverParams = field(default_factory=DriverParams)
    # vehicle types, places, shifts and breaks per group (``[[fleet]]`` in TOML, instead of
    # ``fleet = N``; microtransit.fleet); empty: ``fleet`` paper shuttles all day
    fleet_groups: tuple[FleetGroup, ...] = ()

    def __post_init__(self) -> None:
        check_fields(self, "")
        if self.fleet_groups:
            total = sum(g.count for g in self.fleet_groups)
            if total != self.fleet:
                raise ValueError(f"fleet = {self.fleet} but the [[fleet]] groups hold {total} "
                                 "vehicles: give one or the other")
        for name in ("dispatch", "engine", "rebalance", "driver"):
            cls = _NESTED[name]
            if not isinstance(getattr(self, name), cls):
                raise SettingError(name, getattr(self, name), f"a [{name}] table")
        start, end = self.service_window
        if not start < end:
            raise ValueError(f"service_start_s ({start:g}) must be before service_end_s "
                             f"({end:g})")
        if self.requests_file is not None:
            # a request file is the whole day: nothing may scale it or pick another day
            # (ridership = 1, the default, is what every run of a file records)
            if self.ridership != 1:
                raise SettingError("ridership", self.ridership, WHOLE_DAY.format("1 or nothing"))
            if self.day is not None:
                raise SettingError("day", self.day, WHOLE_DAY.format("nothing"))

    @property
    def service_window(self) -> tuple[float, float]:
        """``(start, end)`` of service in seconds after midnight: the fields when set, else
        the zone's service hours (:func:`microtransit.zone.catalog.zone_service_hours`)."""
        # the zone layer owns a zone's hours; imported here, where they are asked for, so
        # that reading settings loads no zone code
        from microtransit.zone.catalog import zone_service_hours

        start, end = zone_service_hours(self.zone)
        return (start if self.service_start_s is None else self.service_start_s,
                end if self.service_end_s is None else self.service_end_s)

    @property
    def demand_seed_used(self) -> int:
        """The seed the demand is sampled with: ``demand_seed``, else ``seed``."""
        return self.seed if self.demand_seed is None else self.demand_seed

    # SFL attributes (docs/design.md §8)
    @property
    def response_delay(self) -> bool:
        """Human drivers with sampled response delays (SFL I)."""
        return self.sfl == "I"

    @property
    def reroute(self) -> bool:
        """RTDARS-SAV: vehicles may be re-routed between stops (SFL III, IV)."""
        return self.sfl in ("III", "IV")

    @property
    def moving_idle_stops(self) -> bool:
        """Idle stops moved to each shift's top pickup stops (SFL IV)."""
        return self.sfl == "IV"

    def replace(self, **changes: Any) -> Scenario:
        """A copy with ``changes`` applied, validated again (a bad value raises
        :class:`~microtransit.schema.SettingError` or ValueError)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as nested plain dicts, unset (None) fields left out, as TOML writes it
        (fleet groups as the ``[[fleet]]`` array of tables, in place of ``fleet``)."""
        out = _drop_none(dataclasses.asdict(self))
        del out["fleet_groups"]
        if self.fleet_groups:
            out["fleet"] = [g.to_dict() for g in self.fleet_groups]
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *,
                  file: str | Path | None = None) -> Scenario:
        """Build a scenario from nested dicts (a parsed TOML) over the defaults, through
        :func:`compose`; any unknown key or bad value is one
        :class:`~microtransit.errors.InputError` naming ``file`` and the key."""
        return build_scenario(compose(flatten(Scenario().to_dict()), flatten(data),
                                      file=file), file=file)

    def with_overrides(self, overrides: Mapping[str, Any], *,
                       file: str | Path | None = None,
                       names: Mapping[str, str] | None = None) -> Scenario:
        """This scenario with dotted-key ``overrides`` (``{"fleet": 5,
        "dispatch.wait_weight": 0.0, "dispatch.preset": "service"}``) applied in one step
        (:func:`compose`); errors as :meth:`from_dict`, with a key named as ``names`` says
        (the command line names its flags)."""
        try:
            return build_scenario(compose(flatten(self.to_dict()), overrides, file=file),
                                  file=file)
        except InputError as exc:
            field = exc.field
            if field is None:  # a rule across fields: blame an override it names
                field = next((k for k in overrides if k.rsplit(".", 1)[-1] in exc.reason),
                             None)
            if names and field is not None and field in names:
                raise InputError(exc.reason, file=exc.file, row=exc.row,
                                 field=names[field]) from None
            raise

    def to_toml(self) -> str:
        """The scenario as TOML text, as a run's ``config.toml`` holds it."""
        return tomli_w.dumps(self.to_dict())

    @classmethod
    def from_toml(cls, path: str | Path) -> Scenario:
        """Read a scenario TOML (e.g. a run's ``config.toml``); errors as :meth:`from_dict`."""
        return cls.from_dict(read_toml(path), file=path)


#: What ``--rebalance`` (and a grid's ``rebalance`` name) means in ``[rebalance]`` terms.
REBALANCE_MODES = ("paper", "parked-aware", "off", "stay")


def rebalance_overrides(name: str, mode: str = "paper") -> dict[str, Any]:
    """The ``[rebalance]`` keys a rebalancing name sets: ``paper`` or ``parked-aware`` (MPC
    on, that mode), ``off`` (MPC off: an idle vehicle goes to its nearest idle stop) or
    ``stay`` (no repositioning at all: idle vehicles wait where they are). Only these keys
    change; the rest of the table (``window_s``, ``commit_s``, ``move_parked``) is kept.
    ``mode`` is the table's current mode, kept when MPC is off."""
    if name not in REBALANCE_MODES:
        raise InputError("must be " + ", ".join(REBALANCE_MODES[:-1]) + " or "
                         + REBALANCE_MODES[-1], field="rebalance")
    on = name in ("paper", "parked-aware")
    return {"rebalance.enabled": on, "rebalance.mode": name if on else mode,
            "rebalance.park": "anywhere" if name == "stay" else "idle-stops"}


def check_whole_day(base: Scenario, given: Mapping[str, Any], *,
                    file: str | Path | None = None,
                    names: Mapping[str, str] | None = None) -> None:
    """A request file is the whole day: refuse ``given`` (dotted keys, None = not given)
    when it names a ``requests_file`` with a ``ridership`` or ``day`` of its own, or over a
    ``base`` (read from ``file``) that sets either. One error naming the keys as ``names``
    says (the command line's flags), and the file.

    ``Scenario`` itself refuses such a scenario too; this check says where each value
    came from (issue 16 item 9).
    """
    if given.get("requests_file") is None:
        return
    names = names or {}
    clash = [names.get(k, k) for k in ("ridership", "day") if given.get(k) is not None]
    if clash:
        raise InputError(f"a request file is the whole day: {' and '.join(clash)} cannot be "
                         "given with it", field=clash[0])
    keys = [k for k, set_ in (("ridership", base.ridership != 1), ("day", base.day is not None))
            if set_]
    if keys:
        raise InputError(f"a request file ({names.get('requests_file', 'requests_file')}) is "
                         f"the whole day: {' and '.join(keys)} cannot be given with it",
                         file=file, field=keys[0])


def apply_options(base: Scenario, given: Mapping[str, Any], *, rebalance: str | None = None,
                  file: str | Path | None = None,
                  names: Mapping[str, str] | None = None) -> Scenario:
    """``base`` (read from ``file``, if it was) with a command's options: ``given`` as
    dotted keys (None = not given), and a ``rebalance`` name (:func:`rebalance_overrides`),
    checked (:func:`check_whole_day`) and applied in one step (:meth:`Scenario.with_overrides`);
    errors name the keys as ``names`` says (``"rebalance"`` for the name)."""
    options = {k: v for k, v in given.items() if v is not None}
    check_whole_day(base, options, file=file, names=names)
    if rebalance is not None:
        try:
            options.update(rebalance_overrides(rebalance, base.rebalance.mode))
        except InputError as exc:
            raise InputError(exc.reason, field=(names or {}).get("rebalance", "rebalance")
                             ) from None
    return base.with_overrides(options, names=names)


T = TypeVar("T")

#: The TOML table each settings class is read from ("" = the top level).
_TABLES: dict[str, str] = {"Scenario": "", "DispatchParams": "dispatch",
                           "PricingParams": "dispatch.pricing", "EngineParams": "engine",
                           "RebalanceParams": "rebalance", "DriverParams": "driver"}

#: Keys that moved; the old ones are still read, with a one-line warning naming the new.
RENAMED: dict[str, str] = {
    **{f"dispatch.{k}": f"engine.{k}"
       for k in ("latency", "reassign", "fleet_start", "vehicle_order")},
    "dispatch.pricing_max_insertions": "dispatch.pricing.max_insertions",
    "dispatch.pricing_candidates": "dispatch.pricing.candidates",
    "dispatch.columns_per_vehicle": "dispatch.pricing.columns_per_vehicle",
    "dispatch.pricing_beam_width": "dispatch.pricing.beam_width",
    "dispatch.pricing_positions": "dispatch.pricing.positions",
    "dispatch.pricing_ordering_bases": "dispatch.pricing.ordering_bases",
    "dispatch.pricing_ordering_node_limit": "dispatch.pricing.ordering_node_limit",
    "dispatch.pricing_eps": "dispatch.pricing.eps",
    "dispatch.pricing_vehicles_per_request": "dispatch.pricing.vehicles_per_request",
}

PRESET_KEY = "dispatch.preset"


def flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables as dotted keys (``{"dispatch": {"epoch_s": 30}}`` ->
    ``{"dispatch.epoch_s": 30}``); a value of a settings table that is not a table is kept
    under its own key, so it is refused with the table's name."""
    out: dict[str, Any] = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and _is_table(name):
            out.update(flatten(value, f"{name}."))
        else:
            out[name] = value
    return out


def unflatten(flat: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted keys back to nested tables."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        *tables, last = key.split(".")
        d = out
        for t in tables:
            d = d.setdefault(t, {})
        d[last] = value
    return out


def _is_table(name: str) -> bool:
    return name in _TABLES.values() and name != ""


def compose(base: Mapping[str, Any], overrides: Mapping[str, Any], *,
            file: str | Path | None = None) -> dict[str, Any]:
    """The one way settings are combined (TOML, command line, grids, Python).

    ``base`` and ``overrides`` are dotted-key dicts (:func:`flatten`). Renamed keys are
    read under their new names (with a warning); a preset named in ``overrides`` puts its
    values over ``base`` first; then every other override applies, all in one step: the
    scenario is checked once, as a whole, so values that are only valid together (a zero
    ``wait_weight`` with a positive ``ride_weight``) are accepted together.
    """
    out = dict(base)
    given = {_renamed(k, file): v for k, v in overrides.items()}
    if PRESET_KEY in given:
        name = given[PRESET_KEY]
        try:
            values = flatten({k: v for k, v in _preset(str(name)).items()})
        except SettingError as exc:
            raise InputError(f"expected {exc.expected}, got {toml_repr(exc.value)}",
                             file=file, field=exc.key) from None
        out.update(values)
    out.update(given)
    return out


def _renamed(key: str, file: str | Path | None) -> str:
    new = RENAMED.get(key)
    if new is None:
        return key
    where = f"{file}: " if file is not None else ""
    log.warning("%s%s is now %s (read as such)", where, key, new)
    return new


def build_scenario(flat: Mapping[str, Any], *, file: str | Path | None = None) -> Scenario:
    """A :class:`Scenario` from dotted keys (:func:`compose`'s result); any bad key or value
    is one :class:`~microtransit.errors.InputError` naming ``file`` and the key."""
    return _from_dict(Scenario, unflatten(flat), file=file)


def _from_dict(cls: type[T], data: dict[str, Any], *, file: str | Path | None) -> T:
    """Build a (nested) parameter dataclass; any bad key or value is one InputError."""
    table = _TABLES.get(cls.__name__, "")
    known = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        name = f"{table}.{key}" if table else key
        if key not in known or name == "fleet_groups":
            names = ", ".join(k for k in known if k != "fleet_groups")
            raise InputError(f"unknown key (known: {names})", file=file, field=name)
        if name == "fleet" and isinstance(value, list):  # [[fleet]] groups
            kwargs["fleet_groups"] = parse_fleet(value, file=file)
            kwargs["fleet"] = sum(g.count for g in kwargs["fleet_groups"])
            continue
        sub = _NESTED.get(name)
        if sub is not None:
            if not isinstance(value, dict):
                raise InputError(f"expected a table ([{name}]), got {toml_repr(value)}",
                                 file=file, field=name)
            value = _from_dict(sub, value, file=file)
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except SettingError as exc:
        raise InputError(f"expected {exc.expected}, got {toml_repr(exc.value)}", file=file,
                         field=exc.key) from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"[{table}] {exc}" if table else str(exc), file=file) from None


#: The settings class of each table, by its dotted name.
_NESTED: dict[str, type] = {
    "dispatch": DispatchParams,
    "dispatch.pricing": PricingParams,
    "engine": EngineParams,
    "rebalance": RebalanceParams,
    "driver": DriverParams,
}


def _drop_none(d: dict[str, Any]) -> dict[str, Any]:
    return {k: _drop_none(v) if isinstance(v, dict) else v for k, v in d.items() if v is not None}
