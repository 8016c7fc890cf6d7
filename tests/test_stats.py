"""Statistics on synthetic curves with known answers."""

import math
import sys

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mjxreward import stats
from mjxreward.stats import permutation


def test_convergence_step_first_crossing():
    steps = np.arange(0, 1000, 100)
    # success climbs 0.1 per evaluation: 0.9 is first reached at index 9 -> step 900;
    # floating error (0.1 * 9 = 0.9000000000000001) must not shift it.
    success = np.arange(10) * 0.1
    assert stats.convergence_step(steps, success) == 900.0
    assert stats.convergence_step(steps, success, threshold=0.5) == 500.0
    assert stats.convergence_step(steps, np.zeros(10)) is None
    with pytest.raises(ValueError, match="equal length"):
        stats.convergence_step([0, 1], [0.5])


def test_after_convergence_leaves_out_the_converging_evaluation():
    # Converges at step 20 (0.9); the window is what follows it, not the evaluation that
    # was chosen for reaching the threshold.
    steps = [0, 10, 20, 30, 40]
    success = [0.0, 0.5, 0.9, 0.7, 1.0]
    returns = [1, 2, 3, 4, 5]
    np.testing.assert_array_equal(stats.after_convergence(steps, returns, success), [4, 5])
    assert stats.after_convergence(steps, returns, [0] * 5).size == 0
    assert stats.after_convergence(steps, returns, [0, 0, 0, 0, 1.0]).size == 0


def test_mean_interval_coverage_of_normal_mean():
    # rliable's percentile bootstrap: 95% intervals of the mean of N(0, 1) samples of size
    # 30 cover 0 about 95% of the time; over 150 trials a correct one lands in [0.86, 1.0]
    # (slight under-coverage is expected of the percentile method at n = 30).
    rng = np.random.default_rng(1)
    trials = 150
    covered = sum(lo <= 0.0 <= hi for _, lo, hi in
                  (stats.mean_interval(rng.normal(size=30), seed=t) for t in range(trials)))
    assert 0.86 <= covered / trials <= 1.0
    assert stats.mean_interval([3.0]) == (3.0, 3.0, 3.0)
    with pytest.raises(ValueError, match="at least one"):
        stats.mean_interval([])


def test_kaplan_meier_by_hand():
    # 3 of 5 seeds converge at 100, 200, 300; two are censored at the budget 1000.
    # Product limit: S(100) = 4/5, S(200) = 4/5 * 3/4 = 3/5, S(300) = 3/5 * 2/3 = 2/5 <= 0.5.
    d, e = stats.censor([100.0, 200.0, 300.0, None, None], [1000.0] * 5)
    s = stats.kaplan_meier(d, e)
    assert s.median == 300.0 and s.events == 3 and s.follow_up == 1000.0
    np.testing.assert_allclose(s.not_converged, [1.0, 0.8, 0.6, 0.4, 0.4])
    assert s.converged_by_budget == pytest.approx(0.6)
    lo, hi = s.median_ci
    assert lo <= 300.0 <= hi
    never = stats.kaplan_meier([500.0] * 4, [False] * 4)
    assert never.median == math.inf and never.converged_by_budget == 0.0
    with pytest.raises(ValueError, match="equal length"):
        stats.kaplan_meier([1.0, 2.0], [True])
    with pytest.raises(ValueError, match="one budget per seed"):
        stats.censor([1.0], [])


def test_kaplan_meier_median_in_exact_arithmetic():
    # 3 of 6 converge: S(300) = 5/6 * 4/5 * 3/4 = 1/2 exactly, so the median is 300. In
    # floating point (lifelines: exp of a sum of logs) it is 0.5000000000000001 > 0.5.
    d, e = [100.0, 200.0, 300.0, 1000.0, 1000.0, 1000.0], [True] * 3 + [False] * 3
    assert stats.product_limit(d, e) == [(100.0, Fraction(5, 6)), (200.0, Fraction(2, 3)),
                                         (300.0, Fraction(1, 2))]
    s = stats.kaplan_meier(d, e)
    assert s.median == 300.0 and s.converged_by_budget == 0.5
    # Ties and censoring between events: 2 converge at 10 (of 6), one censored at 15,
    # 1 converges at 20 (of 3 at risk): S = 4/6, then 4/6 * 2/3 = 4/9 <= 1/2.
    d2, e2 = [10.0, 10.0, 15.0, 20.0, 30.0, 30.0], [True, True, False, True, False, False]
    assert stats.product_limit(d2, e2)[-1] == (20.0, Fraction(4, 9))
    assert stats.kaplan_meier(d2, e2).median == 20.0
    # A band value a rounding error above 0.5 counts as 0.5.
    assert stats.curves._first_crossing(np.array([1.0, 2.0]), np.array([0.6, 0.5000000000000001])) == 2.0
    assert stats.curves._first_crossing(np.array([1.0, 2.0]), np.array([0.6, 0.5001])) == math.inf


