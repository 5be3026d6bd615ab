"""nyc-midtown taxi trips mapped to the nearest virtual stop."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from microtransit.demand import load_demand, nyc_requests, nyc_trip_files
from microtransit.errors import InputError
from microtransit.zone import Zone, zone_from_matrix

from .conftest import load_real_zone

HEADER = "id,ptime,plat,plong,dtime,dlat,dlong,p_node,d_node\n"


@pytest.fixture
def three_stops() -> Zone:
    lat = np.array([40.750, 40.760, 40.770])
    lon = np.array([-73.990, -73.980, -73.970])
    t = np.array([[0.0, 100, 200], [100, 0, 100], [200, 100, 0]])
    return zone_from_matrix("nyc-midtown", t, t * 10, stop_lat=lat, stop_lon=lon,
                            stop_ids=["11", "22", "33"], idle_stops=np.array([1]))


def _data(tmp_path: Path, name: str, rows: list[str]) -> Path:
    folder = tmp_path / "nyc_midtown_taxi" / "trips"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / name).write_text(HEADER + "".join(r + "\n" for r in rows))
    return tmp_path


def test_mapping_times_and_drops(three_stops: Zone, tmp_path: Path) -> None:
    data = _data(tmp_path, "m.csv", [
        # taxi 7 twice: ids repeat, requests are named by row
        "7,2013-01-02 06:00:30,40.7501,-73.9901,x,40.7699,-73.9701,11,33",
        "7,2013-01-02 07:15:00,40.7601,-73.9799,x,40.7502,-73.9898,99,11",
        "8,2013-01-02 08:00:00,40.7600,-73.9800,x,40.7601,-73.9801,22,22",  # same stop
        "9,2013-01-02 09:30:00,40.7500,-73.9900,x,40.7600,-73.9800,11,22",  # after 09:00
    ])
    d, stats = nyc_requests(three_stops, data)
    assert d.request_id == ("20130102-0001", "20130102-0002")
    assert d.user_id == d.request_id
    assert list(d.pickup) == [0, 1]
    assert list(d.dropoff) == [2, 0]
    assert list(d.t_request) == [6 * 3600 + 30, 7 * 3600 + 900]
    assert list(d.passengers) == [1, 1]
    assert d.day == "2013-01-02"
    assert (stats.trips, stats.kept, stats.dropped_same_stop,
            stats.dropped_outside_service) == (4, 2, 1, 1)
    assert stats.same_as_source_node == 0.75  # 3 of the 4 kept ends
    assert 5 < stats.walk_median_m < 30
    assert stats.walk_max_m < 30


def test_day_selection_and_errors(three_stops: Zone, tmp_path: Path) -> None:
    row = "1,2013-01-03 06:10:00,40.75,-73.99,x,40.77,-73.97,1,2"
    data = _data(tmp_path, "b.csv", [row])
    _data(tmp_path, "a.csv", [row.replace("01-03", "01-04")])
    assert list(nyc_trip_files(data)) == ["2013-01-03", "2013-01-04"]  # by date
    assert nyc_requests(three_stops, data)[0].day == "2013-01-03"
    assert nyc_requests(three_stops, data, day_file="a")[0].day == "2013-01-04"
    assert load_demand(three_stops, day="2013-01-04", data_dir=data).day == "2013-01-04"
    with pytest.raises(InputError, match="no nyc-midtown morning"):
        nyc_requests(three_stops, data, day_file="2013-02-01")
    with pytest.raises(InputError, match="ridership must be 1"):
        load_demand(three_stops, ridership=2, data_dir=data)
    _data(tmp_path, "c.csv", [row.replace("01-03", "01-05"),
                              "2,2013-01-05 06:20:00,north,-73.99,x,40.77,-73.97,1,2"])
    with pytest.raises(InputError, match="coordinate") as info:
        nyc_requests(three_stops, data, day_file="c.csv")
    assert (info.value.row, info.value.field) == (2, "plat")


@pytest.mark.data
def test_real_mornings(raw_data: Path) -> None:
    zone = load_real_zone("nyc-midtown", raw_data)
    mornings = nyc_trip_files(raw_data)
    assert len(mornings) == 3
    for day in mornings:
        d, s = nyc_requests(zone, raw_data, day_file=day)
        assert s.kept + s.dropped_same_stop + s.dropped_outside_service == s.trips
        assert d.n_requests == s.kept > 2500
        assert d.t_request.min() >= 6 * 3600
        assert d.t_request.max() <= 9 * 3600
        assert s.walk_p95_m < 300  # the stops cover Midtown densely
