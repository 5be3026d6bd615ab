"""``run --config F`` with bad ``[[fleet]]`` groups, and a request no vehicle can carry:
one line naming the file (where known), the key or row, exit 2, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest

from .conftest import Refuse

VAN = '[[fleet]]\ntype = "van"\ncount = 2\n'

CASES: dict[str, tuple[str, tuple[str, ...]]] = {
    "overlapping-shifts": (VAN + "shift = [[21600, 40000], [39000, 50000]]\n",
                           ("scenario.toml", "field 'fleet[1].shift'", "overlap")),
    "break-longer-than-shift": (
        VAN + "shift = [21600, 23400]\n"
        "breaks = [{length_s = 3600, earliest_s = 21600, latest_s = 21600}]\n",
        ("field 'fleet[1].breaks[1]'", "longer (3600 s) than the shift (1800 s)")),
    "break-outside-shift": (
        VAN + "shift = [21600, 46800]\n"
        "breaks = [{length_s = 1800, earliest_s = 50000, latest_s = 52000}]\n",
        ("field 'fleet[1].breaks[1]'", "does not fall within one shift")),
    "break-without-shift": (VAN + "breaks = [{length_s = 1800, earliest_s = 36000, "
                            "latest_s = 43200}]\n", ("field 'fleet[1].breaks[1]'", "shift")),
    "break-latest-before-earliest": (
        VAN + "shift = [21600, 46800]\n"
        "breaks = [{length_s = 1800, earliest_s = 40000, latest_s = 36000}]\n",
        ("field 'fleet[1].breaks[1].latest_s'", "before earliest_s")),
    "break-unknown-key": (VAN + "shift = [21600, 46800]\nbreaks = [{length = 1800}]\n",
                          ("field 'fleet[1].breaks[1].length'", "unknown key")),
    "shift-reversed": (VAN + "shift = [46800, 21600]\n",
                       ("field 'fleet[1].shift'", "not before its end")),
    "shift-one-number": (VAN + "shift = [21600]\n", ("field 'fleet[1].shift'",)),
    "negative-count": ('[[fleet]]\ntype = "van"\ncount = -1\n',
                       ("field 'fleet[1].count'", "got -1")),
    "count-true": ('[[fleet]]\ntype = "van"\ncount = true\n', ("field 'fleet[1].count'",)),
    "no-vehicle-at-all": ('[[fleet]]\ntype = "van"\ncount = 0\n', ("field 'fleet'", "no vehicle")),
    "negative-seats": (VAN + "seats = -2\n", ("field 'fleet[1].seats'",)),
    "no-place": (VAN + "seats = 0\nwheelchair_places = 0\n",
                 ("field 'fleet[1].seats'", "at least one place")),
    "unknown-type": ('[[fleet]]\ntype = "bus"\ncount = 2\n',
                     ("field 'fleet[1].type'",
                      "unknown vehicle type 'bus'", "van")),
    "missing-type": ("[[fleet]]\ncount = 2\n", ("field 'fleet[1].type'", "missing")),
    "unknown-group-key": (VAN + "colour = 'red'\n", ("field 'fleet[1].colour'", "unknown key")),
    "second-group-bad": (VAN + '[[fleet]]\ntype = "sedan"\ncount = 1.5\n',
                         ("field 'fleet[2].count'",)),
    "unknown-start-stop": (VAN + 'start_stop = "nope"\n',
                           ("field 'fleet[1].start_stop'", "unknown stop id 'nope'")),
    "unknown-end-stop": (VAN + 'end_stop = "nope"\n',
                         ("field 'fleet[1].end_stop'", "unknown stop id 'nope'")),
    "group-too-small-for-a-generated-group": (
        '[[fleet]]\ntype = "sedan"\ncount = 3\nseats = 1\n', ("needs 2 seat(s)",)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_fleet_groups(refuse: Refuse, work: Path, data_dir: Path, case: str) -> None:
    # every mistake names the scenario file, also a stop id checked against the zone later
    text, says = CASES[case]
    Path("scenario.toml").write_text(text)
    refuse("run", "--quiet", "--config", "scenario.toml", "--out", "r", "--data", data_dir,
           says=("scenario.toml", *says))


@pytest.mark.parametrize("key", ["start_stop", "end_stop"])
@pytest.mark.parametrize("command", [("plan", "--out", "p", "--max-fleet", "3"),
                                     ("serve", "--port", "0", "--dir", "state")])
def test_unknown_group_stop_named_before_plan_or_serve_starts(
        refuse: Refuse, work: Path, data_dir: Path, command: tuple[str, ...], key: str) -> None:
    # checked against the zone before any worker starts or the service's store opens
    Path("fleet.toml").write_text(VAN + f'{key} = "nope"\n')
    refuse(*command, "--config", "fleet.toml", "--data", data_dir,
           says=("fleet.toml", f"field 'fleet[1].{key}'", "unknown stop id 'nope'"))


HEADER = "request_id,user_id,passengers,pickup_stop,dropoff_stop,t_request,wheelchair\n"


@pytest.mark.parametrize(("rows", "fleet", "says"), [
    pytest.param("a,u,1,510003,510009,30000,false\nb,u,1,510003,510009,30060,true\n",
                 '[[fleet]]\ntype = "shuttle"\ncount = 2\n',
                 ("day.csv", "row 2", "field 'wheelchair'", "needs a wheelchair place"),
                 id="wheelchair-but-no-place"),
    pytest.param("a,u,3,510003,510009,30000,true\n",
                 '[[fleet]]\ntype = "van"\ncount = 1\nseats = 1\n',
                 ("day.csv", "row 1", "a wheelchair place and 2 seat(s)"),
                 id="wheelchair-group-too-big"),
    pytest.param("a,u,1,510003,510009,30000,maybe\n", '[[fleet]]\ntype = "van"\ncount = 1\n',
                 ("day.csv", "row 1", "field 'wheelchair'", "true or false"),
                 id="wheelchair-not-a-bool"),
    pytest.param("a,u,1,510003,510009,30000,true\n", "fleet = 2\n",
                 ("needs a wheelchair place", "[[fleet]]"), id="wheelchair-with-fleet-n"),
])
def test_request_no_vehicle_can_carry(refuse: Refuse, work: Path, data_dir: Path, rows: str,
                                      fleet: str, says: tuple[str, ...]) -> None:
    Path("day.csv").write_text(HEADER + rows)
    Path("scenario.toml").write_text('requests_file = "day.csv"\n' + fleet)
    refuse("run", "--quiet", "--config", "scenario.toml", "--out", "r", "--data", data_dir,
           says=says)