def _logrank_chi2_by_hand(a, b):
    """The textbook log-rank chi-square, written as loops over the event times."""
    pooled = [(t, o, 0) for t, o in a] + [(t, o, 1) for t, o in b]
    o_e = var = 0.0
    for t in sorted({t for t, o, _ in pooled if o}):
        risk = [g for u, _, g in pooled if u >= t]
        n, n_a = len(risk), risk.count(0)
        d = sum(1 for u, o, _ in pooled if o and u == t)
        d_a = sum(1 for u, o, g in pooled if o and u == t and g == 0)
        o_e += d_a - d * n_a / n
        if n > 1:
            var += d * (n_a / n) * (1 - n_a / n) * (n - d) / (n - 1)
    return o_e ** 2 / var


def test_logrank_exact_permutation_enumerated_by_hand():
    # a converges at 1 and 2, b is censored at 5 and 5. The 6 labellings' statistics:
    # {1, 2}: O-E = 2 - (1/2 + 1/3) = 7/6, V = 1/4 + 2/9 = 17/36 -> 49/17;
    # {5, 5}: O-E = 0 - (1/2 + 2/3) = -7/6 -> 49/17 (the same labelling seen from b);
    # the four mixed ones: O-E = +-1/6 -> 1/17. Two of six are as extreme: p = 1/3.
    a = stats.kaplan_meier([1.0, 2.0], [True, True])
    b = stats.kaplan_meier([5.0, 5.0], [False, False])
    assert _logrank_chi2_by_hand([(1, True), (2, True)], [(5, False), (5, False)]) == pytest.approx(49 / 17)
    t = stats.logrank_test(a, b)
    assert (t.p, t.method, t.permutations) == (pytest.approx(1 / 3), "exact", 6)
    stat = permutation._logrank_chi2(np.r_[a.durations, b.durations], np.r_[a.observed, b.observed])
    masks, exact = permutation._label_assignments(4, 2)
    assert exact and sorted(np.round(stat(masks) * 17, 9)) == [1, 1, 1, 1, 49, 49]


def test_logrank_statistic_matches_lifelines_and_the_p_floor():
    from lifelines.statistics import logrank_test

    rng = np.random.default_rng(3)
    da, db = rng.integers(1, 9, 6).astype(float), rng.integers(3, 12, 6).astype(float)
    ea, eb = da < 8, db < 10
    da[~ea], db[~eb] = 10.0, 10.0  # censored at the common budget
    stat = permutation._logrank_chi2(np.r_[da, db], np.r_[ea, eb])
    obs = np.zeros((1, 12), bool)
    obs[0, :6] = True
    ref = logrank_test(da, db, ea, eb).test_statistic
    assert stat(obs)[0] == pytest.approx(ref, rel=1e-9)
    assert stat(obs)[0] == pytest.approx(_logrank_chi2_by_hand(list(zip(da, ea)), list(zip(db, eb))))
    # 6 fast against 6 never: chi-square says ~1e-4, but of 924 labellings two (a or b
    # holding the six converged seeds) are as extreme: p = 2/924.
    fast = stats.kaplan_meier([1.0, 2, 3, 4, 5, 6], [True] * 6)
    never = stats.kaplan_meier([10.0] * 6, [False] * 6)
    t = stats.logrank_test(fast, never)
    assert t.method == "exact" and t.permutations == 924 and t.p == pytest.approx(2 / 924)
    assert logrank_test(fast.durations, never.durations, fast.observed, never.observed).p_value < t.p


