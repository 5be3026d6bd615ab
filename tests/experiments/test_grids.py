from __future__ import annotations

from pathlib import Path

import pytest

from microtransit.config import Scenario
from microtransit.errors import InputError
from microtransit.experiments import grid_from_toml, paper_grid


def test_paper_grid_has_72_scenarios_and_seeds_only_for_sfl_one() -> None:
    grid = paper_grid(seeds=10)
    assert len(grid) == 18 * 10 + 54
    distinct = {(s.zone, s.fleet, s.sfl, s.ridership) for s in grid}
    assert len(distinct) == 72
    assert {(s.zone, s.fleet) for s in grid} == {
        ("belvedere", 3), ("belvedere", 4), ("belvedere", 5),
        ("west-atlanta", 5), ("west-atlanta", 6), ("west-atlanta", 7),
    }
    for s in grid:
        if s.sfl != "I":
            assert s.seed == 0
    seeds = sorted(s.seed for s in grid if (s.zone, s.fleet, s.sfl, s.ridership)
                   == ("belvedere", 3, "I", 2))
    assert seeds == list(range(10))
    assert len(paper_grid(seeds=1)) == 72


def test_paper_grid_keeps_base_parameters() -> None:
    base = Scenario().replace(dispatcher="insertion")
    assert all(s.dispatcher == "insertion" for s in paper_grid(seeds=2, base=base))


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "grid.toml"
    p.write_text(text)
    return p


def test_toml_grid_product_seeds_and_nested_axes(tmp_path: Path) -> None:
    p = _write(tmp_path, """
seeds = 3
[base]
dispatcher = "insertion"
rebalance = { window_s = 1800.0 }

[[product]]
zone = "belvedere"
fleet = [3, 4]
sfl = ["I", "III"]
rebalance.mode = ["paper", "parked-aware"]

[[product]]
zone = "west-atlanta"
fleet = 6
sfl = "I"
seed = [7, 8]
""")
    grid = grid_from_toml(p)
    first = [s for s in grid if s.zone == "belvedere"]
    # 2 fleets x (3 seeds of SFL I + 1 of SFL III) x 2 modes
    assert len(first) == 2 * (3 + 1) * 2
    assert {s.rebalance.mode for s in first} == {"paper", "parked-aware"}
    assert all(s.rebalance.window_s == 1800.0 and s.dispatcher == "insertion" for s in grid)
    second = [s for s in grid if s.zone == "west-atlanta"]
    assert sorted(s.seed for s in second) == [7, 8]  # explicit seeds are not expanded
    assert len(grid_from_toml(p, seeds=1)) == 2 * 2 * 2 + 2


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("[[product]]\nfleet = [3, 0]\n", "product[1].fleet"),
        ("[[product]]\nsfl = 'I'\n[[product]]\nsfl = ['II', 'V']\n", "product[2].sfl"),
        ("[[product]]\nfleets = [3]\n", "product[1].fleets"),
        ("[[product]]\nrebalance.mode = ['paper', 'greedy']\n", "product[1].rebalance.mode"),
        ("[[product]]\nrebalance.speed = [1]\n", "product[1].rebalance.speed"),
        ("[[product]]\nfleet = ['3']\n", "product[1].fleet"),
        ("[[product]]\nridership = []\n", "product[1].ridership"),
        ("seeds = 0\n", "seeds"),
        ("[base]\nridership = 4\n", "base.ridership"),
        ("colour = 1\n", "colour"),
        ("[[product]]\nservice_start_s = [80000.0]\n", "product[1].service_start_s"),
    ],
)
def test_toml_grid_errors_name_file_and_field(tmp_path: Path, text: str, field: str) -> None:
    p = _write(tmp_path, text)
    with pytest.raises(InputError) as info:
        grid_from_toml(p)
    assert info.value.file == str(p)
    assert info.value.field == field
    assert str(p) in str(info.value)


def test_toml_grid_syntax_error_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="invalid TOML"):
        grid_from_toml(_write(tmp_path, "[[product]\n"))
    with pytest.raises(InputError, match="not found"):
        grid_from_toml(tmp_path / "nope.toml")
