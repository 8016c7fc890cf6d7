"""Statistics on synthetic curves with known answers."""

import math

import numpy as np
import pytest

from mjxreward.experiments import stats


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


def test_after_convergence_takes_tail():
    steps = [0, 10, 20, 30, 40]
    success = [0.0, 0.5, 0.9, 0.7, 1.0]
    returns = [1, 2, 3, 4, 5]
    np.testing.assert_array_equal(stats.after_convergence(steps, returns, success), [3, 4, 5])
    assert stats.after_convergence(steps, returns, [0] * 5).size == 0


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


def test_logrank_by_hand():
    # Group a converges at 1, 2, 3, 4; group b (4 seeds) is censored at 10. At each event
    # time t with n at risk (n_a in a): E_a = n_a / n, V = n_a n_b (n - 1) / (n^2 (n - 1)).
    # t=1: 4/8, 16/64; t=2: 3/7, 12/49; t=3: 2/6, 8/36; t=4: 1/5, 4/25.
    e_a = 4 / 8 + 3 / 7 + 2 / 6 + 1 / 5
    var = 16 / 64 + 12 / 49 + 8 / 36 + 4 / 25
    chi2 = (4 - e_a) ** 2 / var
    p_hand = math.erfc(math.sqrt(chi2 / 2))  # survival function of chi-square, 1 dof
    a = stats.kaplan_meier([1, 2, 3, 4], [True] * 4)
    b = stats.kaplan_meier([10] * 4, [False] * 4)
    assert stats.logrank_p(a, b) == pytest.approx(p_hand, rel=1e-9)
    assert stats.logrank_p(b, b) == 1.0  # no events at all
    assert stats.hazard_ratio(a, b) is None  # b never converges: no finite ratio


def test_hazard_ratio_orders_the_groups():
    rng = np.random.default_rng(0)
    fast = stats.kaplan_meier(rng.exponential(1.0, 40), np.ones(40, bool))
    slow = stats.kaplan_meier(rng.exponential(4.0, 40), np.ones(40, bool))
    hr, lo, hi = stats.hazard_ratio(fast, slow)
    assert 1.0 < lo < hr < hi  # true ratio 4
    assert lo < 4.0 < hi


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


def test_iqm_and_probability_of_improvement():
    v, lo, hi = stats.iqm([0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.0, 1.0])
    assert v == pytest.approx(0.7)  # mean of the middle four: 0.4, 0.6, 0.8, 1.0
    assert lo <= v <= hi
    # P(x > y) over all 3 x 3 pairs, ties half: x = [1, 2, 3], y = [2, 2, 0]:
    # 1: 0+0+1, 2: .5+.5+1, 3: 1+1+1 -> 6/9.
    p, lo, hi = stats.probability_of_improvement([1.0, 2.0, 3.0], [2.0, 2.0, 0.0])
    assert p == pytest.approx(6 / 9) and lo <= p <= hi
    assert stats.probability_of_improvement([1.0], [1.0])[0] == 0.5


@pytest.mark.parametrize("low, high, claimed, null, want", [
    (50.0, 250.0, 200.0, 0.0, "reproduced"),     # excludes 0, reaches the claim
    (-10.0, 300.0, 200.0, 0.0, "inconclusive"),  # spans both
    (5.0, 120.0, 200.0, 0.0, "contradicted"),    # a real effect, surely below the claim
    (-50.0, -5.0, 29.2, 0.0, "contradicted"),    # the other sign
    (1.5, math.inf, 3.0, 1.0, "reproduced"),     # speed-up ratio, null 1x
    (0.8, 5.0, 3.0, 1.0, "inconclusive"),
    (math.nan, math.nan, 3.0, 1.0, "inconclusive"),
])
def test_verdict_rule(low, high, claimed, null, want):
    assert stats.verdict(low, high, claimed, null) == want


def test_point_claims_and_bounds():
    assert stats.verdict(30.0, 40.0, 16.6, at_least=False) == "contradicted"  # surely above
    assert stats.verdict(10.0, 20.0, 16.6, at_least=False) == "reproduced"
    assert stats.bound_verdict("lower bound", 16.0, 3.0) == "bound only"
    assert stats.bound_verdict("lower bound", 2.0, 3.0) == "bound only"
    assert stats.bound_verdict("upper bound", 0.5, 3.0) == "contradicted"
    assert stats.bound_verdict("upper bound", 5.0, 3.0) == "inconclusive"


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
