"""The study's statistics against their definitions (rliable: Agarwal et al. 2021), by hand."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import stats

from corridor_rl.report import analysis as an


def test_iqm_is_the_mean_of_the_middle_half():
    # 8 values: the 25%-trimmed mean drops the 2 lowest and the 2 highest.
    x = np.array([500.0, 71.0, 90.0, 80.0, 2000.0, 75.0, 85.0, 72.0])
    assert an.iqm(x) == pytest.approx((75.0 + 80.0 + 85.0 + 90.0) / 4, rel=1e-15)
    # 5 values: floor(0.25 * 5) = 1 from each end.
    assert an.iqm(np.array([1.0, 2.0, 3.0, 4.0, 100.0])) == pytest.approx(3.0)
    # 4 values: one from each end.
    assert an.iqm(np.array([10.0, 1.0, 4.0, 7.0])) == pytest.approx(5.5)


def test_probability_of_improvement_counts_pairs_by_hand():
    x = np.array([1.0, 2.0, 3.0, 4.0, 100.0])  # steps: fewer is better
    y = np.array([2.0, 5.0, 6.0, 7.0])
    # x=1 beats all 4; x=2 ties y=2 (1/2) and beats 3; x=3 and x=4 beat 3 each; x=100 none.
    assert an.probability_of_improvement(x, y) == pytest.approx(13.5 / 20, rel=1e-15)
    assert an.probability_of_improvement(y, x) == pytest.approx(6.5 / 20, rel=1e-15)
    assert an.probability_of_improvement(x, x) == pytest.approx(0.5)
    assert an.probability_of_improvement([1.0, 2.0], [3.0, 4.0]) == 1.0


def test_vectorised_improvement_equals_mann_whitney_on_random_samples():
    rng = np.random.default_rng(5)
    for n, m in itertools.product((3, 10, 20), (4, 20)):
        x = rng.integers(70, 90, n).astype(float)  # integers: many ties
        y = rng.integers(70, 95, m).astype(float)
        u = stats.mannwhitneyu(y, x).statistic / (n * m)
        brute = np.mean([(b > a) + 0.5 * (a == b) for a in x for b in y])
        assert an._pairwise_improvement(x, y) == pytest.approx(u, rel=1e-12)
        assert an.probability_of_improvement(x, y) == pytest.approx(brute, rel=1e-12)


def test_intervals_are_seeded_and_hold_the_estimate():
    rng = np.random.default_rng(1)
    x, y = rng.normal(100, 10, 20), rng.normal(110, 10, 20)
    assert an.iqm_ci(x) == an.iqm_ci(x)  # the same interval on every call
    low, high = an.iqm_ci(x)
    assert low < an.iqm(x) < high
    p = an.probability_of_improvement(x, y)
    p_low, p_high = an.improvement_ci(x, y)
    assert (p_low, p_high) == an.improvement_ci(x, y)
    assert 0 <= p_low < p < p_high <= 1


def test_interval_edge_cases():
    # Every seed of x beats every seed of y: every resample says so too.
    assert an.improvement_ci([1.0, 2.0, 3.0], [5.0, 6.0]) == (1.0, 1.0)
    assert an.iqm_ci(np.full(5, 80.0)) == (80.0, 80.0)
    low, high = an.iqm_ci([80.0])
    assert np.isnan(low) and np.isnan(high)


def test_iqm_interval_agrees_with_an_independent_resampling():
    """The percentile bootstrap of the IQM, redone by hand with another generator and many
    more resamples: the same interval up to Monte Carlo error (no draw order is pinned)."""
    x = np.array([120.0, 95.0, 300.0, 101.0, 87.0, 90.0, 77.0, 150.0])
    rng = np.random.default_rng(12345)
    idx = rng.integers(0, len(x), size=(100_000, len(x)))
    want = np.percentile(stats.trim_mean(x[idx], 0.25, axis=1), [2.5, 97.5])
    assert an.iqm_ci(x) == pytest.approx(tuple(want), rel=0.03)
