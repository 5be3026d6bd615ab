"""Exact counts on the real study zones (raw data or the shipped inputs)."""

from __future__ import annotations

from pathlib import Path

import pytest

from microtransit.demand import load_demand, synthetic_history

from .conftest import load_real_zone

EXPECTED = {"belvedere": (39, 43, 78, 117), "west-atlanta": (82, 89, 164, 246)}


@pytest.mark.parametrize("name", ["belvedere", "west-atlanta"])
def test_paper_counts(shared_data: Path, name: str) -> None:
    zone = load_real_zone(name, shared_data)
    trips, users, two, three = EXPECTED[name]
    hist = synthetic_history(zone, seed=0)
    base = load_demand(zone, history=hist)
    assert (base.n_requests, base.n_users) == (trips, users)
    assert {k for k in base.kind} <= {"station", "direct"}
    assert "station" in base.kind  # both zones have rail stations
    d2, d3 = (load_demand(zone, ridership=k, history=hist) for k in (2, 3))
    assert (d2.n_requests, d3.n_requests) == (two, three)
    assert set(base.request_id) <= set(d2.request_id)
    assert users < d2.n_users < d3.n_users
