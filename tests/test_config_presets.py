"""Presets across tables, one way to override settings, renamed keys, TOML in and out, and
the ``run`` command's flags (docs/dispatch.md "Beyond the paper")."""

from __future__ import annotations

import logging
import math
import subprocess
import sys
import tomllib

import pytest
from typer.testing import CliRunner

from microtransit.cli import app
from microtransit.config import (
    PRESETS,
    RENAMED,
    DispatchParams,
    EngineParams,
    PricingParams,
    RebalanceParams,
    Scenario,
    flatten,
)
from microtransit.errors import InputError

# the values docs/dispatch.md states for each preset, by table
SERVICE = {"dispatch.wait_weight": 1.25, "dispatch.ride_weight": 1.15,
           "dispatch.drive_weight": 0.5, "dispatch.penalty_rule": "service",
           "dispatch.max_cg_iterations": 8, "dispatch.pricing.max_insertions": 2,
           "engine.latency": "none", "engine.reassign": "always", "engine.fleet_start": "spread"}
PAPER = {"dispatch.wait_weight": 1.0, "dispatch.ride_weight": 0.0,
         "dispatch.drive_weight": 0.0, "dispatch.penalty_rule": "paper",
         "dispatch.max_cg_iterations": 50, "dispatch.pricing.max_insertions": 3,
         "engine.latency": "epoch", "engine.reassign": "never",
         "engine.fleet_start": "idle-stops"}


def values(sc: Scenario) -> dict[str, object]:
    flat = flatten(sc.to_dict())
    return {k: flat[k] for k in SERVICE}


def service(**overrides: object) -> Scenario:
    return Scenario().with_overrides({"dispatch.preset": "service", **overrides})


# ----- presets ----------------------------------------------------------------------------


def test_preset_tables():
    assert set(PRESETS) == {"paper", "service"}
    assert flatten(PRESETS["service"]) == SERVICE
    assert flatten(PRESETS["paper"]) == PAPER


def test_the_service_preset_has_its_values_and_nothing_else():
    sc = service()
    assert sc.dispatch.preset == "service"
    assert values(sc) == SERVICE
    default = flatten(Scenario().to_dict())
    for k, v in flatten(sc.to_dict()).items():  # the keys no preset names keep their defaults
        if k not in SERVICE and k != "dispatch.preset":
            assert v == default[k], k
    assert sc.dispatch == DispatchParams.from_preset("service")
    assert sc.engine == EngineParams.from_preset("service")


def test_overrides_win_over_the_preset():
    sc = service(**{"dispatch.ride_weight": 2.0, "engine.latency": "epoch",
                    "dispatch.capacity": 3})
    assert (sc.dispatch.ride_weight, sc.engine.latency, sc.dispatch.capacity) == (2.0, "epoch", 3)
    assert values(sc) == {**SERVICE, "dispatch.ride_weight": 2.0, "engine.latency": "epoch"}
    with pytest.raises(InputError, match="ride_weight"):  # validated like any value
        service(**{"dispatch.ride_weight": -1.0})


def test_paper_preset_is_the_default():
    assert Scenario().with_overrides({"dispatch.preset": "paper"}) == Scenario()
    assert DispatchParams().preset == "paper"
    assert values(Scenario()) == PAPER


def test_a_preset_keeps_the_other_fields():
    base = Scenario(dispatch=DispatchParams(capacity=3, epoch_s=20.0, ride_weight=5.0))
    sc = base.with_overrides({"dispatch.preset": "service"})
    assert values(sc) == SERVICE
    assert (sc.dispatch.capacity, sc.dispatch.epoch_s) == (3, 20.0)
    back = sc.with_overrides({"dispatch.preset": "paper"})
    assert back == Scenario(dispatch=DispatchParams(capacity=3, epoch_s=20.0))


@pytest.mark.parametrize("name", ["best", "", "Service"])
def test_unknown_preset(name):
    with pytest.raises(InputError, match="preset"):
        Scenario().with_overrides({"dispatch.preset": name})
    with pytest.raises(ValueError, match="preset"):
        DispatchParams.from_preset(name)
    with pytest.raises(ValueError, match="preset"):
        DispatchParams(preset=name)


def test_reassigns_by_sfl():
    table = {"never": (), "sav": ("III", "IV"), "always": ("I", "II", "III", "IV")}
    for rule, sfls in table.items():
        p = EngineParams(reassign=rule)
        assert [s for s in ("I", "II", "III", "IV") if p.reassigns(s)] == list(sfls)


