"""``sweep F --out D``: a grid TOML that is wrong, or a place that is not a sweep's.

The grid is read before any worker starts and before ``D`` is created (docs/experiments.md),
so a refused grid leaves no sweep directory behind.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from .conftest import Refuse

GOOD_PRODUCT = '[[product]]\nzone = "belvedere"\nfleet = 3\nsfl = "II"\n'

GRIDS: dict[str, tuple[str, tuple[str, ...]]] = {
    "no-product": ("seeds = 2\n", ("field 'product'", "[[product]]")),
    "no-product-only-base": ('[base]\nfleet = 3\n', ("field 'product'",)),
    "empty-file": ("", ("field 'product'",)),
    "empty-product-list": ("product = []\n", ("field 'product'",)),
    "product-not-tables": ("product = [1, 2]\n", ("field 'product'",)),
    "product-a-table": ("[product]\nfleet = 3\n", ("field 'product'",)),
    "unknown-top-key": ("grids = 1\n" + GOOD_PRODUCT, ("field 'grids'", "unknown")),
    "seeds-zero": ("seeds = 0\n" + GOOD_PRODUCT, ("field 'seeds'",)),
    "seeds-word": ('seeds = "ten"\n' + GOOD_PRODUCT, ("field 'seeds'",)),
    "seeds-bool": ("seeds = true\n" + GOOD_PRODUCT, ("field 'seeds'",)),
    # as plan --seeds (issue 16 item 11): billions of seeds enumerated for hours, silently
    "seeds-huge": ("seeds = 5000000000\n" + GOOD_PRODUCT, ("field 'seeds'", "1 to 1000")),
    "base-not-table": ("base = 3\n" + GOOD_PRODUCT, ("field 'base'",)),
    "base-bad-value": ("[base]\nfleet = 0\n" + GOOD_PRODUCT, ("field 'base.fleet'",)),
    "base-unknown": ("[base]\nfleets = 3\n" + GOOD_PRODUCT, ("field 'base.fleets'",)),
    "fleet-zero": ("[[product]]\nfleet = [3, 0]\n", ("field 'product[1].fleet'",)),
    "fleet-word": ('[[product]]\nfleet = ["3"]\n', ("field 'product[1].fleet'",)),
    "fleet-float": ("[[product]]\nfleet = [2.5]\n", ("field 'product[1].fleet'",)),
    "fleet-empty-list": ("[[product]]\nfleet = []\n", ("field 'product[1].fleet'", "empty")),
    "sfl-unknown": ('[[product]]\nsfl = ["I", "V"]\n', ("field 'product[1].sfl'",)),
    "zone-number": ("[[product]]\nzone = 5\n", ("field 'product[1].zone'",)),
    "unknown-field": ("[[product]]\nfleets = [3]\n", ("field 'product[1].fleets'",)),
    "unknown-nested": ('[[product]]\n"dispatch.epoch" = [30]\n',
                       ("field 'product[1].dispatch.epoch'",)),
    "unknown-table": ('[[product]]\n"congestion.b" = [1]\n',
                      ("field 'product[1].congestion.b'",)),
    "nested-bad-value": ('[[product]]\n"dispatch.capacity" = [0]\n',
                         ("field 'product[1].dispatch.capacity'",)),
    "nested-nan": ('[[product]]\n"dispatch.dwell_s" = [nan]\n',
                   ("field 'product[1].dispatch.dwell_s'",)),
    "nested-not-table": ("[[product]]\ndispatch = [3]\n", ("field 'product[1].dispatch'",)),
    "bad-second-product": (GOOD_PRODUCT + '[[product]]\nridership = [4]\n',
                           ("field 'product[2].ridership'",)),
    "invalid-toml": ("[[product]\nfleet = 3\n", ("invalid TOML",)),
    # issue 16 item 9: r1/r2/r3 runs of one request file were three labels on one demand
    "requests-and-ridership-levels": ('[[product]]\nrequests_file = "day.csv"\n'
                                      "ridership = [1, 2, 3]\n",
                                      ("field 'product[1].ridership'",
                                       "requests_file is the whole day")),
    "base-requests-product-ridership": ('[base]\nrequests_file = "day.csv"\n[[product]]\n'
                                        "ridership = [1, 2]\n",
                                        ("field 'product[1].ridership'",)),
    "base-day-product-requests": ('[base]\nday = "2022-08-31"\n[[product]]\n'
                                  'requests_file = ["day.csv"]\n',
                                  ("field 'base.day'", "requests_file is the whole day")),
    "base-requests-and-day": ('[base]\nrequests_file = "day.csv"\nday = "2022-08-31"\n'
                              + GOOD_PRODUCT,
                              ("field 'base.day'", "requests_file is the whole day")),
}


@pytest.mark.parametrize("case", list(GRIDS))
def test_bad_grid(refuse: Refuse, work: Path, case: str) -> None:
    text, says = GRIDS[case]
    Path("grid.toml").write_text(text)
    refuse("sweep", "grid.toml", "--out", "sw", "--executor", "serial",
           says=("grid.toml", *says))


def test_grid_is_a_directory(refuse: Refuse, work: Path) -> None:
    Path("grid.toml").mkdir()
    refuse("sweep", "grid.toml", "--out", "sw", says="is a directory")


def test_grid_binary(refuse: Refuse, work: Path) -> None:
    Path("grid.toml").write_bytes(bytes(range(256)))
    refuse("sweep", "grid.toml", "--out", "sw", says=("grid.toml", "not a text file"))


def test_grid_missing(refuse: Refuse, work: Path) -> None:
    refuse("sweep", "grid.toml", "--out", "sw", says=("grid.toml", "file not found"))


def test_out_is_an_existing_file(refuse: Refuse, work: Path) -> None:
    Path("grid.toml").write_text(GOOD_PRODUCT)
    Path("results.csv").write_text("a,b\n1,2\n")
    refuse("sweep", "grid.toml", "--out", "results.csv", says=("results.csv", "--out"))


def test_out_holds_foreign_files(refuse: Refuse, work: Path) -> None:
    Path("grid.toml").write_text(GOOD_PRODUCT)
    Path("d").mkdir()
    Path("d", "ch1.tex").write_text("\\chapter{One}\n")
    refuse("sweep", "grid.toml", "--out", "d", says="ch1.tex")


@pytest.mark.parametrize(("flags", "says"), [
    pytest.param(("--executor", "bogus"), "field 'executor'", id="unknown-executor"),
    pytest.param(("--executor", "serial", "--scheduler", "tcp://127.0.0.1:1"),
                 "--scheduler needs --executor dask", id="scheduler-without-dask"),
    pytest.param(("--executor", "process", "--scheduler", "tcp://127.0.0.1:1"),
                 "--scheduler needs --executor dask", id="scheduler-with-process"),
    pytest.param(("--executor", "dask", "--scheduler", "foo"),
                 "not a Dask scheduler address: 'foo'", id="scheduler-no-port"),
    pytest.param(("--executor", "dask", "--scheduler", "http://127.0.0.1:8786"),
                 "expected tcp://HOST:PORT", id="scheduler-http"),
    pytest.param(("--executor", "dask", "--scheduler", "tcp://127.0.0.1:99999"),
                 "field 'scheduler'", id="scheduler-port-out-of-range"),
    pytest.param(("--workers", "0"), "--workers", id="zero-workers"),
    pytest.param(("--seeds", "0"), "--seeds", id="zero-seeds"),
    pytest.param(("--seeds", "5000000000"), "field '--seeds'", id="huge-seeds"),
])
def test_bad_sweep_flags(refuse: Refuse, work: Path, flags: tuple[str, ...], says: str) -> None:
    Path("grid.toml").write_text(GOOD_PRODUCT)
    refuse("sweep", "grid.toml", "--out", "sw", *flags, says=says)


def test_paper_sweep_huge_seeds(refuse: Refuse, work: Path) -> None:
    refuse("sweep", "paper", "--out", "sw", "--seeds", "5000000000", says="field '--seeds'")
