"""A HiGHS object reused from this process's idle ones solves bit for bit as a new one."""

from __future__ import annotations

import numpy as np
import pytest

from microtransit.dispatch import master
from microtransit.dispatch.master import HighsSolver

from .test_mip_enumeration import random_master


def rounds(seed):
    """A master solved as column generation does: LP, more columns, LP, ..., then the MIP
    (HiGHS's, not the enumeration); every value and dual it gave."""
    rng = np.random.default_rng(seed)
    masks, costs, n_rows = random_master(rng, 6, 3, 18)
    s = HighsSolver(enumeration_nodes=0)
    s.add_rows([1.0] * n_rows, [1.0] * n_rows)
    seen = []
    for part in (range(9), range(9, 14), range(14, len(masks))):  # x_n and keep first
        starts, index = [], []
        for j in part:
            starts.append(len(index))
            index += [r for r in range(n_rows) if masks[j] >> r & 1]
        s.add_columns([costs[j] for j in part], starts, index, [1.0] * len(index))
        lp = s.solve_lp(5.0)
        seen.append((lp.ok, lp.objective, lp.col_value, lp.row_dual, lp.iterations))
    mip = s.solve_mip(5.0, None)
    seen.append((mip.status, mip.objective, mip.col_value))
    return seen


@pytest.mark.parametrize("seed", range(12))
def test_a_reused_highs_object_solves_as_a_new_one(seed, monkeypatch):
    monkeypatch.setattr(master, "_idle_highs", [])
    monkeypatch.setattr(master, "HIGHS_KEPT", 0)  # every object new
    new = rounds(seed)
    monkeypatch.setattr(master, "HIGHS_KEPT", 8)
    for other in range(3):  # objects that solved other masters, then cleared
        rounds(1000 + other)
    assert master._idle_highs, "no object was kept for reuse"
    assert rounds(seed) == new  # bit for bit: values, duals, iterations