@pytest.mark.parametrize(("cls", "kw"), [
    (EngineParams, {"latency": "fast"}), (EngineParams, {"reassign": "sometimes"}),
    (EngineParams, {"fleet_start": "random"}), (DispatchParams, {"penalty_rule": "delta"}),
    (DispatchParams, {"ride_weight": -1.0}), (DispatchParams, {"wait_weight": math.nan}),
    (DispatchParams, {"drive_weight": math.inf}), (DispatchParams, {"ride_weight": True}),
    (DispatchParams, {"ride_weight": "1"}), (DispatchParams, {"unserved_s": -1.0}),
    (DispatchParams, {"wait_weight": 0.0, "ride_weight": 0.0, "drive_weight": 0.0}),
    (PricingParams, {"beam_width": 0}), (PricingParams, {"eps": -1.0}),
    (DispatchParams, {"pricing": {"beam_width": 3}}),
])
def test_bad_values_raise(cls, kw):
    with pytest.raises(ValueError):
        cls(**kw)


def test_one_weight_alone_is_enough():
    for w in ({"wait_weight": 0.0, "ride_weight": 1.0}, {"wait_weight": 0.0, "drive_weight": 2}):
        DispatchParams(**w)


# ----- one way to override: values valid only together are taken together ----------------


def test_overrides_apply_in_one_step():
    """A zero wait weight with a positive ride weight: refused if applied one at a time
    (no weight left above zero), valid together, as in one TOML table."""
    sc = Scenario().with_overrides({"dispatch.wait_weight": 0.0, "dispatch.ride_weight": 1.0})
    assert (sc.dispatch.wait_weight, sc.dispatch.ride_weight) == (0.0, 1.0)
    sc = Scenario().with_overrides({"rebalance.park": "anywhere", "rebalance.enabled": False})
    assert sc.rebalance == RebalanceParams(enabled=False, park="anywhere")
    with pytest.raises(InputError, match="weight"):
        Scenario().with_overrides({"dispatch.wait_weight": 0.0})


def test_override_errors_are_named_in_the_callers_words():
    with pytest.raises(InputError) as info:
        Scenario().with_overrides({"engine.latency": "fast"}, names={"engine.latency": "--x"})
    assert info.value.field == "--x"


# ----- renamed keys: still read, with one line naming the new key --------------------------


@pytest.mark.parametrize("old", sorted(RENAMED))
def test_a_renamed_key_still_works_and_says_its_new_name(old, caplog):
    new = RENAMED[old]
    value = {"dispatch.latency": "none", "dispatch.reassign": "always",
             "dispatch.fleet_start": "spread", "dispatch.vehicle_order": "index",
             "dispatch.pricing_eps": 1e-5}.get(old, 2)
    table, key = old.split(".")
    with caplog.at_level(logging.WARNING, logger="microtransit"):
        sc = Scenario.from_dict({table: {key: value}}, file="old.toml")
    assert flatten(sc.to_dict())[new] == value
    lines = [r.getMessage() for r in caplog.records]
    assert lines == [f"old.toml: {old} is now {new} (read as such)"]


def test_an_old_config_toml_reruns_identically():
    """A config.toml of the last release (flat pricing keys, engine rules in [dispatch])."""
    text = ('fleet = 3\n[dispatch]\npreset = "service"\nlatency = "none"\n'
            'reassign = "always"\nfleet_start = "spread"\nvehicle_order = "least-used"\n'
            "pricing_max_insertions = 2\npricing_candidates = 12\ncolumns_per_vehicle = 5\n"
            "pricing_beam_width = 6\npricing_positions = 3\npricing_ordering_bases = 2\n"
            "pricing_ordering_node_limit = 5000\npricing_eps = 1e-6\n"
            "pricing_vehicles_per_request = 12\n")
    assert Scenario.from_dict(tomllib.loads(text)) == service(fleet=3)


# ----- TOML ---------------------------------------------------------------------------------


@pytest.mark.parametrize("sc", [
    service(),
    service(**{"dispatch.ride_weight": 2.5, "engine.latency": "epoch",
               "dispatch.capacity": 4}),
    Scenario(dispatch=DispatchParams(preset="service")),  # a preset's name, the paper's values
    Scenario(dispatch=DispatchParams(wait_weight=0.5),
             engine=EngineParams(reassign="always", fleet_start="spread")),
    Scenario(dispatch=DispatchParams(pricing=PricingParams(beam_width=9, eps=1e-3))),
])
def test_scenario_toml_round_trip(sc):
    sc = sc.replace(fleet=3, sfl="III", rebalance=RebalanceParams(enabled=False, park="anywhere"))
    text = sc.to_toml()
    back = Scenario.from_dict(tomllib.loads(text))
    assert back == sc
    assert back.to_toml() == text


