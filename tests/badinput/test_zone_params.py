"""``zone build belvedere --params F``: a ZoneParams TOML with a bad value, key or file.

Every ZoneParams field gets the bad values its schema rule must refuse (``schema_cases``);
the one line names the file and the key. The params are read before the zone is built,
so no case builds (or caches) anything.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import tomli_w

from microtransit.zone.params import ZoneParams

from .conftest import Refuse
from .schema_cases import field_cases


def _build(refuse: Refuse, data_dir: Path, *, says: tuple[str, ...] | str,
           command: str = "build") -> str:
    return refuse("zone", command, "belvedere", "--data", data_dir, "--params", "params.toml",
                  says=says)


@pytest.mark.parametrize(("name", "value"), [
    pytest.param(name, value, id=cid) for cid, name, value in field_cases(ZoneParams)])
def test_every_field_refuses_bad_values(refuse: Refuse, work: Path, data_dir: Path,
                                        name: str, value: Any) -> None:
    Path("params.toml").write_text(tomli_w.dumps({name: value}))
    _build(refuse, data_dir, says=("params.toml", f"field '{name}'", "expected"))


@pytest.mark.parametrize(("text", "says"), [
    pytest.param("congestion_c = 1.0\n", ("field 'congestion_c'", "unknown"), id="unknown-key"),
    pytest.param("[congestion]\nb = 1.3\n", ("field 'congestion'", "unknown"),
                 id="unknown-table"),
    pytest.param("[speed_local_kmh]\n", ("field 'speed_local_kmh'", "got a table"),
                 id="empty-table-for-float"),
    pytest.param("congestion_b = -inf\n", ("field 'congestion_b'", "got -inf"), id="minus-inf"),
    pytest.param("speed_local_kmh = 40.2\nspeed_local_kmh = 50\n", ("invalid TOML",),
                 id="duplicate-key"),
    pytest.param("speed_local_kmh = \n", ("invalid TOML",), id="missing-value"),
    pytest.param("speed_local_kmh: 40\n", ("invalid TOML",), id="yaml-syntax"),
])
def test_hand_written(refuse: Refuse, work: Path, data_dir: Path, text: str,
                      says: tuple[str, ...]) -> None:
    Path("params.toml").write_text(text)
    _build(refuse, data_dir, says=("params.toml", *says))


def test_zone_show_reads_params_too(refuse: Refuse, work: Path, data_dir: Path) -> None:
    Path("params.toml").write_text("congestion_b = 0\n")
    _build(refuse, data_dir, says="field 'congestion_b'", command="show")


def test_binary_params(refuse: Refuse, work: Path, data_dir: Path) -> None:
    Path("params.toml").write_bytes(b"\x1f\x8b\x08\x00\xff\xfe\xfd")
    _build(refuse, data_dir, says=("params.toml", "not a text file"))


def test_params_is_a_directory(refuse: Refuse, work: Path, data_dir: Path) -> None:
    Path("params.toml").mkdir()
    _build(refuse, data_dir, says=("params.toml", "is a directory"))


def test_params_missing(refuse: Refuse, work: Path, data_dir: Path) -> None:
    _build(refuse, data_dir, says=("params.toml", "file not found"))
