"""pgmj.training.equivalence and the rliable-style estimates of pgmj.training.stats, against independent
formulas: scipy's Mann–Whitney, hand-computed Gehan and Holm cases, Wilson's published values, order
statistics' coverage, and the Mann–Whitney test's asymptotic power."""

import math

import numpy as np
import pytest
from scipy import stats as scipy_stats

from pgmj.training import equivalence, stats

def uncensored(x):
    return np.zeros(len(x), dtype=bool)


@pytest.mark.parametrize("seed", range(4))
def test_gehan_without_censoring_is_scipys_mann_whitney(seed):
    rng = np.random.default_rng(seed)
    a, b = rng.integers(80, 140, size=11).astype(float), rng.integers(90, 150, size=8).astype(float)  # ties
    for shift, alternative in ((0.0, "greater"), (-7.0, "greater"), (5.0, "less")):
        ours = equivalence.one_sided_p(a, uncensored(a), b, uncensored(b), shift, alternative)[0]
        theirs = scipy_stats.mannwhitneyu(a, b + shift, alternative=alternative, method="asymptotic",
                                          use_continuity=False).pvalue
        assert ours == pytest.approx(theirs, rel=1e-12)
    ours = equivalence.compare(list(a), list(b), 200, 200).p_difference
    assert ours == pytest.approx(scipy_stats.mannwhitneyu(a, b, method="asymptotic", use_continuity=False).pvalue)


def test_gehan_with_one_cap_is_mann_whitney_with_the_unsolved_tied_at_the_cap():
    a = [120, 150, 200, None, None, 310]
    b = [100, 130, 135, 180, None, 90, 95]
    (va, ca), (vb, cb) = stats.at_cap(a, 400), stats.at_cap(b, 400)
    z = equivalence.gehan_z(va, ca, vb, cb)
    theirs = scipy_stats.mannwhitneyu(va, vb, method="asymptotic", use_continuity=False).pvalue
    assert 2 * scipy_stats.norm.sf(abs(z)) == pytest.approx(theirs, rel=1e-12)
    assert equivalence.common_cap_z(va, ca, vb, cb, 400) == pytest.approx(z, rel=1e-12)
    # a seed solved at the cap itself sorts below an unsolved one in both
    va, ca, vb, cb = np.array([400.0, 10.0]), np.array([False, False]), np.array([400.0, 20.0]), np.array([True, False])
    assert equivalence.common_cap_z(va, ca, vb, cb, 400) == pytest.approx(equivalence.gehan_z(va, ca, vb, cb))


def test_gehan_by_hand_with_censored_seeds():
    # a = (1, >3), b = (2, >3): pair scores −1, −1, +1, 0 so W = −1; pooled scores s = (−3, 2, −1, 2),
    # Σs² = 18, Var W = 2·2/(4·3)·18 = 6 (Mantel), z = −1/√6.
    z = equivalence.gehan_z(np.array([1.0, 3.0]), np.array([False, True]), np.array([2.0, 3.0]), np.array([False, True]))
    assert z == pytest.approx(-1 / math.sqrt(6), rel=1e-12)
    # certainty only: >5 against 4 is greater, against 6 unknown, against >3 unknown; 4 against 4 a tie, against 6
    # less, against >3 unknown
    scores = equivalence.pair_scores(np.array([5.0, 5.0, 4.0]), np.array([True, True, False]),
                                     np.array([4.0, 6.0, 3.0]), np.array([False, False, True]))
    assert scores.tolist() == [[1, 0, 0], [1, 0, 0], [0, -1, 0]]


def test_holm_by_hand():
    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1 = 0.02, 0.03, 0.06, 0.04 -> monotone 0.02, 0.03, 0.06, 0.06
    adjusted = equivalence.holm([0.01, 0.04, 0.03, 0.005])
    np.testing.assert_allclose(adjusted, [0.03, 0.06, 0.06, 0.02])
    assert equivalence.holm([0.5, 0.9]).tolist() == [1.0, 1.0]  # 0.5·2 = 1, then 0.9 raised to the running max


