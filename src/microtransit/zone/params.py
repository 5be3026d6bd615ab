"""Parameters of zone building: speeds by road class, congestion, snapping and joining.

Road classes follow the GDOT functional classification (``F_SYSTEM``): 1 interstate,
2 other freeway / expressway, 3 principal arterial, 4 minor arterial, 5 major collector,
6 minor collector, 7 local. Class 0 is an access link from an off-network stop to the road.

Default free-flow speeds are the usual posted limits of those classes in metro Atlanta
(interstates 60 mph, freeways 55, principal arterials 40, minor arterials 35, collectors 30,
local streets 25), in km/h. They are a stand-in for the routing engine the paper used
(Graphhopper on OpenStreetMap). An edge of an OpenStreetMap extract tagged with
``maxspeed`` keeps its own speed; only untagged edges use these (docs/zones.md,
"OpenStreetMap extracts", maps each OSM ``highway`` class to its key).

Congestion (docs/design.md §2): a free-flow time ``f`` becomes ``a + b * f``. The paper fitted
``a`` and ``b`` by linear regression to pilot GPS traces that are not public. The defaults
``a = 0 s`` and ``b = 1.3`` say "congested trips take 30 % longer than free flow at posted
speeds", which absorbs signals, turns and stops that a posted-speed model ignores; a zero
intercept keeps a zero-length trip at zero time. Change them when local GPS data exists.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from microtransit.base.toml import read_toml
from microtransit.errors import InputError
from microtransit.schema import SettingError, check_fields, setting, toml_repr

ACCESS_CLASS = 0
LOCAL_CLASS = 7
CLASS_NAMES = {
    0: "access link",
    1: "interstate",
    2: "freeway/expressway",
    3: "principal arterial",
    4: "minor arterial",
    5: "major collector",
    6: "minor collector",
    7: "local",
}


_SPEED: dict[str, Any] = {"lo": 0.0, "lo_open": True, "hi": 200.0, "unit": "km/h"}


@dataclass(frozen=True)
class ZoneParams:
    """How a zone is built from road and stop data (defaults documented in the module)."""

    # F_SYSTEM 1, 60 mph
    speed_interstate_kmh: float = setting(96.6, "float", **_SPEED)
    # F_SYSTEM 2, 55 mph
    speed_freeway_kmh: float = setting(88.5, "float", **_SPEED)
    # F_SYSTEM 3, 40 mph
    speed_principal_arterial_kmh: float = setting(64.4, "float", **_SPEED)
    # F_SYSTEM 4, 35 mph
    speed_minor_arterial_kmh: float = setting(56.3, "float", **_SPEED)
    # F_SYSTEM 5, 30 mph
    speed_major_collector_kmh: float = setting(48.3, "float", **_SPEED)
    # F_SYSTEM 6, 30 mph
    speed_minor_collector_kmh: float = setting(48.3, "float", **_SPEED)
    # F_SYSTEM 7 and unmatched OSM edges, 25 mph
    speed_local_kmh: float = setting(40.2, "float", **_SPEED)
    # access link length = straight line x this
    access_circuity: float = setting(1.3, "float", lo=1.0, hi=10.0)
    # Access links are driven at local-street speed (speed_local_kmh).
    # t = a + b * t_freeflow (road-network zones)
    congestion_a_s: float = setting(0.0, "float", lo=0.0, hi=3600.0, unit="s")
    congestion_b: float = setting(1.3, "float", lo=0.0, lo_open=True, hi=10.0)
    # matrix zones: the matrix is used as given
    matrix_congestion_a_s: float = setting(0.0, "float", lo=0.0, hi=3600.0, unit="s")
    matrix_congestion_b: float = setting(1.0, "float", lo=0.0, lo_open=True, hi=10.0)
    # a stop farther from every road gets an access link
    snap_tolerance_m: float = setting(25.0, "float", lo=0.0, hi=100_000.0, unit="m")
    # OSM edge midpoint to GDOT line, for the road class
    class_match_m: float = setting(20.0, "float", lo=0.0, hi=100_000.0, unit="m")
    # and their directions must agree this well
    class_match_angle_deg: float = setting(30.0, "float", lo=0.0, hi=90.0, unit="degrees")
    # An arterial/collector GDOT line end this close to another one meets it (a T-junction
    # drawn a little short); crossings without a shared vertex never meet.
    gdot_endpoint_join_m: float = setting(25.0, "float", lo=0.0, hi=100_000.0, unit="m")
    # GDOT vertex to OSM node, when two networks are joined
    network_join_m: float = setting(20.0, "float", lo=0.0, hi=100_000.0, unit="m")
    # road network kept around the zone polygon
    crop_buffer_m: float = setting(2000.0, "float", lo=0.0, hi=100_000.0, unit="m")
    # idle stops of a zone without hints (k-centre on times)
    matrix_idle_stops: int = setting(4, "int", lo=1, hi=1000)

    def __post_init__(self) -> None:
        check_fields(self, "")

    def speed_mps(self, road_class: np.ndarray) -> np.ndarray:
        """Free-flow speed in m/s of each edge from its road class (0..7)."""
        table = np.array([
            self.speed_local_kmh,  # 0: access links at local-street speed
            self.speed_interstate_kmh,
            self.speed_freeway_kmh,
            self.speed_principal_arterial_kmh,
            self.speed_minor_arterial_kmh,
            self.speed_major_collector_kmh,
            self.speed_minor_collector_kmh,
            self.speed_local_kmh,
        ]) / 3.6
        return np.asarray(table[np.asarray(road_class, dtype=np.int64)], dtype=np.float64)

    def replace(self, **changes: Any) -> ZoneParams:
        """A copy with ``changes`` applied, validated again."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Every parameter as a plain dict, as the zone cache and a zone's metadata record it."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, file: str | Path | None = None) -> ZoneParams:
        """Build from a dict (a parsed TOML); an unknown key or bad value is one
        :class:`~microtransit.errors.InputError` naming ``file`` and the key."""
        known = {f.name for f in dataclasses.fields(cls)}
        for key in data:
            if key not in known:
                raise InputError("unknown zone parameter", file=file, field=key)
        try:
            return cls(**data)
        except SettingError as exc:
            raise InputError(f"expected {exc.expected}, got {toml_repr(exc.value)}", file=file,
                             field=exc.key) from None
        except (TypeError, ValueError) as exc:
            raise InputError(str(exc), file=file) from None

    @classmethod
    def from_toml(cls, path: str | Path) -> ZoneParams:
        """Read a ZoneParams TOML (``zone build --params``); errors as :meth:`from_dict`."""
        return cls.from_dict(read_toml(path), file=path)
