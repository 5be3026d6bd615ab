"""The decomposed master (``master_split = "components"``): its independent parts, solved
one by one, reach the optimum of the whole master, checked by hand and by brute force."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from microtransit.dispatch.master import TIE_S, Column, HighsSolver, MasterProblem


def column(vid: int, requests: tuple[int, ...], cost: float) -> Column:
    return Column(vid, tuple(sorted(requests)), cost, tuple(sorted(requests)))


def master_with(pending, vids, penalties, columns, movable=()):
    m = MasterProblem(pending, vids, penalties, HighsSolver(), movable)
    m.add(columns)
    return m


def brute_force(pending, vids, penalties, columns, movable=()):
    """The cheapest selection (one column per vehicle, each request at most once, every
    movable one exactly once), tie-breaking costs included, by trying every combination."""
    penalty = dict(zip(pending, penalties, strict=True))
    rank = {v: k for k, v in enumerate(vids)}
    per_vehicle = [[c for c in columns if c.vid == v] for v in vids]
    best = None
    for combo in itertools.product(*per_vehicle):
        covered = [n for c in combo for n in c.requests]
        if len(covered) != len(set(covered)) or not set(movable) <= set(covered):
            continue
        cost = sum(c.cost + TIE_S * rank[c.vid] * len(c.requests) for c in combo)
        cost += sum(g for n, g in penalty.items() if n not in covered)
        best = cost if best is None else min(best, cost)
    return best


def test_parts_of_a_hand_made_master():
    # vehicle 0 may take a or {a, b}; vehicle 1 only c; vehicle 2 nothing; d: no column
    cols = [column(0, (), 10.0), column(0, (1,), 40.0), column(0, (1, 2), 70.0),
            column(1, (), 5.0), column(1, (3,), 30.0), column(2, (), 0.0)]
    m = master_with([1, 2, 3, 4], [0, 1, 2], [100.0, 100.0, 20.0, 50.0], cols)
    assert m.components() == [([0], [1, 2]), ([1], [3]), ([2], [])]
    whole_status, whole = MasterProblem.solve_mip(m, 5.0, None)
    status, split, parts = m.solve_mip_by_components(5.0, None, HighsSolver)
    assert (whole_status, status, parts) == ("optimal", "optimal", 3)
    # by hand: 0 takes {a, b} (70 instead of 10 + 200), 1 keeps c unserved (5 + 20 < 30),
    # d stays unserved (50): 70 + 5 + 20 + 0 + 50
    assert split.objective == pytest.approx(145.0)
    assert split.chosen == whole.chosen
    assert split.unserved == whole.unserved == (3, 4)


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_the_parts_reach_the_optimum_of_the_whole(data):
    n_vehicles = data.draw(st.integers(1, 4))
    n_requests = data.draw(st.integers(0, 6))
    vids = list(range(10, 10 + n_vehicles))
    pending = list(range(n_requests))
    n_movable = data.draw(st.integers(0, min(2, n_requests)))
    movable, pending = pending[:n_movable], pending[n_movable:]
    penalties = data.draw(st.lists(st.floats(1.0, 500.0), min_size=len(pending),
                                   max_size=len(pending)))
    cols: list[Column] = []
    owner = {}
    for n in movable:  # each movable request has an owner whose base route keeps it
        owner[n] = data.draw(st.sampled_from(vids))
    for v in vids:
        base = tuple(n for n in movable if owner[n] == v)
        cols.append(column(v, base, data.draw(st.floats(0.0, 100.0))))
        for _ in range(data.draw(st.integers(0, 3))):
            extra = data.draw(st.lists(st.sampled_from(pending + movable), max_size=3,
                                       unique=True)) if pending or movable else []
            route = tuple(sorted(set(base) | set(extra)))
            if all((c.vid, c.codes) != (v, route) for c in cols):
                cols.append(column(v, route, data.draw(st.floats(0.0, 600.0))))
    m = master_with(pending, vids, penalties, cols, movable)
    # the parts partition the vehicles, and no column crosses two parts
    parts = m.components()
    assert sorted(v for vs, _ in parts for v in vs) == vids
    part_of = {v: k for k, (vs, _) in enumerate(parts) for v in vs}
    for k, (_, requests) in enumerate(parts):
        for c in cols:
            if set(c.requests) & set(requests):
                assert part_of[c.vid] == k
    best = brute_force(pending, vids, penalties, cols, movable)
    status, split, _ = m.solve_mip_by_components(10.0, None, HighsSolver)
    w_status, whole = m.solve_mip(10.0, None)
    assert status == w_status == "optimal"
    ties = sum(m.tie_cost(c) for c in split.chosen.values())
    assert split.objective + ties == pytest.approx(best, rel=1e-9, abs=1e-6)
    assert split.objective == pytest.approx(whole.objective, rel=1e-9, abs=1e-6)


def test_a_start_restricted_to_each_part_is_kept_when_optimal():
    # the greedy start is optimal in both parts: the split solve returns it unchanged
    cols = [column(0, (), 0.0), column(0, (1,), 10.0), column(1, (), 0.0),
            column(1, (2,), 10.0)]
    m = master_with([1, 2], [0, 1], [100.0, 100.0], cols)
    start = m.selection({0: cols[1], 1: cols[3]})
    status, sel, parts = m.solve_mip_by_components(5.0, start, HighsSolver)
    assert (status, parts) == ("optimal", 2)
    assert sel.chosen == start.chosen
    assert sel.objective == pytest.approx(20.0)