def test_logrank_censors_at_the_common_horizon_and_goes_monte_carlo_when_large():
    # b ran twice as long and converged after a's budget: censored at 10 like a, nothing
    # differs within the common horizon.
    a = stats.kaplan_meier([10.0] * 3, [False] * 3)
    b = stats.kaplan_meier([15.0] * 3, [True] * 3)
    assert stats.logrank_test(a, b).method == "none"
    # 16 against 16: C(32, 16) > EXACT_LIMIT, so random labellings, p = (hits + 1) / (R + 1).
    fast = stats.kaplan_meier(np.arange(1.0, 17), [True] * 16)
    never = stats.kaplan_meier([50.0] * 16, [False] * 16)
    t = stats.logrank_test(fast, never)
    assert t.method == "Monte Carlo" and t.p == pytest.approx(1 / (stats.PERMUTATIONS + 1))
    assert str(t) == "< 2e-05 (Monte Carlo)"  # no drawn labelling as extreme: a floor
    # A seed cut short before the common horizon: the labels are no longer exchangeable,
    # and no p-value is given (rather than chi-square's approximation).
    short = stats.kaplan_meier([1.0, 2.0, 3.0, 10.0], [True, True, False, False])
    t = stats.logrank_test(short, never)
    assert t.method == "not exchangeable" and math.isnan(t.p) and str(t) == "– (not exchangeable)"


def test_mann_whitney_exact_against_scipy_and_by_hand():
    from scipy.stats import mannwhitneyu

    # 3 against 3, fully separated: 2 of the C(6, 3) = 20 labellings are as extreme.
    assert stats.mann_whitney_test([3.0, 4.0, 5.0], [0.0, 1.0, 2.0]).p == pytest.approx(0.1)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, y = rng.normal(size=5), rng.normal(0.5, size=6)
        want = mannwhitneyu(x, y, alternative="two-sided", method="exact").pvalue
        assert stats.mann_whitney_test(x, y).p == pytest.approx(want, rel=1e-9)
    # Ties: 0/1 scores, 2 of 4 ones against 0 of 4: midranks; labellings with both ones
    # on one side are as extreme: 2 * C(6, 2) / C(8, 4) = 30 / 70.
    assert stats.mann_whitney_test([1, 1, 0, 0], [0, 0, 0, 0]).p == pytest.approx(30 / 70)


def test_holm_by_hand():
    # Sorted 0.01 < 0.02 < 0.04 < 0.30: times 4, 3, 2, 1 -> 0.04, 0.06, 0.08, 0.30.
    got = stats.holm([0.04, 0.30, 0.01, 0.02])
    np.testing.assert_allclose(got, [0.08, 0.30, 0.04, 0.06])
    assert stats.holm([0.5, 0.6]) == [1.0, 1.0]  # capped, and monotone in the sorted order


def test_logrank_by_hand():
    # Group a converges at 1, 2, 3, 4; group b (4 seeds) is censored at 10. At each event
    # time t with n at risk (n_a in a): E_a = n_a / n, V = n_a n_b (n - 1) / (n^2 (n - 1)).
    # t=1: 4/8, 16/64; t=2: 3/7, 12/49; t=3: 2/6, 8/36; t=4: 1/5, 4/25.
    # The statistic is that of the chi-square test; its p is the permutation one: of the
    # C(8, 4) = 70 labellings, only "a holds all four converged seeds" and "b does" reach
    # it (p = 2/70), where chi-square with 1 dof would say erfc(sqrt(chi2 / 2)).
    e_a = 4 / 8 + 3 / 7 + 2 / 6 + 1 / 5
    var = 16 / 64 + 12 / 49 + 8 / 36 + 4 / 25
    chi2 = (4 - e_a) ** 2 / var
    a = stats.kaplan_meier([1, 2, 3, 4], [True] * 4)
    b = stats.kaplan_meier([10] * 4, [False] * 4)
    stat = permutation._logrank_chi2(np.r_[a.durations, b.durations], np.r_[a.observed, b.observed])
    assert stat(np.array([[True] * 4 + [False] * 4]))[0] == pytest.approx(chi2, rel=1e-12)
    assert stats.logrank_p(a, b) == pytest.approx(2 / 70)
    assert math.erfc(math.sqrt(chi2 / 2)) < 2 / 70  # the approximation overstates
    assert stats.logrank_p(b, b) == 1.0  # no events at all


