"""A command's options applied by the library (config.apply_options): the command line only
parses; the --rebalance names, the whole-day rule of a request file and the one-step
overrides are the library's, with errors naming the flags a command gives."""

from __future__ import annotations

import pytest

from microtransit.config import Scenario, apply_options, check_whole_day
from microtransit.errors import InputError

FLAGS = {"ridership": "--ridership", "day": "--day", "requests_file": "--requests",
         "rebalance": "--rebalance", "dispatch.wait_weight": "--wait-weight"}


@pytest.mark.parametrize(("name", "enabled", "mode", "park"), [
    ("paper", True, "paper", "idle-stops"), ("parked-aware", True, "parked-aware", "idle-stops"),
    ("off", False, "parked-aware", "idle-stops"), ("stay", False, "parked-aware", "anywhere")])
def test_rebalance_names_set_only_their_keys(name, enabled, mode, park):
    base = Scenario.from_dict({"rebalance": {"mode": "parked-aware", "window_s": 1800}})
    sc = apply_options(base, {"fleet": 7, "seed": None}, rebalance=name)
    r = sc.rebalance
    assert (r.enabled, r.mode, r.park, r.window_s) == (enabled, mode, park, 1800.0)
    assert (sc.fleet, sc.seed) == (7, 0)  # None: not given


def test_options_valid_only_together_apply_in_one_step():
    sc = apply_options(Scenario(), {"dispatch.wait_weight": 0.0, "dispatch.ride_weight": 1.0})
    assert (sc.dispatch.wait_weight, sc.dispatch.ride_weight) == (0.0, 1.0)


def test_errors_name_the_flags():
    with pytest.raises(InputError, match="field '--rebalance': must be paper, parked-aware, "
                                         "off or stay"):
        apply_options(Scenario(), {}, rebalance="sometimes", names=FLAGS)
    with pytest.raises(InputError, match="field '--wait-weight'"):
        apply_options(Scenario(), {"dispatch.wait_weight": -1.0}, names=FLAGS)


def test_a_request_file_is_the_whole_day_and_the_error_says_where_from():
    given = {"requests_file": "day.csv", "ridership": 2, "day": "2022-08-31"}
    with pytest.raises(InputError) as err:
        check_whole_day(Scenario(), given, names=FLAGS)
    assert str(err.value) == ("field '--ridership': a request file is the whole day: "
                              "--ridership and --day cannot be given with it")
    with pytest.raises(InputError) as err:
        apply_options(Scenario(ridership=3), {"requests_file": "day.csv"}, file="s.toml",
                      names=FLAGS)
    assert str(err.value) == ("s.toml, field 'ridership': a request file (--requests) is the "
                              "whole day: ridership cannot be given with it")
    # without a request file there is nothing to check; with one alone, it is the day
    check_whole_day(Scenario(ridership=3), {"ridership": 2})
    sc = apply_options(Scenario(), {"requests_file": "day.csv", "ridership": None})
    assert (sc.requests_file, sc.ridership) == ("day.csv", 1)
