"""Shared helpers for the sweep tests: a small grid, and reading a sweep back."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from microtransit.config import Scenario
from microtransit.experiments import ResultStore, expand_seeds
from microtransit.experiments.store import comparable


def small_grid(seeds: int = 2) -> list[Scenario]:
    base = [
        Scenario(zone=z, fleet=f, sfl=sfl, ridership=1)
        for z, f in (("belvedere", 3), ("west-atlanta", 5))
        for sfl in ("I", "II", "III")
    ]
    return expand_seeds(base, seeds)


# timing columns of the run tables: compute time, not results
TIMING_COLUMNS = {"solve_s"}


def _plain(df: pd.DataFrame) -> dict[str, list[Any]]:
    """Columns as lists, NaN as None (NaN != NaN would make equal tables differ)."""
    df = df.drop(columns=[c for c in df.columns if c in TIMING_COLUMNS])
    return {c: [None if pd.isna(v) else v for v in df[c].tolist()] for c in df.columns}


def snapshot(root: Path) -> dict[str, Any]:
    """Everything a sweep produced that must not depend on how it was run."""
    store = ResultStore(root)
    out: dict[str, Any] = {}
    for key, summary in store.summaries():
        tables = {
            p.name: _plain(pd.read_parquet(p))
            for p in sorted((store.runs_dir / key).glob("*.parquet"))
        }
        config = (store.runs_dir / key / "config.toml").read_text()
        out[key] = (comparable(summary), tables, config)
    return out