def _binom_half_ge(u, n):
    # P(Bin(n, 1/2) >= u), written out as its sum of binomial coefficients.
    return sum(math.comb(n, i) for i in range(u, n + 1)) / 2 ** n


@pytest.mark.parametrize("n, tail, u", [
    # n = 6: P(X >= 6) = 1/64 = 0.0156 <= 0.025, P(X >= 5) = 7/64 = 0.109: rank 6; at
    # 0.00417 (a six-cell claim's share) even X_(6) is missed too often: none (rank 7).
    (6, 0.025, 6), (6, 0.00417, 7), (6, 1 / 64, 6),
    # n = 10: P(X >= 9) = 11/1024 = 0.0107, P(X >= 10) = 1/1024, P(X >= 8) = 56/1024.
    (10, 0.025, 9), (10, 0.0107, 10), (10, 0.0125, 9), (10, 0.00625, 10),
    # n = 20: P(X >= 15) = 21700/2^20 = 0.0207, P(X >= 16) = 6196/2^20 = 0.0059,
    # P(X >= 17) = 1351/2^20 = 0.00129.
    (20, 0.025, 15), (20, 0.0059, 17), (20, 0.00208, 17), (20, 0.006, 16),
])
def test_median_ranks_by_hand(n, tail, u):
    assert stats.upper_rank(n, tail) == u
    if u <= n:
        assert _binom_half_ge(u, n) <= tail < _binom_half_ge(u - 1, n)
    assert _binom_half_ge(u - 1, n) > tail  # the next rank down would miss too often


def test_the_exact_median_interval_at_a_common_budget():
    # 10 seeds, 9 converged at 1..9 (k steps), one censored at the budget 100. At 95%
    # (2.5% a side) the ranks are 2 and 9 (P(X <= 1) = P(X >= 9) = 11/1024 = 0.0107,
    # P(X <= 2) = 56/1024 = 0.055): [X_(2), X_(9)] = [2, 9].
    d = [1, 2, 3, 4, 5, 6, 7, 8, 9, 100]
    e = [True] * 9 + [False]
    s = stats.kaplan_meier(d, e)
    assert s.common_budget and s.median_ci == (2.0, 9.0)
    assert s.upper_end(0.025) == (9.0, 11 / 1024)
    # At one-sided 0.00625 the rank is 10: the censored seed, so open above.
    assert s.upper_end(0.00625) == (math.inf, 1 / 1024)
    # 6 of 6 converged, the last at the budget (Table 4's A/A2C): at 95% X_(6) bounds
    # the median (1/64 <= 0.025); at 99% it does not (1/64 > 0.005).
    six = stats.kaplan_meier([10.0, 20, 30, 40, 50, 60], [True] * 6)
    assert six.median_ci == (10.0, 60.0)
    assert six.at_level(0.99).median_ci == (0.0, math.inf)
    # 20 seeds, every one converged at its index: at 95% ranks 6 and 15.
    twenty = stats.kaplan_meier(np.arange(1.0, 21), [True] * 20)
    assert twenty.median_ci == (6.0, 15.0)
    # No seed converged: the lower end is the budget once 2^-N is within the tail.
    assert stats.kaplan_meier([50.0] * 6, [False] * 6).median_ci == (50.0, math.inf)
    assert stats.kaplan_meier([50.0] * 5, [False] * 5).median_ci == (0.0, math.inf)


def test_a_greenwood_band_that_reaches_zero_is_open_above():
    # A seed cut short (censored at 3, before the budget 10) leaves Greenwood's band; the
    # last seed converging at the budget drives S to 0, where lifelines sets the upper band
    # to 0, so "the band reaches 0.5" there is an artefact: the end is open.
    s = stats.kaplan_meier([1.0, 2.0, 3.0, 10.0], [True, True, False, True])
    assert not s.common_budget
    assert s.upper_end(0.025)[0] == math.inf
    assert s.median == 2.0


