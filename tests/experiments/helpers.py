"""Shared helpers for the sweep tests: a small grid, and reading a sweep back."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from microtransit.config import Scenario
from microtransit.experiments import ResultStore, comparable, expand_seeds


def small_grid(seeds: int = 2) -> list[Scenario]:
    base = [
        Scenario(zone=z, fleet=f, sfl=sfl, ridership=1)
        for z, f in (("belvedere", 3), ("west-atlanta", 5))
        for sfl in ("I", "II", "III")
    ]
    return expand_seeds(base, seeds)


def snapshot(root: Path) -> dict[str, Any]:
    """Everything a sweep produced that must not depend on how it was run."""
    store = ResultStore(root)
    out: dict[str, Any] = {}
    for key, summary in store.summaries():
        tables = {
            p.name: pd.read_parquet(p).to_dict("list")
            for p in sorted((store.runs_dir / key).glob("*.parquet"))
        }
        config = (store.runs_dir / key / "config.toml").read_text()
        out[key] = (comparable(summary), tables, config)
    return out
