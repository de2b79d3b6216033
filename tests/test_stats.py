"""pgmj.training.stats: Student-t intervals for means, bootstrap intervals for censored medians."""

import math

import numpy as np
import pytest

from pgmj.training import stats


def test_t_values_are_students_not_the_normal_1_96():
    # Tables of Student's t, two-sided 95%: 12.706 (1 dof), 4.303 (2), 2.262 (9).
    assert stats.t_value(2) == pytest.approx(12.706, abs=1e-3)
    assert stats.t_value(3) == pytest.approx(4.303, abs=1e-3)
    assert stats.t_value(10) == pytest.approx(2.262, abs=1e-3)
    assert math.isnan(stats.t_value(1))


def test_the_t_quantile_without_scipy_is_scipys_to_rounding():
    from scipy import stats as scipy_stats

    worst = 0.0
    for dof in (*range(1, 60), 99, 100, 499, 1000):
        for p in (0.6, 0.9, 0.95, 0.975, 0.995, 0.9995):
            ours, theirs = stats._t_quantile(p, dof), float(scipy_stats.t.ppf(p, dof))
            worst = max(worst, abs(ours / theirs - 1))
            assert stats.t_central_probability(theirs, dof) == pytest.approx(2 * p - 1, rel=1e-12, abs=1e-14)
    print(f"largest relative difference from scipy.stats.t.ppf: {worst:.2e}")
    assert worst < 1e-11


def test_mean_ci_is_t_times_the_standard_error():
    ci = stats.mean_ci([1.0, 2.0, 6.0, None, math.nan])
    assert ci.n == 3 and ci.mean == 3.0
    assert ci.half_width == pytest.approx(4.303 * math.sqrt(7.0) / math.sqrt(3), rel=1e-3)  # s² = 7
    assert math.isnan(stats.mean_ci([5.0]).half_width) and stats.mean_ci([]).n == 0
    assert stats.format_mean_ci(ci) == "3.0 ± 6.6" and stats.format_mean_ci(stats.mean_ci([5.0])) == "5.0"


def test_mean_ci_covers_the_true_mean_95pct_of_the_time_with_3_samples():
    rng = np.random.default_rng(0)
    covered = [abs(ci.mean) <= ci.half_width for ci in (stats.mean_ci(rng.normal(size=3)) for _ in range(4000))]
    assert 0.94 < np.mean(covered) < 0.96  # 1.96·SE would cover ≈ 0.80 with 3 samples


def test_mean_ci_columns_matches_mean_ci_per_column_and_skips_nan():
    table = np.array([[1.0, 2.0, np.nan], [3.0, 5.0, np.nan], [4.0, np.nan, 7.0]])
    mean, half, count = stats.mean_ci_columns(table)
    assert count.tolist() == [3, 2, 1]
    for column in range(2):
        expected = stats.mean_ci(table[:, column])
        assert mean[column] == pytest.approx(expected.mean) and half[column] == pytest.approx(expected.half_width)
    assert mean[2] == 7.0 and half[2] == 0.0


def test_censored_median_counts_unsolved_seeds_as_more_than_the_budget():
    ci = stats.censored_median_ci([100, 120, None, None], budget=300)
    assert str(ci.median) == "> 210" and ci.median.censored  # (120 + more than 300) / 2
    ci = stats.censored_median_ci([100, 120, 140, None], budget=300)
    assert str(ci.median) == "130" and not ci.median.censored and str(ci.high) == "> 300"
    ci = stats.censored_median_ci([100, None, None], budget=300)
    assert str(ci.median) == "> 300" and str(ci.high) == "> 300" and ci.solved == 1 and ci.n == 3
    ci = stats.censored_median_ci([None, None], budget=50)
    assert str(ci) == "> 50 [> 50, > 50]"


def test_censored_median_interval_brackets_the_median_and_is_reproducible():
    episodes = [80, 95, 100, 110, 130, 150, 170, 200, None, None]
    ci = stats.censored_median_ci(episodes, budget=500)
    assert str(ci.median) == "140"
    assert ci.low.value <= 140 <= ci.high.value and not ci.low.censored
    assert ci.low.value >= 80 and ci.high.value <= 500
    assert stats.censored_median_ci(episodes, budget=500) == ci
    assert ci.to_json()["median"] == "140" and ci.to_json()["budget"] == 500


def test_censored_median_bad_input():
    with pytest.raises(ValueError, match="budget"):
        stats.censored_median_ci([10], budget=0)
    with pytest.raises(ValueError, match="exceeds the budget"):
        stats.censored_median_ci([10, 600], budget=500)
    with pytest.raises(ValueError, match="no seeds"):
        stats.censored_median_ci([], budget=10)