def test_the_exact_interval_holds_its_level():
    # Coverage of the true median (1 for the exponential of mean 1/ln 2) over 1500 cells
    # of 10 seeds, each censored at a common budget: the exact upper end is missed at most
    # 1.07% of the time at one-sided 2.5% (its attained tail 11/1024), up to sampling.
    rng = np.random.default_rng(3)
    budget, misses, trials = 3.0, 0, 1500
    for _ in range(trials):
        t = rng.exponential(1 / math.log(2), 10)
        s = stats.kaplan_meier(np.minimum(t, budget), t <= budget)
        misses += s.upper_end(0.025)[0] < 1.0
    assert misses / trials <= 11 / 1024 + 3 * math.sqrt(0.0107 * 0.99 / trials)


def test_clopper_pearson_by_hand():
    # At the extremes the interval has a closed form: k = 0 gives [0, 1 - (a/2)^(1/n)],
    # k = n gives [(a/2)^(1/n), 1].
    lo, hi = stats.clopper_pearson(0, 6)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 6))
    lo, hi = stats.clopper_pearson(10, 10)
    assert hi == 1.0 and lo == pytest.approx(0.025 ** (1 / 10))
    # In between: the ends are where the binomial tails equal 2.5% (scipy's binomtest by
    # its own route gives the same interval).
    from scipy.stats import binom, binomtest

    lo, hi = stats.clopper_pearson(9, 10)
    assert binom.sf(8, 10, lo) == pytest.approx(0.025) and binom.cdf(9, 10, hi) == pytest.approx(0.025)
    ci = binomtest(8, 10).proportion_ci(0.95, method="exact")
    assert stats.clopper_pearson(8, 10) == pytest.approx((ci.low, ci.high))
    assert stats.fmt_fraction(9, 10) == "9/10 [0.555, 0.997]"
    with pytest.raises(ValueError, match="k=11"):
        stats.clopper_pearson(11, 10)


def test_speedup_interval_and_bounds():
    eight = [True] * 8
    fast = stats.kaplan_meier([100.0] * 8, eight)
    slow = stats.kaplan_meier([400.0] * 8, eight)
    s = stats.speedup(fast, slow)
    assert (s.kind, s.ratio, s.low, s.high) == ("interval", 4.0, 4.0, 4.0)
    never = stats.kaplan_meier([1600.0] * 8, [False] * 8)
    s = stats.speedup(fast, never)  # "converges >= 16x faster (8/8 by 100; 0/8 by 1600)"
    assert (s.kind, s.low) == ("lower bound", 16.0)
    s = stats.speedup(never, fast)
    assert s.kind == "upper bound" and s.high == pytest.approx(100.0 / 1600.0)
    assert stats.speedup(never, never).kind == "none"


def test_a_median_beyond_the_budget_needs_enough_censored_seeds():
    # The speed-up's lower end may be missed 2.5% of the time at 95%; the baseline's
    # median gets half of that, 1.25%: "median beyond the budget" needs
    # P(X <= events | N, 1/2) <= 0.0125: 0/6 gives 1/64 = 0.0156 (not shown), 0/7 1/128.
    fast = stats.kaplan_meier([100.0] * 8, [True] * 8)
    assert stats.kaplan_meier([1600.0] * 5, [False] * 5).beyond_budget_p() == 1 / 32
    assert stats.kaplan_meier([9.0] + [1600.0] * 9, [True] + [False] * 9).beyond_budget_p() == 11 / 1024
    for n, low in ((2, 0.0), (6, 0.0), (7, 16.0)):
        s = stats.speedup(fast, stats.kaplan_meier([1600.0] * n, [False] * n))
        assert (s.kind, s.low) == ("lower bound", low), n
        assert ("not shown to lie beyond its budget" in s.note) == (low == 0.0)
    # At 1 - 0.05 / 2 (a claim over two cells) 0.625%: 7 seeds no longer suffice, 8 do.
    assert stats.speedup(fast, stats.kaplan_meier([1600.0] * 7, [False] * 7), level=0.975).low == 0.0
    assert stats.speedup(fast, stats.kaplan_meier([1600.0] * 8, [False] * 8), level=0.975).low == 16.0