def normal_arm(rng, n, centre, spread=20.0):
    return list(np.round(rng.normal(centre, spread, size=n)))


def test_verdicts_equivalent_different_inconclusive():
    rng = np.random.default_rng(3)
    same = equivalence.compare(normal_arm(rng, 200, 300), normal_arm(rng, 200, 300), 1000, 1000)
    apart = equivalence.compare(normal_arm(rng, 30, 240), normal_arm(rng, 30, 300), 1000, 1000)
    few = equivalence.compare(normal_arm(rng, 3, 300), normal_arm(rng, 3, 300), 1000, 1000)
    decided = equivalence.decide([same, apart, few])
    print([(c.verdict, c.excluded_low, c.excluded_high, c.margin) for c in decided])
    assert [c.verdict for c in decided] == ["equivalent", "different", "inconclusive"]
    assert -same.margin < same.excluded_low < 0 < same.excluded_high < same.margin
    assert apart.excluded_high < 0  # a faster arm: even a zero shift is excluded
    assert decided[2].p_difference_holm >= decided[2].p_difference


def test_tost_agrees_with_the_exclusion_limits():
    rng = np.random.default_rng(4)
    for _ in range(40):
        c = equivalence.compare(normal_arm(rng, 12, 300 + rng.normal(0, 15)), normal_arm(rng, 12, 300), 1000, 1000)
        both_excluded = -c.margin < c.excluded_low and c.excluded_high < c.margin
        assert (c.p_equivalence < equivalence.ALPHA) == both_excluded


def test_exclusion_limits_cover_the_true_shift_90pct():
    rng = np.random.default_rng(5)
    covered = []
    for _ in range(400):
        c = equivalence.compare(list(rng.normal(310, 20, 10)), list(rng.normal(300, 20, 10)), 1000, 1000)
        covered.append(c.excluded_low < 10 < c.excluded_high)
    print(f"coverage of the 90% exclusion limits: {np.mean(covered):.3f}")
    assert 0.86 < np.mean(covered) < 0.94


def test_censored_arms_exclude_nothing_they_cannot():
    # b's seeds all needed more than 500: a − b < 150 − 500 for certain, but how far below, nothing says
    c = equivalence.compare([100, 120, 150, 130], [None, None, None, None], 500, 500)
    assert c.excluded_low == -math.inf and c.censored_b == 4 and -500 < c.excluded_high < -350
    assert equivalence.decide([c])[0].verdict != "equivalent"
    with pytest.raises(ValueError, match="2 seeds"):
        equivalence.compare([1], [2, 3], 10, 10)


def test_power_matches_the_mann_whitney_asymptotic_formula():
    # Mann–Whitney on normal data: ARE 3/π against the t-test, so the 80%-power shift with n an arm
    # is (z₀.₉₇₅ + z₀.₈)·σ·√(2/n)/√(3/π).
    rng = np.random.default_rng(6)
    reference = list(rng.normal(1000, 50, size=20_000))
    n = 20
    expected = (scipy_stats.norm.ppf(0.975) + scipy_stats.norm.ppf(0.8)) * 50 * math.sqrt(2 / n) / math.sqrt(3 / math.pi)
    measured = equivalence.minimum_detectable_shift(reference, 10_000, n, fractions=np.arange(0.001, 0.1, 0.001),
                                                    simulations=4000) * np.median(reference)
    print(f"80%-power shift with {n} seeds: simulated {measured:.2f}, formula {expected:.2f}")
    assert measured == pytest.approx(expected, rel=0.08)
    assert equivalence.power(reference, 10_000, n, 0.0, simulations=4000) == pytest.approx(0.05, abs=0.015)
    assert equivalence.seeds_needed(reference, 10_000, 0.5 * expected / 1000) > n


