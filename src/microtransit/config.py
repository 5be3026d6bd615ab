"""Frozen parameter dataclasses for every part of the system, with TOML in and out.

Defaults are those of the paper (Table "Relevant Experimental Parameters") and of
docs/design.md §1-§10; each field's comment says where a value comes from.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar

import tomli_w

from microtransit.errors import InputError

HOUR = 3600.0

SFL = Literal["I", "II", "III", "IV"]
SFLS: tuple[SFL, ...] = ("I", "II", "III", "IV")


@dataclass(frozen=True)
class DispatchParams:
    """RTDARS / RTDARS-SAV column generation (docs/design.md §5)."""

    epoch_s: float = 30.0  # l, paper (Riley et al. 2019)
    delta_s: float = 420.0  # delta, penalty scale, paper
    penalty_cap: float = 1e6  # g_n never above this: keeps the LP well conditioned
    capacity: int = 6  # Q_shuttle, persons
    ride_factor: float = 2.0  # ride time <= max(ride_factor * direct, direct + ride_slack_s)
    ride_slack_s: float = 600.0
    dwell_s: float = 30.0  # dwell at a stop visit with boarding or alighting
    time_limit_s: float = 30.0  # column generation + MIP budget per epoch (= l)
    mip_time_limit_s: float = 5.0  # the final MIP's own limit inside that budget
    max_cg_iterations: int = 50
    pricing_max_insertions: int = 3  # new requests a priced route may add (search depth)
    pricing_candidates: int = 12  # requests tried per vehicle, ranked by dual and proximity
    columns_per_vehicle: int = 5  # negative columns added per vehicle per pricing round
    solver: str = "highs"  # LP/MIP backend: "highs" or "ortools" (extra: microtransit[ortools])
    # ----- beyond the paper (docs/dispatch.md "Beyond the paper") -----
    preset: str = "paper"  # the named bundle these values started from: "paper" | "service"
    # route cost c_r = wait_weight * waiting + ride_weight * in-vehicle time of every
    # request + drive_weight * vehicle driving time (all in seconds; the paper: 1, 0, 0)
    wait_weight: float = 1.0
    ride_weight: float = 0.0
    drive_weight: float = 0.0
    # unserved penalty g_n: "paper" = delta * 2^(age / 10 l); "service" = what serving n
    # next epoch costs at least, plus unserved_s seconds of waiting (never cheaper to defer)
    penalty_rule: Literal["paper", "service"] = "paper"
    unserved_s: float = 3600.0
    # when a plan takes effect: "epoch" = at the next epoch start (the paper's l), "none" =
    # at the decision time, the epoch start
    latency: Literal["epoch", "none"] = "epoch"
    # may a request assigned but not yet picked up move to another vehicle?
    # "never" (the paper), "sav" (only at SFL III/IV), "always"
    reassign: Literal["never", "sav", "always"] = "never"
    # where the fleet starts: round-robin over the idle stops (the paper) or spread evenly
    # over all stops
    fleet_start: Literal["idle-stops", "spread"] = "idle-stops"

    def __post_init__(self) -> None:
        _positive(self, "epoch_s", "delta_s", "penalty_cap", "ride_factor", "time_limit_s")
        if self.capacity < 1:
            raise ValueError("capacity must be at least 1")
        if self.dwell_s < 0 or self.ride_slack_s < 0:
            raise ValueError("dwell_s and ride_slack_s must be non-negative")
        _choice(self, "preset", tuple(PRESETS))
        _choice(self, "penalty_rule", ("paper", "service"))
        _choice(self, "latency", ("epoch", "none"))
        _choice(self, "reassign", ("never", "sav", "always"))
        _choice(self, "fleet_start", ("idle-stops", "spread"))
        for name in ("wait_weight", "ride_weight", "drive_weight", "unserved_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not (
                    math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, not {value!r}")
        if self.wait_weight + self.ride_weight + self.drive_weight <= 0:
            raise ValueError("at least one of wait_weight, ride_weight, drive_weight must be > 0")

    @classmethod
    def from_preset(cls, name: str, **overrides: Any) -> DispatchParams:
        """The preset's values (``"paper"`` or ``"service"``), then ``overrides``."""
        if name not in PRESETS:
            raise ValueError(f"preset must be one of {', '.join(PRESETS)}, not {name!r}")
        return cls(**{**PRESETS[name], "preset": name, **overrides})

    def with_preset(self, name: str) -> DispatchParams:
        """These parameters with the preset's values (its other fields kept)."""
        if name not in PRESETS:
            raise ValueError(f"preset must be one of {', '.join(PRESETS)}, not {name!r}")
        return dataclasses.replace(self, **PRESETS[name], preset=name)

    def reassigns(self, sfl: str) -> bool:
        """Whether requests assigned but not picked up may move, at this SFL."""
        return self.reassign == "always" or (self.reassign == "sav" and sfl in ("III", "IV"))


