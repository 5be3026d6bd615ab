"""Human driver response times ``D`` (docs/design.md §6, paper Section 4.2).

The pilot's 1,619 observed response times are not public; the paper gives their mean
(43.14 s), median (18 s) and threshold (every value at most ``Delta`` = 300 s), kept in
:mod:`microtransit.paper` (``RESPONSE_*``). The
default set is made in three deterministic steps:

1. *Fit* a lognormal truncated to ``(0, 300]`` whose mean and median are the published
   ones: for a given ``sigma`` the median equation fixes ``mu`` (one root), and ``sigma``
   is then the root of the mean equation (nested Brent solves, :func:`fit_truncated_lognormal`).
2. *Draw* 1,619 values by inverse-CDF sampling with the fixed seed ``RESPONSE_SEED`` and
   round them to whole seconds (the pilot's logs are timestamps), at least 1 s.
3. *Adjust* the sample, rank-preserving, so its statistics are exactly the published ones:
   a piecewise-linear map sends the sample median to 18 s (values below it scaled toward
   0, values above it toward 300 s), then the upper half is stretched about 18 s by the
   factor that brings the sum to ``round(43.14 * 1619)`` s, and the rounding residue is
   spread as +-1 s over the largest values. The median stays 18 s, every value stays in
   [1, 300] s, and the mean is 69,844 / 1,619 = 43.1402 s.

The set is computed on first use and cached (read-only array).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from scipy.optimize import brentq

# the standard normal's cdf, quantile and log cdf: what scipy.stats.norm computes them
# with, without importing scipy.stats (0.6 s of CPU in every process of a sweep)
from scipy.special import log_ndtr, ndtr, ndtri

from microtransit._types import FloatArray
from microtransit.errors import InputError
from microtransit.paper import (
    RESPONSE_COUNT,
    RESPONSE_MEAN_S,
    RESPONSE_MEDIAN_S,
    RESPONSE_THRESHOLD_S,
)

if TYPE_CHECKING:
    from microtransit.config import Scenario

RESPONSE_SEED = 20220831
COLUMN_NAMES = ("response_s", "response_time_s", "seconds", "response_time", "delay_s")


@dataclass(frozen=True)
class ResponseFit:
    """The fitted truncated lognormal and the statistics of the drawn and final sets."""

    mu: float
    sigma: float
    upper_s: float
    raw_mean_s: float  # the rounded draw, before adjustment
    raw_median_s: float
    mean_s: float  # the shipped set
    median_s: float
    max_s: float
    n: int


def _trunc_median(mu: float, sigma: float, upper: float) -> float:
    zu = (math.log(upper) - mu) / sigma
    return math.exp(mu + sigma * ndtri(0.5 * ndtr(zu)))


def _trunc_mean(mu: float, sigma: float, upper: float) -> float:
    zu = (math.log(upper) - mu) / sigma
    # In logs: exp(mu + sigma^2 / 2) alone overflows for large sigma.
    return math.exp(mu + 0.5 * sigma**2 + log_ndtr(zu - sigma) - log_ndtr(zu))


def fit_truncated_lognormal(
    mean_s: float = RESPONSE_MEAN_S, median_s: float = RESPONSE_MEDIAN_S,
    upper_s: float = RESPONSE_THRESHOLD_S,
) -> tuple[float, float]:
    """``(mu, sigma)`` of the lognormal truncated to ``(0, upper_s]`` with this mean and median.

    Raises
    ------
    ValueError
        If no such distribution exists (the mean must lie between the median and the
        mean reachable as ``sigma`` grows).
    """
    if not 0 < median_s < mean_s < upper_s:
        raise ValueError("need 0 < median < mean < upper for a right-skewed fit")

    def mu_for(sigma: float) -> float:
        # The truncated median rises with mu: bracket it in log space.
        lo, hi = math.log(median_s) - 10 * sigma, math.log(median_s) + 10 * sigma
        return float(brentq(lambda mu: math.log(_trunc_median(mu, sigma, upper_s))
                            - math.log(median_s), lo, hi, xtol=1e-14))

    def gap(sigma: float) -> float:
        return _trunc_mean(mu_for(sigma), sigma, upper_s) - mean_s

    lo, hi = 1e-3, 1.0
    while gap(hi) < 0:
        hi *= 2
        if hi > 32:
            raise ValueError(f"no truncated lognormal has mean {mean_s} and median {median_s}")
    sigma = float(brentq(gap, lo, hi, xtol=1e-14))
    return mu_for(sigma), sigma


def _draw(mu: float, sigma: float, upper: float, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    u = rng.random(n)
    fu = ndtr((math.log(upper) - mu) / sigma)
    x = np.exp(mu + sigma * ndtri(u * fu))
    return np.clip(np.rint(x), 1, upper)


def _adjust(x: np.ndarray, mean_s: float, median_s: float, upper: float) -> np.ndarray:
    s = np.sort(x)
    n = len(s)
    if n % 2 == 0:
        raise ValueError("the exact-median adjustment needs an odd number of values")
    mid = n // 2
    m = s[mid]
    lo = s <= m
    # Step a: piecewise-linear, monotone map sending the median to median_s.
    y = np.where(lo, s * (median_s / m), median_s + (s - m) * (upper - median_s) / (upper - m))
    y = np.clip(np.rint(y), 1, upper)
    y[mid] = median_s
    target = round(mean_s * n)
    up = np.arange(n) > mid

    def total(c: float) -> float:
        z = np.clip(np.rint(median_s + c * (y[up] - median_s)), median_s, upper)
        return float(y[~up].sum() + z.sum())

    # Step b: stretch the upper half about the median (monotone in c).
    c_lo, c_hi = 0.0, 1.0
    while total(c_hi) < target and c_hi < 1e3:
        c_hi *= 2
    for _ in range(100):
        c = 0.5 * (c_lo + c_hi)
        c_lo, c_hi = (c, c_hi) if total(c) < target else (c_lo, c)
    c = c_hi if abs(total(c_hi) - target) <= abs(total(c_lo) - target) else c_lo
    y[up] = np.clip(np.rint(median_s + c * (y[up] - median_s)), median_s, upper)
    # Step c: spread the rounding residue over the largest values, one second each.
    residue = int(target - y.sum())
    step = 1 if residue > 0 else -1
    k = n - 1
    while residue != 0 and k > mid:
        if median_s < y[k] + step <= upper and y[k] + step >= median_s:
            y[k] += step
            residue -= step
        k -= 1
        if k == mid and residue != 0:
            k = n - 1
    return np.sort(y)


@lru_cache(maxsize=1)
def _default() -> tuple[FloatArray, ResponseFit]:
    mean, median, cap = RESPONSE_MEAN_S, RESPONSE_MEDIAN_S, RESPONSE_THRESHOLD_S
    mu, sigma = fit_truncated_lognormal(mean, median, cap)
    raw = _draw(mu, sigma, cap, RESPONSE_COUNT, RESPONSE_SEED)
    values = _adjust(raw, mean, median, cap).astype(np.float64)
    values.setflags(write=False)
    fit = ResponseFit(mu, sigma, cap, float(raw.mean()), float(np.median(raw)),
                      float(values.mean()), float(np.median(values)), float(values.max()),
                      len(values))
    return values, fit


def default_response_times() -> FloatArray:
    """The default response-time set ``D``: 1,619 whole seconds, mean 43.14 s, median 18 s.

    Sorted ascending, read-only, identical on every call and every machine.
    """
    return _default()[0]


def default_response_fit() -> ResponseFit:
    """How the default set was made: fitted ``(mu, sigma)``, raw and final statistics."""
    return _default()[1]


def read_response_times(
    path: str | Path, *, threshold_s: float = RESPONSE_THRESHOLD_S
) -> FloatArray:
    """Load a response-time log: a CSV of seconds, one value a row.

    The file has one column (a header line is optional), or a column named one of
    ``response_s``, ``response_time_s``, ``seconds``, ``response_time``, ``delay_s``.

    Raises
    ------
    InputError
        For a missing file, no values, or a value that is missing, not a number,
        negative or above ``threshold_s`` (naming its 1-based data row).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("file not found", file=path)
    try:
        raw = pd.read_csv(path, header=None, dtype=str, keep_default_na=False,
                          na_filter=False, skip_blank_lines=True)
    except pd.errors.EmptyDataError:
        raise InputError("no response times in file", file=path) from None
    except Exception as exc:
        raise InputError(f"cannot read CSV: {exc}", file=path) from None
    data, col, field = _response_column(raw, path)
    values = []
    for row, v in enumerate(data.iloc[:, col].tolist(), start=1):
        s = str(v).strip()
        if s == "":
            raise InputError("missing value", file=path, row=row, field=field)
        try:
            f = float(s)
        except ValueError:
            raise InputError(f"expected seconds, got {s!r}", file=path, row=row,
                             field=field) from None
        if not math.isfinite(f) or f < 0:
            raise InputError(f"response time must be finite and >= 0, got {s}", file=path,
                             row=row, field=field)
        if f > threshold_s:
            raise InputError(f"response time {f:g} s above the threshold {threshold_s:g} s",
                             file=path, row=row, field=field)
        values.append(f)
    if not values:
        raise InputError("no response times in file", file=path)
    out = np.asarray(values, dtype=np.float64)
    out.setflags(write=False)
    return out


