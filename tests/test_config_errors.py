"""Unknown keys in a scenario config: an InputError that names the key (and the file)."""

from __future__ import annotations

import pytest

from microtransit.config import Scenario
from microtransit.errors import InputError


@pytest.mark.parametrize(
    ("data", "key", "known"),
    [
        ({"fleets": 3}, "fleets", "zone"),
        ({"dispatch": {"detla_s": 1}}, "dispatch.detla_s", "epoch_s"),
        ({"rebalance": {"mod": "paper"}}, "rebalance.mod", "enabled"),
        ({"driver": {"x": 1}}, "driver.x", "response_threshold_s"),
    ],
)
def test_unknown_key_is_named(data, key, known):
    with pytest.raises(InputError) as info:
        Scenario.from_dict(data)
    err = info.value
    assert err.field == key
    assert err.file is None
    assert err.row is None
    assert err.reason.startswith("unknown key (known: ")
    assert known in err.reason  # the message lists the keys the table does know
    # no file: the message is "<field>: <reason>"
    assert str(err) == f"field '{key}': {err.reason}"


def test_unknown_key_next_to_known_ones():
    # a valid key before the typo does not hide it
    with pytest.raises(InputError) as info:
        Scenario.from_dict({"fleet": 3, "dispatch": {"capacity": 4, "detla_s": 1}})
    assert info.value.field == "dispatch.detla_s"


def test_known_nested_keys_still_load():
    # the counterpart of the cases above: the correctly spelt keys are accepted
    sc = Scenario.from_dict({"fleet": 3, "rebalance": {"mode": "paper"}})
    assert sc.fleet == 3
    assert sc.rebalance.mode == "paper"


@pytest.mark.parametrize(
    ("body", "key"),
    [
        ("fleets = 3\n", "fleets"),
        ("[dispatch]\ndetla_s = 1\n", "dispatch.detla_s"),
        ('[rebalance]\nmod = "paper"\n', "rebalance.mod"),
        ("[driver]\nx = 1\n", "driver.x"),
    ],
)
def test_from_toml_unknown_key_names_the_file(tmp_path, body, key):
    path = tmp_path / "scenario.toml"
    path.write_text(body)
    with pytest.raises(InputError) as info:
        Scenario.from_toml(path)
    err = info.value
    assert err.file == str(path)
    assert err.field == key
    assert str(err).startswith(f"{path}, field '{key}': unknown key")