#: Named bundles of dispatch settings. ``paper`` is the paper's RTDARS (the case study
#: and ``sweep paper`` use it); ``service`` bundles the options that serve riders best on
#: the nyc-midtown mornings (measured in docs/dispatch.md).
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {
        "wait_weight": 1.0,
        "ride_weight": 0.0,
        "drive_weight": 0.0,
        "penalty_rule": "paper",
        "latency": "epoch",
        "reassign": "never",
        "fleet_start": "idle-stops",
        "pricing_max_insertions": 3,
        "max_cg_iterations": 50,
    },
    "service": {
        "wait_weight": 1.25,
        "ride_weight": 1.15,
        "drive_weight": 0.5,
        "penalty_rule": "service",
        "latency": "none",
        "reassign": "always",
        "fleet_start": "spread",
        "pricing_max_insertions": 2,
        "max_cg_iterations": 8,
    },
}


@dataclass(frozen=True)
class RebalanceParams:
    """MPC rebalancing of idle shuttles (docs/design.md §7)."""

    enabled: bool = True
    window_s: float = HOUR  # L
    mode: Literal["paper", "parked-aware"] = "paper"
    # where an idle vehicle may wait: only at idle stops (the paper), or "anywhere" (it
    # stays where it became idle: no repositioning at all, as FleetPy's runs without a
    # repositioning module; only with enabled = false)
    park: Literal["idle-stops", "anywhere"] = "idle-stops"

    def __post_init__(self) -> None:
        _positive(self, "window_s")
        if self.mode not in ("paper", "parked-aware"):
            raise ValueError(f"rebalance mode must be 'paper' or 'parked-aware', not {self.mode!r}")
        _choice(self, "park", ("idle-stops", "anywhere"))
        if self.park == "anywhere" and self.enabled:
            raise ValueError("park = 'anywhere' needs enabled = false: rebalancing moves idle "
                             "vehicles to idle stops")


@dataclass(frozen=True)
class DriverParams:
    """Human driver response (docs/design.md §6)."""

    response_threshold_s: float = 300.0  # Delta
    response_times_file: str | None = None  # a CSV of seconds; None = the shipped default set


@dataclass(frozen=True)
class Scenario:
    """One simulated day: zone, fleet, functionality level, demand and seed."""

    zone: str = "belvedere"
    fleet: int = 4
    sfl: SFL = "I"
    ridership: int = 1
    seed: int = 0
    dispatcher: Literal["cg", "insertion"] = "cg"
    day: str | None = None  # a day of the zone's history instead of the scaled base day
    requests_file: str | None = None
    service_start_s: float = 6 * HOUR
    service_end_s: float = 19 * HOUR
    dispatch: DispatchParams = field(default_factory=DispatchParams)
    rebalance: RebalanceParams = field(default_factory=RebalanceParams)
    driver: DriverParams = field(default_factory=DriverParams)

    def __post_init__(self) -> None:
        if self.fleet < 1:
            raise ValueError("fleet must be at least 1")
        if self.sfl not in SFLS:
            raise ValueError(f"sfl must be one of {', '.join(SFLS)}, not {self.sfl!r}")
        if self.ridership not in (1, 2, 3):
            raise ValueError("ridership must be 1, 2 or 3")
        if self.dispatcher not in ("cg", "insertion"):
            raise ValueError("dispatcher must be 'cg' or 'insertion'")
        if not self.service_start_s < self.service_end_s:
            raise ValueError("service_start_s must be before service_end_s")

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
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return _drop_none(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, file: str | Path | None = None) -> Scenario:
        return _from_dict(cls, data, file=file)

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    @classmethod
    def from_toml(cls, path: str | Path) -> Scenario:
        return cls.from_dict(read_toml(path), file=path)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, turning a missing file or syntax error into an InputError."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise InputError("file not found", file=path) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"invalid TOML: {exc}", file=path) from None


T = TypeVar("T")


def _from_dict(cls: type[T], data: dict[str, Any], *, file: str | Path | None) -> T:
    """Build a (nested) parameter dataclass, naming unknown or bad fields."""
    known = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in known:
            raise InputError(f"unknown parameter for {cls.__name__}", file=file, field=key)
        sub = _NESTED.get(key)
        nested = sub is not None and isinstance(value, dict)
        kwargs[key] = _from_dict(sub, value, file=file) if nested else value  # type: ignore[arg-type]
    try:
        if cls is DispatchParams and "preset" in kwargs:  # the preset, then the other keys
            return DispatchParams.from_preset(kwargs.pop("preset"), **kwargs)  # type: ignore[return-value]
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise InputError(str(exc), file=file) from None


_NESTED: dict[str, type] = {
    "dispatch": DispatchParams,
    "rebalance": RebalanceParams,
    "driver": DriverParams,
}


def _drop_none(d: dict[str, Any]) -> dict[str, Any]:
    return {k: _drop_none(v) if isinstance(v, dict) else v for k, v in d.items() if v is not None}


def _choice(obj: object, name: str, allowed: tuple[str, ...]) -> None:
    value = getattr(obj, name)
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(allowed)}, not {value!r}")


def _positive(obj: object, *names: str) -> None:
    for name in names:
        if not getattr(obj, name) > 0:
            raise ValueError(f"{name} must be positive")