@pytest.mark.parametrize("order", ["preset first", "preset last"])
def test_toml_preset_then_overrides(order):
    lines = ['preset = "service"', "ride_weight = 2"]
    if order == "preset last":
        lines.reverse()
    sc = Scenario.from_dict(tomllib.loads("[dispatch]\n" + "\n".join(lines) + "\n"))
    assert sc == service(**{"dispatch.ride_weight": 2.0})
    assert values(sc) == {**SERVICE, "dispatch.ride_weight": 2.0}


def test_toml_without_preset_is_the_paper_with_its_keys():
    sc = Scenario.from_dict(tomllib.loads('[engine]\nlatency = "none"\n'))
    assert sc.engine == EngineParams(latency="none")
    assert sc.dispatch == DispatchParams()


def test_toml_file_with_preset(tmp_path):
    path = tmp_path / "sc.toml"
    path.write_text('fleet = 2\n[dispatch]\npreset = "service"\n[engine]\nreassign = "sav"\n')
    sc = Scenario.from_toml(path)
    assert sc == service(fleet=2, **{"engine.reassign": "sav"})


@pytest.mark.parametrize(("body", "word"), [
    ('[engine]\nlatency = "fast"', "latency"),
    ("[dispatch]\nride_weight = -1", "ride_weight"),
    ("[dispatch]\nride_weight = nan", "ride_weight"),
    ("[dispatch]\nwait_weight = inf", "wait_weight"),
    ("[dispatch]\nwait_weight = 0\nride_weight = 0\ndrive_weight = 0", "weight"),
    ('[dispatch]\npreset = "best"', "preset"),
    ('[dispatch]\npreset = "service"\n[engine]\nlatency = "fast"', "latency"),
    ('[engine]\nreassign = "maybe"', "reassign"),
    ('[engine]\nfleet_start = "corner"', "fleet_start"),
    ('[dispatch]\npenalty_rule = "delta"', "penalty_rule"),
    ('[dispatch]\nride_weight = "1"', "ride_weight"),
    ("[dispatch]\nunserved_s = -5.0", "unserved_s"),
    ("[dispatch.pricing]\nbeam_width = 0", "dispatch.pricing.beam_width"),
    ("[dispatch.pricing]\nwidth = 3", "dispatch.pricing.width"),
    ("[dispatch]\npricing = 3", "dispatch.pricing"),
    ('[dispatch]\nlatency = "fast"', "engine.latency"),  # a renamed key, checked as the new
])
def test_bad_toml_values_are_input_errors(tmp_path, body, word):
    path = tmp_path / "bad.toml"
    path.write_text(f"{body}\n")
    with pytest.raises(InputError, match=word) as info:
        Scenario.from_toml(path)
    assert info.value.file == str(path)
    with pytest.raises(InputError, match=word):
        Scenario.from_dict(tomllib.loads(path.read_text()))


def test_toml_park_anywhere_needs_rebalancing_off():
    ok = Scenario.from_dict(tomllib.loads('[rebalance]\nenabled = false\npark = "anywhere"\n'))
    assert ok.rebalance == RebalanceParams(enabled=False, park="anywhere")
    with pytest.raises(InputError, match="anywhere"):
        Scenario.from_dict(tomllib.loads('[rebalance]\npark = "anywhere"\n'))
    with pytest.raises(InputError, match="park"):
        Scenario.from_dict(tomllib.loads('[rebalance]\nenabled = false\npark = "road"\n'))


# ----- the run command ----------------------------------------------------------------------

CLI = [sys.executable, "-m", "microtransit.cli"]


def cli_run(tmp_path, data_dir, *args):
    out = tmp_path / "run"
    res = CliRunner().invoke(app, ["run", *args, "--out", str(out), "--data", str(data_dir),
                                   "--quiet"])
    assert res.exit_code == 0, (res.output, res.exception)
    config = tomllib.loads((out / "config.toml").read_text())
    return config, Scenario.from_toml(out / "config.toml")


def test_run_preset_service_writes_its_config(tmp_path, data_dir):
    config, sc = cli_run(tmp_path, data_dir, "--preset", "service")
    assert config["dispatch"]["preset"] == "service"
    assert {k: flatten(config)[k] for k in SERVICE} == SERVICE
    assert sc.dispatch == DispatchParams.from_preset("service")
    assert sc.engine == EngineParams.from_preset("service")
    assert sc.rebalance == RebalanceParams()


def test_run_flags_override_the_preset(tmp_path, data_dir):
    config, sc = cli_run(tmp_path, data_dir, "--preset", "service", "--ride-weight", "2",
                         "--latency", "epoch", "--reassign", "always", "--start", "idle-stops",
                         "--drive-weight", "0", "--wait-weight", "3")
    assert sc.dispatch == DispatchParams.from_preset(
        "service", ride_weight=2.0, drive_weight=0.0, wait_weight=3.0)
    assert sc.engine == EngineParams(latency="epoch", reassign="always",
                                     fleet_start="idle-stops")
    assert config["dispatch"]["preset"] == "service"