def test_iqm_is_the_mean_of_the_middle_half():
    assert stats.iqm(np.arange(1.0, 9.0)) == 4.5  # mean of 3, 4, 5, 6
    assert stats.iqm([1.0, 2.0, 3.0, 4.0, 100.0]) == pytest.approx(3.0)  # ⌊5/4⌋ = 1 cut each end


def test_stratified_bootstrap_keeps_each_tasks_seed_count():
    # Two tasks of 5 seeds each, all 0 and all 10: every stratified resample is the same pooled set
    # (IQM 5 exactly); resampling the pooled 10 seeds would mix them.
    ci = stats.iqm_ci([[0.0] * 5, [10.0] * 5])
    assert (ci.iqm, ci.low, ci.high) == (5.0, 5.0, 5.0)


def test_iqm_interval_matches_scipys_percentile_bootstrap():
    rng = np.random.default_rng(7)
    x = rng.gamma(2.0, 100.0, size=40)
    ours = stats.iqm_ci([x])
    theirs = scipy_stats.bootstrap((x,), lambda s, axis: stats.iqm(s, axis=axis), method="percentile",
                                   n_resamples=10_000, random_state=1).confidence_interval
    print(f"IQM {ours}; scipy's percentile bootstrap [{theirs.low:.1f}, {theirs.high:.1f}]")
    assert ours.low == pytest.approx(theirs.low, rel=0.05) and ours.high == pytest.approx(theirs.high, rel=0.05)


def test_iqm_of_censored_seeds_is_a_bound_only_when_they_reach_the_middle_half():
    values, censored = stats.at_cap([100, 110, 120, 130, 140, 150, 160, None], 1000)
    assert not stats.iqm_ci([values], [censored]).censored  # 1 censored of 8: in the top quarter, cut
    values, censored = stats.at_cap([100, 110, 120, 130, 140, None, None, None], 1000)
    ci = stats.iqm_ci([values], [censored])
    assert ci.censored and str(ci).startswith("≥ ")


def test_performance_profile_is_the_solved_fraction_by_tau():
    fraction, low, high = stats.performance_profile([[1.0, 2.0, 3.0, math.inf]], [0.0, 1.5, 3.0, 10.0])
    assert fraction.tolist() == [0.0, 0.25, 0.75, 0.75]
    assert np.all(low <= fraction) and np.all(fraction <= high) and high[-1] <= 1.0


def test_prediction_interval_order_statistics():
    assert stats.prediction_interval(np.arange(39.0)).coverage == pytest.approx(0.95)  # [X₍₁₎, X₍₃₉₎]: 38/40
    pi = stats.prediction_interval(np.arange(79.0))
    assert (pi.low, pi.high, pi.coverage) == (1.0, 77.0, pytest.approx(0.95))  # j = 2: 76/80
    pi = stats.prediction_interval([5.0, 1.0, 3.0, 9.0, 7.0, 2.0, 4.0, 8.0, 6.0, 10.0])
    assert (pi.low, pi.high, pi.coverage) == (1.0, 10.0, pytest.approx(9 / 11))  # 10 seeds cannot reach 95%
    rng = np.random.default_rng(8)
    inside = [stats.prediction_interval(rng.uniform(size=10)).contains(rng.uniform()) for _ in range(5000)]
    assert np.mean(inside) == pytest.approx(9 / 11, abs=0.02)
    values, censored = stats.at_cap([100, 200, None], 500)
    pi = stats.prediction_interval(values, censored)
    assert pi.high_censored and pi.contains(10_000) and str(pi).startswith("[100, > 500]")


def test_wilson_interval_published_values():
    # statsmodels' proportion_confint(k, n, method="wilson"): 0 of 10 -> (0, 0.2775); 5 of 10 -> (0.2366, 0.7634)
    assert stats.wilson_ci(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert stats.wilson_ci(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert stats.wilson_ci(10, 10)[1] == 1.0
    with pytest.raises(ValueError, match="successes"):
        stats.wilson_ci(11, 10)