def _response_column(raw: pd.DataFrame, path: Path) -> tuple[pd.DataFrame, int, str]:
    """The data rows, the response-time column and its name, header or not."""
    first = [str(v).strip() for v in raw.iloc[0]]

    def numeric(s: str) -> bool:
        try:
            float(s)
        except ValueError:
            return False
        return True

    if all(numeric(v) for v in first):  # no header
        if raw.shape[1] != 1:
            raise InputError("several columns but no header naming the response-time column",
                             file=path)
        return raw, 0, "seconds"
    names = [v.lower() for v in first]
    if len(names) == 1:
        return raw.iloc[1:], 0, first[0]
    hit = [k for k, nm in enumerate(names) if nm in COLUMN_NAMES]
    if not hit:
        raise InputError(f"no response-time column (one of {', '.join(COLUMN_NAMES)})",
                         file=path)
    return raw.iloc[1:], hit[0], first[hit[0]]


def scenario_response_times(scenario: Scenario) -> FloatArray | None:
    """The driver response-time set ``D`` of ``scenario`` (SFL I; None otherwise): the
    shipped default or the user's file, every value within the response threshold
    (paper Section 3.2.1). The engine draws from it and the audit checks against it."""
    if not scenario.response_delay:
        return None
    delta = scenario.driver.response_threshold_s
    if scenario.driver.response_times_file:  # a value above Delta is refused, naming its row
        return read_response_times(scenario.driver.response_times_file, threshold_s=delta)
    return np.minimum(default_response_times(), delta)
