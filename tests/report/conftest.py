"""A fake sweep directory for the report tests, built once with the stand-in simulator."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from microtransit.experiments import paper_grid, run_sweep

_TESTS = str(Path(__file__).resolve().parents[1])
if _TESTS not in sys.path:
    sys.path.append(_TESTS)


@pytest.fixture(scope="session")
def fake_sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from experiments.standin import fake_run

    root = tmp_path_factory.mktemp("fake_sweep")
    res = run_sweep(paper_grid(seeds=3), root, run_fn=fake_run)
    assert res.done == 18 * 3 + 54
    return root
