"""Dispatch presets: values, overrides, TOML in and out, and the ``run`` command's flags."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import tomllib

import pytest
from typer.testing import CliRunner

from microtransit.cli import app
from microtransit.config import PRESETS, DispatchParams, RebalanceParams, Scenario
from microtransit.errors import InputError

# the values docs/dispatch.md states for each preset
SERVICE = {"wait_weight": 1.25, "ride_weight": 1.15, "drive_weight": 0.5,
           "penalty_rule": "service", "latency": "none", "reassign": "always",
           "fleet_start": "spread", "pricing_max_insertions": 2, "max_cg_iterations": 8}
PAPER = {"wait_weight": 1.0, "ride_weight": 0.0, "drive_weight": 0.0,
         "penalty_rule": "paper", "latency": "epoch", "reassign": "never",
         "fleet_start": "idle-stops", "pricing_max_insertions": 3,
         "max_cg_iterations": 50}


def values(params: DispatchParams) -> dict[str, object]:
    return {k: getattr(params, k) for k in SERVICE}


# ----- presets ----------------------------------------------------------------------------


def test_preset_tables():
    assert set(PRESETS) == {"paper", "service"}
    assert PRESETS["service"] == SERVICE
    assert PRESETS["paper"] == PAPER


def test_from_preset_service_has_the_preset_values():
    p = DispatchParams.from_preset("service")
    assert p.preset == "service"
    assert values(p) == SERVICE
    # the fields no preset names keep their defaults
    d = DispatchParams()
    for f in dataclasses.fields(DispatchParams):
        if f.name not in SERVICE and f.name != "preset":
            assert getattr(p, f.name) == getattr(d, f.name), f.name


def test_overrides_win_over_the_preset():
    p = DispatchParams.from_preset("service", ride_weight=2.0, latency="epoch", capacity=3)
    assert (p.ride_weight, p.latency, p.capacity, p.preset) == (2.0, "epoch", 3, "service")
    assert values(p) == {**SERVICE, "ride_weight": 2.0, "latency": "epoch"}
    # an override is validated like any value
    with pytest.raises(ValueError, match="ride_weight"):
        DispatchParams.from_preset("service", ride_weight=-1.0)


def test_paper_preset_is_the_default():
    assert DispatchParams.from_preset("paper") == DispatchParams()
    assert DispatchParams().preset == "paper"
    assert values(DispatchParams()) == PAPER


def test_with_preset_keeps_the_other_fields():
    base = DispatchParams(capacity=3, epoch_s=20.0, ride_weight=5.0)
    p = base.with_preset("service")
    assert values(p) == SERVICE
    assert p.preset == "service"
    assert (p.capacity, p.epoch_s) == (3, 20.0)
    back = p.with_preset("paper")
    assert back == DispatchParams(capacity=3, epoch_s=20.0)


@pytest.mark.parametrize("name", ["best", "", "Service"])
def test_unknown_preset(name):
    with pytest.raises(ValueError, match="preset"):
        DispatchParams.from_preset(name)
    with pytest.raises(ValueError, match="preset"):
        DispatchParams().with_preset(name)
    with pytest.raises(ValueError, match="preset"):
        DispatchParams(preset=name)


def test_reassigns_by_sfl():
    table = {"never": (), "sav": ("III", "IV"), "always": ("I", "II", "III", "IV")}
    for rule, sfls in table.items():
        p = DispatchParams(reassign=rule)
        assert [s for s in ("I", "II", "III", "IV") if p.reassigns(s)] == list(sfls)


@pytest.mark.parametrize("kw", [
    {"latency": "fast"}, {"reassign": "sometimes"}, {"fleet_start": "random"},
    {"penalty_rule": "delta"}, {"ride_weight": -1.0}, {"wait_weight": math.nan},
    {"drive_weight": math.inf}, {"ride_weight": True}, {"ride_weight": "1"},
    {"unserved_s": -1.0}, {"wait_weight": 0.0, "ride_weight": 0.0, "drive_weight": 0.0},
])
def test_bad_values_raise(kw):
    with pytest.raises(ValueError):
        DispatchParams(**kw)


def test_one_weight_alone_is_enough():
    for w in ({"wait_weight": 0.0, "ride_weight": 1.0}, {"wait_weight": 0.0, "drive_weight": 2}):
        DispatchParams(**w)


# ----- TOML ---------------------------------------------------------------------------------


@pytest.mark.parametrize("dispatch", [
    DispatchParams.from_preset("service"),
    DispatchParams.from_preset("service", ride_weight=2.5, latency="epoch", capacity=4),
    DispatchParams(preset="service"),  # the name of a preset, every value the paper's
    DispatchParams(wait_weight=0.5, reassign="always", fleet_start="spread"),
])
def test_scenario_toml_round_trip(dispatch):
    sc = Scenario(fleet=3, sfl="III", dispatch=dispatch,
                  rebalance=RebalanceParams(enabled=False, park="anywhere"))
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
    assert sc.dispatch == DispatchParams.from_preset("service", ride_weight=2.0)
    assert values(sc.dispatch) == {**SERVICE, "ride_weight": 2.0}
    assert sc.dispatch.preset == "service"


def test_toml_without_preset_is_the_paper_with_its_keys():
    sc = Scenario.from_dict(tomllib.loads('[dispatch]\nlatency = "none"\n'))
    assert sc.dispatch == DispatchParams(latency="none")
    assert sc.dispatch.preset == "paper"


def test_toml_file_with_preset(tmp_path):
    path = tmp_path / "sc.toml"
    path.write_text('fleet = 2\n[dispatch]\npreset = "service"\nreassign = "always"\n')
    sc = Scenario.from_toml(path)
    assert sc.fleet == 2
    assert sc.dispatch == DispatchParams.from_preset("service", reassign="always")


@pytest.mark.parametrize(("body", "word"), [
    ('latency = "fast"', "latency"),
    ("ride_weight = -1", "ride_weight"),
    ("ride_weight = nan", "ride_weight"),
    ("wait_weight = inf", "wait_weight"),
    ("wait_weight = 0\nride_weight = 0\ndrive_weight = 0", "weight"),
    ('preset = "best"', "preset"),
    ('preset = "service"\nlatency = "fast"', "latency"),
    ('reassign = "maybe"', "reassign"),
    ('fleet_start = "corner"', "fleet_start"),
    ('penalty_rule = "delta"', "penalty_rule"),
    ('ride_weight = "1"', "ride_weight"),
    ("unserved_s = -5.0", "unserved_s"),
])
def test_bad_toml_values_are_input_errors(tmp_path, body, word):
    path = tmp_path / "bad.toml"
    path.write_text(f"[dispatch]\n{body}\n")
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
    d = config["dispatch"]
    assert d["preset"] == "service"
    assert {k: d[k] for k in SERVICE} == SERVICE
    assert sc.dispatch == DispatchParams.from_preset("service")
    assert sc.rebalance == RebalanceParams()


def test_run_flags_override_the_preset(tmp_path, data_dir):
    config, sc = cli_run(tmp_path, data_dir, "--preset", "service", "--ride-weight", "2",
                         "--latency", "epoch", "--reassign", "always", "--start", "idle-stops",
                         "--drive-weight", "0", "--wait-weight", "3")
    assert sc.dispatch == DispatchParams.from_preset(
        "service", ride_weight=2.0, latency="epoch", reassign="always",
        fleet_start="idle-stops", drive_weight=0.0, wait_weight=3.0)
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