def test_the_cell_gets_what_the_baselines_binomial_leaves_unspent():
    # Table 5's scene-A claim at 97.5%: the lower end may be missed 1.25% of the time.
    # The sparse side (0/10 by 2.3 M) attains 2^-10 of its 0.625% half; the SA side (9/10)
    # gets 1.25% - 2^-10 = 1.15%, enough for rank 9 (11/1024 = 1.07%): X_(9) = 614,400 and
    # the bound 2,304,000 / 614,400 = 3.75x. An equal split (0.625%) would need rank 10,
    # the censored seed, and bound nothing.
    sa = stats.kaplan_meier([102_400.0 * k for k in (1, 2, 2, 3, 3, 4, 5, 5, 6)] + [1_003_520.0],
                            [True] * 9 + [False])
    sparse = stats.kaplan_meier([2_304_000.0] * 10, [False] * 10)
    s = stats.speedup(sa, sparse, level=0.975)
    assert (s.kind, s.low) == ("lower bound", 2_304_000 / 614_400)
    assert sa.upper_end(0.00625)[0] == math.inf
    # Table 4's A/A2C at 99.17% (six cells): 6/6 with the last at the budget, sparse 0/12:
    # the cell may use 0.417% - 2^-12 = 0.39% < 1/64, so no finite bound.
    a2c = stats.kaplan_meier([204_800.0, 358_400, 409_600, 614_400, 819_200, 1_003_520], [True] * 6)
    s = stats.speedup(a2c, stats.kaplan_meier([1_740_800.0] * 12, [False] * 12), level=1 - 0.05 / 6)
    assert s.kind == "lower bound" and s.low == 0.0


def test_a_median_beyond_the_budget_uses_its_finite_interval_end():
    # 4 of 10 baseline seeds converge early (100-400), 6 are censored at 10 000: the KM
    # median lies beyond the budget, but the lower band reaches 0.5 at a finite step, and
    # that step, not the budget, is the lower end of the baseline's median.
    base = stats.kaplan_meier([100.0, 200, 300, 400] + [10_000.0] * 6, [True] * 4 + [False] * 6)
    fast = stats.kaplan_meier([50.0] * 8, [True] * 8)
    b = stats.kaplan_meier(base.durations, base.observed, level=0.975)
    assert base.median == math.inf and math.isfinite(b.median_ci[0]) and b.median_ci[0] < 10_000
    s = stats.speedup(fast, base)
    assert s.kind == "lower bound" and s.low == pytest.approx(b.median_ci[0] / 50.0)

def test_iqm_and_probability_of_improvement():
    v, lo, hi = stats.iqm([0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.0, 1.0])
    assert v == pytest.approx(0.7)  # mean of the middle four: 0.4, 0.6, 0.8, 1.0
    assert lo <= v <= hi
    # P(x > y) over all 3 x 3 pairs, ties half: x = [1, 2, 3], y = [2, 2, 0]:
    # 1: 0+0+1, 2: .5+.5+1, 3: 1+1+1 -> 6/9.
    p, lo, hi = stats.probability_of_improvement([1.0, 2.0, 3.0], [2.0, 2.0, 0.0])
    assert p == pytest.approx(6 / 9) and lo <= p <= hi
    assert stats.probability_of_improvement([1.0], [1.0])[0] == 0.5


def test_probability_of_improvement_interval_is_newcombes_and_never_zero_width():
    from scipy.stats import norm

    # Every seed above every seed of an all-zero baseline: p = 1, but not "[1.00, 1.00]".
    p, lo, hi = stats.probability_of_improvement([1.0] * 6, [0.0] * 6)
    assert (p, hi) == (1.0, 1.0) and 0.5 < lo < 0.9
    # The ends solve (p - t)^2 = z^2 V(t) with Newcombe's variance (m = n = 6, N* = 6).
    z, k = norm.ppf(0.975), 5
    v = lo * (1 - lo) / 36 * (1 + k * (1 - lo) / (2 - lo) + k * lo / (1 + lo))
    assert (1 - lo) ** 2 == pytest.approx(z * z * v, rel=1e-9)
    # More seeds, a tighter interval; the mirror image mirrors it.
    assert stats.probability_of_improvement([1.0] * 10, [0.0] * 10)[1] > lo
    q, qlo, qhi = stats.probability_of_improvement([0.0] * 6, [1.0] * 6)
    assert (q, qlo) == (0.0, 0.0) and qhi == pytest.approx(1 - lo)
    # Coverage on normal samples with theta = Phi(0.8 / sqrt 2) = 0.714, 8 seeds a side.
    rng = np.random.default_rng(2)
    theta = norm.cdf(0.8 / math.sqrt(2))
    hits = 0
    for _ in range(300):
        _, a, b = stats.probability_of_improvement(rng.normal(0.8, 1, 8), rng.normal(0, 1, 8))
        hits += a <= theta <= b
    assert 0.90 <= hits / 300 <= 0.99


