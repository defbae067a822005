"""Clopper-Pearson bounds against scipy's beta quantiles and the k = 0 closed form."""

from __future__ import annotations

import pytest
from scipy import stats as sps

from deepra.stats import binomial_cdf, clopper_pearson_interval, clopper_pearson_upper, separated


@pytest.mark.parametrize("k,n", [(1, 330), (3, 330), (43, 330), (7, 10_000), (500, 1000), (9, 10)])
def test_upper_bound_is_the_beta_quantile(k, n):
    assert clopper_pearson_upper(k, n) == pytest.approx(sps.beta.ppf(0.95, k + 1, n - k), rel=1e-9)


def test_zero_events_and_all_events():
    # the figure: 0 of 330 only bounds the rate below 0.9 %
    assert clopper_pearson_upper(0, 330) == pytest.approx(1 - 0.05 ** (1 / 330))
    assert 0.0090 < clopper_pearson_upper(0, 330) < 0.0091
    assert clopper_pearson_upper(0, 10_000) < 0.00070  # what beats the paper's 0.070 %
    assert clopper_pearson_upper(0, 4000) > 0.00070
    assert clopper_pearson_upper(5, 5) == 1.0


def test_binomial_cdf_is_scipys():
    for k, n, p in [(0, 10, 0.3), (4, 10, 0.3), (12, 1000, 0.01), (999, 1000, 0.999)]:
        assert binomial_cdf(k, n, p) == pytest.approx(sps.binom.cdf(k, n, p), rel=1e-10)


@pytest.mark.parametrize(
    "k,n,conf", [(-1, 5, 0.95), (6, 5, 0.95), (0, 0, 0.95), (1, 5, 1.0), (1.5, 5, 0.95)]
)
def test_bad_counts_are_named(k, n, conf):
    with pytest.raises(ValueError, match="k|confidence"):
        clopper_pearson_upper(k, n, conf)


def test_two_sided_interval_and_separation():
    lo, hi = clopper_pearson_interval(43, 330)
    assert lo == pytest.approx(sps.beta.ppf(0.025, 43, 288), rel=1e-9)
    assert hi == pytest.approx(sps.beta.ppf(0.975, 44, 287), rel=1e-9)
    assert clopper_pearson_interval(0, 100)[0] == 0.0
    assert separated(43, 330, 0, 330)  # the learned arm's 13 % against 0 of 330
    assert not separated(0, 330, 1, 330)
    assert not separated(0, 10_000, 0, 10_000)