def test_run_rebalance_stay_parks_anywhere(tmp_path, data_dir):
    config, sc = cli_run(tmp_path, data_dir, "--rebalance", "stay", "--sfl", "III")
    assert config["rebalance"]["park"] == "anywhere"
    assert config["rebalance"]["enabled"] is False
    assert sc.rebalance.park == "anywhere"
    assert not sc.rebalance.enabled
    assert sc.dispatch == DispatchParams()
    summary = (tmp_path / "run" / "summary.json").read_text()
    assert '"audit": "passed"' in summary


def test_run_config_then_preset_flag(tmp_path, data_dir):
    # a config with the service preset, then --preset paper: the paper's values, the
    # config's other settings
    cfg = tmp_path / "in.toml"
    cfg.write_text('fleet = 2\n[dispatch]\npreset = "service"\ncapacity = 4\n')
    _config, sc = cli_run(tmp_path, data_dir, "--config", str(cfg), "--preset", "paper")
    assert sc.fleet == 2
    assert sc.dispatch == DispatchParams(capacity=4)
    assert sc.engine == EngineParams()


@pytest.mark.parametrize(("flag", "enabled", "mode", "park"), [
    ("paper", True, "paper", "idle-stops"),
    ("parked-aware", True, "parked-aware", "idle-stops"),
    ("off", False, "parked-aware", "idle-stops"),
    ("stay", False, "parked-aware", "anywhere"),
])
def test_run_rebalance_flag_keeps_the_configs_rebalance_table(tmp_path, data_dir, stops3,
                                                              flag, enabled, mode, park):
    # issue 16 item 8: --rebalance overrides what it names (enabled, mode, park), never
    # the commit_s, move_parked and window_s the --config file gives
    cfg = tmp_path / "in.toml"
    cfg.write_text("fleet = 2\nsfl = \"II\"\nservice_start_s = 25000\nservice_end_s = 26800\n"
                   "[rebalance]\nmode = \"parked-aware\"\ncommit_s = 300\nmove_parked = true\n"
                   "window_s = 1800\n")
    day = tmp_path / "day.csv"  # one request: a short day
    a, b, _ = stops3
    day.write_text("request_id,user_id,passengers,pickup_stop,dropoff_stop,t_request\n"
                   f"q1,u1,1,{a},{b},25200\n")
    config, sc = cli_run(tmp_path, data_dir, "--config", str(cfg), "--requests", str(day),
                         "--rebalance", flag)
    assert sc.rebalance == RebalanceParams(enabled=enabled, mode=mode, park=park,
                                           commit_s=300.0, move_parked=True, window_s=1800.0)
    assert config["rebalance"]["commit_s"] == 300.0
    assert config["rebalance"]["move_parked"] is True


@pytest.fixture(scope="module")
def stops3(data_dir):
    from microtransit.zone import load_zone

    return load_zone("belvedere", data_dir=data_dir).stop_id[:3]


@pytest.mark.parametrize(("args", "message"), [
    (["--preset", "best"], "preset"),
    (["--ride-weight", "-1"], "--ride-weight"),
    (["--latency", "fast"], "--latency"),
    (["--start", "corner"], "--start"),
    (["--wait-weight", "0"], "--wait-weight"),  # no weight left above 0
])
def test_bad_dispatch_flags_exit_2_with_one_line(tmp_path, args, message):
    out = tmp_path / "run"
    proc = subprocess.run([*CLI, "run", *args, "--out", str(out), "--quiet"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert message in lines[0]
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_a_request_file_is_the_whole_day_wherever_the_scenario_comes_from(tmp_path):
    # issue 16 item 9: one rule in Scenario, for TOML, grids, the CLI and the API alike
    from microtransit.schema import SettingError

    day = Scenario(requests_file="day.csv")
    # ridership = 1 is what every run of a request file records in its config.toml, so
    # those files still read back, unchanged
    written = tmp_path / "config.toml"
    written.write_text(day.to_toml())
    assert "ridership = 1" in written.read_text()
    assert Scenario.from_toml(written) == day
    for changes, key in (({"ridership": 3}, "ridership"), ({"day": "2022-08-31"}, "day"),
                         ({"ridership": 2, "day": "2022-08-31"}, "ridership")):
        with pytest.raises(SettingError, match="requests_file is the whole day") as info:
            day.replace(**changes)
        assert info.value.key == key
        with pytest.raises(SettingError):  # the file added to a scaled or dated day
            Scenario(**changes).replace(requests_file="day.csv")