def test_exact_iqm_ties_where_floating_point_does_not():
    # Middle scores {2/20, 4/20} and {3/20, 3/20} have the same IQM, 3/20; in floating
    # point the first is 0.15000000000000002 and the second 0.15.
    a = [0.0, 2 / 20, 4 / 20, 1.0]
    b = [0.0, 3 / 20, 3 / 20, 1.0]
    assert stats.iqm(a)[0] != stats.iqm(b)[0]
    assert stats.exact_iqm([0, Fraction(2, 20), Fraction(4, 20), 1]) == Fraction(3, 20)
    assert stats.exact_iqm([0, Fraction(3, 20), Fraction(3, 20), 1]) == Fraction(3, 20)
    rng = np.random.default_rng(5)
    for n in (1, 3, 6, 10, 16):  # rliable's definition, exactly
        x = rng.integers(0, 64, n) / 64
        assert float(stats.exact_iqm(x)) == pytest.approx(stats.iqm(x)[0], rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.one_of(st.floats(-1e6, 1e6), st.sampled_from([0.0, 0.5, 1.0])), min_size=1, max_size=40),
       st.booleans())
def test_iqm_point_is_rliables_aggregate_iqm_bit_for_bit(values, with_nan):
    from rliable import metrics

    x = np.array(values + ([math.nan] if with_nan else []), float).reshape(-1, 1)
    want = metrics.aggregate_iqm(x)  # scipy's trim_mean, the independent route
    got = stats.iqm_point(x)
    assert (math.isnan(got) and math.isnan(want)) or got == want


def _rliables_interval(x, func, seed):
    """The interval by rliable's own route (``get_interval_estimates``, one Python call of
    ``func`` per replicate), with the global RNG seeded as the wrappers seed it."""
    from rliable import library as rly

    from mjxreward.stats.aggregates import _seeded

    with _seeded(seed):
        point, ci = rly.get_interval_estimates(
            {"x": x.reshape(-1, 1)}, lambda s: np.array([func(s)]), reps=stats.REPS,
            random_state=np.random.RandomState(seed))
    return float(point["x"][0]), float(ci["x"][0, 0]), float(ci["x"][1, 0])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.one_of(st.floats(-1e6, 1e6), st.sampled_from([0.0, 0.5, 1.0])), min_size=2, max_size=300),
       st.integers(0, 2**31 - 1), st.booleans())
def test_bootstrap_intervals_are_rliables_bit_for_bit(values, seed, with_nan):
    # Sizes past 8 and 128 reach NumPy's unrolled and its recursive pairwise sums.
    x = np.array(values + ([math.nan] if with_nan else []), float)
    for got, want in ((stats.mean_interval(x, seed=seed), _rliables_interval(x, np.mean, seed)),
                      (stats.iqm(x, seed=seed), _rliables_interval(x, stats.iqm_point, seed))):
        assert np.array_equal(got, want, equal_nan=True), (got, want)


@pytest.mark.parametrize("n, k", [(1, 1), (4, 2), (7, 3), (12, 6)])
def test_exact_label_assignments_are_every_k_subset_once_in_lexicographic_order(n, k):
    import itertools

    masks, exact = permutation._label_assignments(n, k)
    want = [tuple(np.flatnonzero(row)) for row in masks]
    assert exact and want == list(itertools.combinations(range(n), k))


