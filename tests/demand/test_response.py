"""Driver response times: the default set's statistics, the fit, and the loader."""

from __future__ import annotations

import numpy as np
import pytest

from microtransit.demand import default_response_times, read_response_times
from microtransit.demand.response import (
    _trunc_mean,
    _trunc_median,
    default_response_fit,
    fit_truncated_lognormal,
)
from microtransit.errors import InputError


def test_default_set_matches_the_published_statistics() -> None:
    d = default_response_times()
    assert len(d) == 1619
    assert abs(d.mean() - 43.14) < 0.01
    assert np.median(d) == 18.0
    assert d.max() <= 300.0
    assert d.min() >= 1.0
    assert np.all(d == np.rint(d))  # whole seconds
    assert np.mean(d <= 60) > 0.7  # "the majority ... within a minute"
    assert np.mean(d) > 2 * np.median(d)  # right-skewed
    assert not d.flags.writeable
    assert default_response_times() is d  # cached, identical


def test_fit_solves_both_equations() -> None:
    mu, sigma = fit_truncated_lognormal(43.14, 18.0, 300.0)
    assert _trunc_mean(mu, sigma, 300.0) == pytest.approx(43.14, abs=1e-8)
    assert _trunc_median(mu, sigma, 300.0) == pytest.approx(18.0, abs=1e-8)
    fit = default_response_fit()
    assert (fit.mu, fit.sigma) == (mu, sigma)
    assert abs(fit.raw_median_s - 18.0) < 3
    assert abs(fit.raw_mean_s - 43.14) < 4
    # a mean no truncated lognormal reaches
    with pytest.raises(ValueError, match="no truncated lognormal"):
        fit_truncated_lognormal(140.0, 18.0, 300.0)


def test_read_response_times_plain_and_with_header(tmp_path) -> None:
    p = tmp_path / "d.csv"
    p.write_text("12\n0\n300\n7.5\n")
    np.testing.assert_array_equal(read_response_times(p), [12, 0, 300, 7.5])
    p.write_text("driver,response_s\nx,4\ny,9\n")
    np.testing.assert_array_equal(read_response_times(p), [4, 9])


@pytest.mark.parametrize(("text", "row", "words"), [
    ("seconds\n12\nabc\n", 2, "expected seconds"),
    ("seconds\n12\n-1\n", 2, ">= 0"),
    ("5\n301\n", 2, "above the threshold"),
    ("seconds\n4\n\n5\n,\n", None, None),
    ("seconds\n", None, "no response times"),
    ("a,b\n1,2\n", None, "no response-time column"),
])
def test_bad_response_files(tmp_path, text: str, row: int | None, words: str | None) -> None:
    p = tmp_path / "d.csv"
    p.write_text(text)
    if words is None:  # blank lines are skipped; a lone comma is a second column
        with pytest.raises(InputError):
            read_response_times(p)
        return
    with pytest.raises(InputError, match=words) as info:
        read_response_times(p)
    assert info.value.row == row
    assert info.value.file == str(p)


def test_missing_file(tmp_path) -> None:
    with pytest.raises(InputError, match="file not found"):
        read_response_times(tmp_path / "none.csv")


def test_the_normal_functions_are_scipy_stats_norm_bit_for_bit() -> None:
    # response.py calls scipy.special's ndtr, ndtri and log_ndtr (not importing
    # scipy.stats, 0.6 s per process): the values scipy.stats.norm gives
    from scipy.special import log_ndtr, ndtr, ndtri
    from scipy.stats import norm

    rng = np.random.default_rng(7)
    for x in [*rng.normal(0.0, 4.0, 500), -40.0, 0.0, 9.5]:
        assert ndtr(float(x)) == norm.cdf(float(x))
        assert log_ndtr(float(x)) == norm.logcdf(float(x))
    for u in [*rng.random(500), 0.0, 0.5, 1.0 - 1e-16]:
        assert ndtri(float(u)) == norm.ppf(float(u))
    # the default set's fit, as it was computed with scipy.stats.norm
    fit = default_response_fit()
    assert (fit.mu, fit.sigma) == (3.0644218115209556, 1.8376150305089247)
    assert fit.raw_mean_s == 41.74058060531192
