"""Statistics on synthetic curves with known answers."""

import numpy as np
import pytest

from mjxreward import stats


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


def test_bootstrap_coverage_of_normal_mean():
    # 95% intervals of the mean of N(0, 1) samples of size 30 should cover 0 about 95% of
    # the time; over 300 trials, a correct percentile bootstrap lands in [0.88, 0.99]
    # (slight under-coverage is expected of the percentile method at n = 30).
    rng = np.random.default_rng(1)
    covered = 0
    trials = 300
    for t in range(trials):
        lo, hi = stats.bootstrap_ci(rng.normal(size=30), seed=t, n_boot=1000)
        covered += lo <= 0.0 <= hi
    assert 0.88 <= covered / trials <= 0.99


def test_bootstrap_edge_cases():
    assert stats.bootstrap_ci([3.0]) == (3.0, 3.0)
    lo, hi = stats.bootstrap_ci([1.0, 1.0, 1.0], stat=np.std)
    assert lo == hi == 0.0
    # A stat without an axis argument falls back to the loop and gives the same interval.
    a = stats.bootstrap_ci([1, 5, 2, 8, 3], stat=np.median, seed=3)
    b = stats.bootstrap_ci([1, 5, 2, 8, 3], stat=lambda v: float(np.median(v)), seed=3)
    assert a == b
    with pytest.raises(ValueError, match="non-empty"):
        stats.bootstrap_ci([])
    with pytest.raises(ValueError, match="level"):
        stats.bootstrap_ci([1, 2], level=1.5)


def test_percent_change():
    assert stats.percent_change(50, 100, lower_is_better=True) == 100.0
    assert stats.percent_change(200, 100, lower_is_better=True) == -50.0
    assert stats.percent_change(0.9, 1.0) == pytest.approx(-10.0)
    assert stats.percent_change(None, 1.0) is None
    assert stats.percent_change(1.0, 0.0) is None