@pytest.mark.parametrize("low, high, claimed, null, want", [
    (250.0, 400.0, 200.0, 0.0, "reproduced in size"),  # the lower end reaches the claim
    (200.0, 400.0, 200.0, 0.0, "reproduced in size"),  # "at or above"
    (50.0, 250.0, 200.0, 0.0, "direction only"),       # excludes 0, not the claim
    (1.01, 50.0, 3.0, 1.0, "direction only"),          # [1.01, 50] does not show 3x
    (-10.0, 300.0, 200.0, 0.0, "inconclusive"),        # spans both
    (5.0, 120.0, 200.0, 0.0, "contradicted"),          # a real effect, surely below the claim
    (-50.0, -5.0, 29.2, 0.0, "contradicted"),          # the other sign
    (3.2, math.inf, 3.0, 1.0, "reproduced in size"),   # a lower bound that reaches 3x
    (1.6, math.inf, 3.0, 1.0, "direction only"),       # a lower bound below 3x
    (0.9, math.inf, 3.0, 1.0, "inconclusive"),         # a bound <= 1x says nothing
    (0.0, 2.5, 3.0, 1.0, "contradicted"),              # an upper bound below the claim
    (0.0, 5.0, 3.0, 1.0, "inconclusive"),
    (math.nan, math.nan, 3.0, 1.0, "inconclusive"),
])
def test_verdict_rule(low, high, claimed, null, want):
    assert stats.verdict(low, high, claimed, null) == want


def test_combining_cells():
    assert stats.combine([stats.NOT_WITHIN] * 2) == stats.NOT_WITHIN
    assert stats.combine([stats.NOT_WITHIN, "inconclusive"]) == "inconclusive"
    assert stats.NOT_WITHIN not in stats.DECISIVE
    assert stats.combine(["reproduced in size"] * 2) == "reproduced in size"
    assert stats.combine(["reproduced in size", "direction only"]) == "direction only"
    assert stats.combine(["direction only", "inconclusive"]) == "inconclusive"
    assert stats.combine(["inconclusive", "contradicted"]) == "contradicted"
    assert stats.combine([]) == "inconclusive"


def test_std_reduction():
    assert stats.std_reduction(0.5, 2.0) == 75.0
    assert stats.std_reduction(0.0, 2.0) == 100.0
    assert stats.std_reduction(3.0, 2.0) == -50.0
    assert stats.std_reduction(1.0, 0.0) is None


def test_percent_change():
    assert stats.percent_change(50, 100, lower_is_better=True) == 100.0
    assert stats.percent_change(200, 100, lower_is_better=True) == -50.0
    assert stats.percent_change(0.9, 1.0) == pytest.approx(-10.0)
    assert stats.percent_change(None, 1.0) is None
    assert stats.percent_change(1.0, 0.0) is None


def test_intervals_are_reproducible_and_leave_the_global_rng_alone():
    # rliable draws from NumPy's global RNG; the wrappers seed it per call and restore it.
    x = np.random.default_rng(0).normal(size=9)
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    assert stats.mean_interval(x) == stats.mean_interval(x)
    assert stats.iqm(x) == stats.iqm(x)
    assert stats.probability_of_improvement(x, x + 0.5) == stats.probability_of_improvement(x, x + 0.5)
    f = lambda a, b: a.mean() - b.mean()  # noqa: E731
    assert stats.two_sample_interval(x, x + 1, f) == stats.two_sample_interval(x, x + 1, f)
    assert np.array_equal(np.random.get_state()[1], before)


def test_the_statistics_import_no_jax_and_nothing_else_of_the_package():
    """mjxreward/stats/ is pure: every import of its modules is the standard library,
    NumPy, SciPy, lifelines, rliable or mjxreward.stats itself (read from the source, as
    importing it through the package would load JAX anyway)."""
    import ast
    import pathlib

    allowed = {"numpy", "scipy", "lifelines", "rliable"}
    folder = pathlib.Path(stats.__file__).parent
    assert sorted(p.name for p in folder.glob("*.py")) == [
        "__init__.py", "aggregates.py", "curves.py", "exact.py", "permutation.py", "sizing.py"]
    for path in folder.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom) else [])
            for name in names:
                root = name.split(".")[0]
                ok = (root in sys.stdlib_module_names or root in allowed
                      or name == "mjxreward.stats" or name.startswith("mjxreward.stats."))
                assert ok, f"{path.name} imports {name}"

