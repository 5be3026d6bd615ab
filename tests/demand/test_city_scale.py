"""City-scale nyc-midtown mornings (``demand --scale K``): counts, stops, times, seeds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from microtransit.base.paths import SHIPPED_DATA
from microtransit.cli import app
from microtransit.demand import Demand, read_requests
from microtransit.demand.city_scale import scale_mornings
from microtransit.errors import InputError

SERVICE = (21600.0, 32400.0)


def _morning(day: str, times: list[float], seed: int) -> Demand:
    rng = np.random.default_rng(seed)
    n = len(times)
    pick = rng.integers(0, 8, size=n)
    drop = (pick + 1 + rng.integers(0, 7, size=n)) % 9
    stamp = day.replace("-", "")
    ids = tuple(f"{stamp}-{k + 1:04d}" for k in range(n))
    return Demand("grid", ids, ids, np.ones(n, dtype=np.int64), pick, drop,
                  np.asarray(times), ("",) * n, day)


@pytest.fixture
def mornings() -> dict[str, Demand]:
    # times at the window's edges, so jitter has to be redrawn
    return {
        "2013-01-02": _morning("2013-01-02", [21600.0, 21700.0, 30000.0, 32400.0], 1),
        "2013-01-03": _morning("2013-01-03", [21600.0, 25000.0, 32300.0], 2),
        "2013-01-04": _morning("2013-01-04", [22000.0, 32400.0], 3),
    }


def test_k1_is_the_base_morning(mornings: dict[str, Demand]) -> None:
    assert scale_mornings(mornings, 1, seed=5, service=SERVICE) is mornings["2013-01-03"]


def test_counts_stops_times(mornings: dict[str, Demand]) -> None:
    base = mornings["2013-01-03"]
    d = scale_mornings(mornings, 7, seed=3, service=SERVICE)
    assert d.n_requests == 7 * len(base)
    assert d.day == "2013-01-03"
    assert len(set(d.request_id)) == d.n_requests
    # the base morning is inside, unchanged
    kept = {r.request_id: r for r in d}
    for r in base:
        assert kept[r.request_id].t_request == r.t_request
        assert (kept[r.request_id].pickup, kept[r.request_id].dropoff) == (r.pickup, r.dropoff)
    source = {r.request_id: r for m in mornings.values() for r in m}
    drawn = [r for r in d if "-x" in r.request_id]
    assert len(drawn) == 6 * len(base)
    for r in drawn:
        src = source[r.request_id.split("-x")[0]]
        assert (r.pickup, r.dropoff, r.passengers) == (src.pickup, src.dropoff, src.passengers)
        assert abs(r.t_request - src.t_request) <= 300
        assert r.t_request == int(r.t_request)  # whole seconds, as the taxi times
        assert r.source_day == src.request_id[:4] + "-" + src.request_id[4:6] + "-" + \
            src.request_id[6:8]
    assert d.t_request.min() >= SERVICE[0]
    assert d.t_request.max() <= SERVICE[1]


def test_seeded(mornings: dict[str, Demand]) -> None:
    a = scale_mornings(mornings, 20, seed=11, service=SERVICE)
    b = scale_mornings(mornings, 20, seed=11, service=SERVICE)
    c = scale_mornings(mornings, 20, seed=12, service=SERVICE)
    assert a.request_id == b.request_id
    assert np.array_equal(a.t_request, b.t_request)
    assert not (a.request_id == c.request_id and np.array_equal(a.t_request, c.t_request))


def test_draws_with_replacement_and_from_every_morning(mornings: dict[str, Demand]) -> None:
    d = scale_mornings(mornings, 40, seed=0, service=SERVICE)
    sources = [r.request_id.split("-x")[0] for r in d if "-x" in r.request_id]
    assert len(set(sources)) < len(sources)  # 117 draws from 9 trips repeat
    assert {s[:8] for s in sources} == {"20130102", "20130103", "20130104"}


def test_bad_arguments(mornings: dict[str, Demand]) -> None:
    with pytest.raises(InputError, match="scale"):
        scale_mornings(mornings, 0, service=SERVICE)
    with pytest.raises(InputError, match="2013-01-09"):
        scale_mornings(mornings, 2, base_day="2013-01-09", service=SERVICE)


def test_cli_on_the_shipped_mornings(tmp_path: Path) -> None:
    from microtransit.zone import load_zone

    zone = load_zone("nyc-midtown", data_dir=SHIPPED_DATA)
    runner = CliRunner()
    one, plain, three = tmp_path / "k1.csv", tmp_path / "day.csv", tmp_path / "k3.csv"
    data = ["--data", str(SHIPPED_DATA)]
    for args in (["--scale", "1", "--out", str(one)], ["--day", "2013-01-03", "--out", str(plain)],
                 ["--scale", "3", "--seed", "4", "--out", str(three)]):
        res = runner.invoke(app, ["demand", "nyc-midtown", *args, *data])
        assert res.exit_code == 0, res.output
    assert one.read_bytes() == plain.read_bytes()
    d = read_requests(three, zone, service=SERVICE)  # validates stops and the window
    assert d.n_requests == 3 * 3192
    assert d.pickup.max() < zone.n_stops
    assert d.dropoff.max() < zone.n_stops


def test_cli_refuses_scale_elsewhere(tmp_path: Path) -> None:
    out = tmp_path / "x.csv"
    res = CliRunner().invoke(app, ["demand", "belvedere", "--scale", "2", "--out", str(out)])
    assert isinstance(res.exception, InputError)  # main() turns it into exit code 2
    assert "--scale" in str(res.exception)
    assert not out.exists()
