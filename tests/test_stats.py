"""Confidence bounds against known values and their defining properties."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import stats

from marsnav.verification.stats import clopper_pearson_upper, ratio_summary, wilson_interval


@pytest.mark.parametrize("n", [1, 10, 100, 1000, 100_000, 1_000_000])
def test_zero_events_is_the_rule_of_three(n):
    bound = clopper_pearson_upper(0, n)
    assert bound == pytest.approx(1 - 0.05 ** (1 / n), rel=1e-12)
    if n >= 1000:
        assert bound == pytest.approx(3 / n, rel=0.005)
        assert bound < 3 / n


def test_million_clean_episodes_meet_the_target_bound():
    assert clopper_pearson_upper(0, 1_000_000) <= 3.0e-6


@pytest.mark.parametrize("k, n, expected", [(1, 10, 0.39416), (5, 100, 0.10225), (10, 1000, 0.01690)])
def test_clopper_pearson_known_values(k, n, expected):
    assert clopper_pearson_upper(k, n) == pytest.approx(expected, abs=5e-5)


def test_clopper_pearson_all_events_is_one():
    assert clopper_pearson_upper(7, 7) == 1.0


@given(st.integers(1, 5000).flatmap(lambda n: st.tuples(st.integers(0, n - 1), st.just(n))))
def test_clopper_pearson_is_exact(case):
    """The bound is the p at which seeing ``k`` or fewer events has probability exactly 5%."""
    k, n = case
    p = clopper_pearson_upper(k, n)
    assert k / n < p <= 1
    assert stats.binom.cdf(k, n, p) == pytest.approx(0.05, rel=1e-6, abs=1e-12)


@pytest.mark.parametrize("k, n, low, high", [(0, 10, 0.0, 0.27753), (5, 10, 0.23659, 0.76341),
                                             (95, 100, 0.88825, 0.97847), (10, 10, 0.72247, 1.0)])
def test_wilson_known_values(k, n, low, high):
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=5e-5)
    assert hi == pytest.approx(high, abs=5e-5)


@given(st.integers(1, 10**7).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_contains_the_estimate_and_is_symmetric(case):
    k, n = case
    lo, hi = wilson_interval(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    mirror = wilson_interval(n - k, n)
    assert mirror[0] == pytest.approx(1 - hi, abs=1e-12)
    assert mirror[1] == pytest.approx(1 - lo, abs=1e-12)


def test_wilson_narrows_with_more_trials():
    widths = [np.subtract(*wilson_interval(n // 2, n)[::-1]) for n in (10, 100, 1000)]
    assert widths[0] > widths[1] > widths[2]
    assert widths[2] == pytest.approx(2 * 1.959964 * math.sqrt(0.25 / 1000), rel=0.01)


@pytest.mark.parametrize("call", [lambda: wilson_interval(0, 0), lambda: wilson_interval(3, 2),
                                  lambda: clopper_pearson_upper(-1, 5), lambda: clopper_pearson_upper(1, 5, 1.5),
                                  lambda: wilson_interval(1.5, 4)])
def test_bad_counts_fail_clearly(call):
    with pytest.raises(ValueError):
        call()


def test_ratio_summary_values():
    values = np.array([1.0, 1.1, 1.2, 1.3, np.nan, np.inf])
    out = ratio_summary(values)
    assert out["n"] == 4
    assert out["mean"] == pytest.approx(1.15)
    assert out["p50"] == pytest.approx(1.15)
    assert out["p95"] == pytest.approx(np.percentile([1.0, 1.1, 1.2, 1.3], 95))
    assert (out["min"], out["max"]) == (1.0, 1.3)


def test_ratio_summary_empty():
    assert ratio_summary([])["mean"] is None
    assert ratio_summary([np.nan])["n"] == 0
