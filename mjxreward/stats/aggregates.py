"""Aggregates over a cell's seeds (rliable): the interquartile mean (also exact, for
ranking), the probability of improvement with Newcombe's score interval, and stratified
bootstrap intervals. Re-exported by :mod:`mjxreward.stats`.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from fractions import Fraction
from typing import Callable, Sequence

import numpy as np

#: Coverage of every interval in the reports.
LEVEL = 0.95
#: Bootstrap replications (rliable's default is 50 000; 2 000 keeps a report in seconds
#: and moves a 95% percentile bound by well under its own width).
REPS = 2000

def _rs(seed: int):
    return np.random.RandomState(seed)


@contextlib.contextmanager
def _seeded(seed: int):
    """rliable's stratified bootstraps draw their indices from NumPy's *global* RNG
    (``np.random.choice``) and ignore ``random_state``; seed it for the call, then put
    the caller's state back, so every interval in a report is reproducible."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # arch's notice that RandomState is old
            yield
    finally:
        np.random.set_state(state)


def iqm_point(scores: np.ndarray) -> float:
    """rliable's ``aggregate_iqm`` (scipy's ``trim_mean(scores, 0.25, axis=None)``) by the
    same operations, so bit-identical, without scipy's per-call argument handling (three
    quarters of the IQM intervals' time in a report rebuild when rliable called it once
    per resample; docs/statistics.md). :func:`iqm`'s resamples go through the same
    row-wise trim, :func:`_iqm_rows`, all at once.

    >>> iqm_point(np.array([[0.0], [0.5], [1.0], [4.0]]))
    0.75
    """
    a = np.ravel(np.asarray(scores))
    if a.size == 0:  # scipy's empty input
        return math.nan
    if not np.issubdtype(a.dtype, np.floating):  # scipy promotes integers to float64
        a = a.astype(np.float64)
    return float(_iqm_rows(a[None])[0])


def _iqm_rows(rows: np.ndarray) -> np.ndarray:
    """The IQM of each row of ``rows`` (``(k, n)`` floats), by scipy's operations row by
    row (the same partition and the same pairwise sum of each row); NaN for a row that
    holds a NaN (scipy's ``nan_policy="propagate"``)."""
    lo = int(0.25 * rows.shape[1])
    hi = rows.shape[1] - lo
    out = np.partition(rows, (lo, hi - 1), axis=1)[:, lo:hi].mean(axis=1)
    out[np.isnan(rows).any(axis=1)] = np.nan
    return out


def iqm(scores: Sequence[float], level: float = LEVEL, seed: int = 0):
    """Interquartile mean of per-seed scores with rliable's stratified bootstrap
    interval: ``(iqm, low, high)``, bit for bit what ``rliable.library.
    get_interval_estimates`` gives (see :func:`_stratified_replicates`).

    >>> v, lo, hi = iqm([0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.0, 1.0])
    >>> round(v, 4), bool(lo <= v <= hi)
    (0.7, True)
    """
    x = np.asarray(scores, float).reshape(-1)
    if not x.size:
        raise ValueError("iqm needs at least one score")
    reps = _iqm_rows(_stratified_replicates(x, seed))
    return (iqm_point(x), *_percentile_interval(reps, level))


def _stratified_replicates(x: np.ndarray, seed: int) -> np.ndarray:
    """The ``REPS`` resamples, ``(REPS, n)``, that rliable's ``StratifiedBootstrap`` of the
    one-task scores ``x`` (``n`` seeds) draws with NumPy's global RNG seeded ``seed``.

    rliable draws each replicate's indices with ``np.random.choice(n, (n, 1))``, one call
    per replicate; one call for all of them reads the same stream (legacy ``randint``
    draws one 32-bit word per index, with no buffer kept between calls), and the
    replicates' statistics are then taken row by row in one NumPy call instead of
    ``REPS`` Python calls: 50 to 75 times faster for 10 seeds (docs/statistics.md). The
    caller's global RNG state is put back.

    >>> _stratified_replicates(np.array([0.0, 1.0]), seed=0)[:3].tolist()
    [[0.0, 1.0], [1.0, 0.0], [1.0, 1.0]]
    """
    with _seeded(seed):
        idx = np.random.choice(x.size, (REPS, x.size), replace=True)
    return x[idx]


def _percentile_interval(reps: np.ndarray, level: float) -> tuple[float, float]:
    """arch's percentile interval of bootstrap replicates (``conf_int(method=
    "percentile")``, the method rliable uses), by its own arithmetic."""
    alpha = (1.0 - level) / 2
    lower, upper = np.percentile(reps, [100 * alpha, 100 * (1.0 - alpha)])
    return float(lower), float(upper)


def exact_iqm(scores: Sequence[float | Fraction]) -> Fraction:
    """The interquartile mean in exact rational arithmetic: rliable's definition
    (scipy's ``trim_mean(x, 0.25)``: ``floor(N / 4)`` scores cut from each end), over the
    scores' exact values. Two cells whose IQMs are equal are then equal, not apart in the
    last floating-point digit, so a ranking's stated tie-break decides them.

    >>> exact_iqm([Fraction(1, 3), Fraction(2, 3), 0, 1])   # floor(4/4) = 1 cut each end
    Fraction(1, 2)
    """
    x = sorted(Fraction(v) for v in scores)
    if not x:
        raise ValueError("exact_iqm needs at least one score")
    cut = int(0.25 * len(x))
    kept = x[cut:len(x) - cut]
    return sum(kept, Fraction(0)) / len(kept)


def _newcombe_interval(theta: float, m: int, n: int, level: float) -> tuple[float, float]:
    """Newcombe's score-type interval for P(X > Y) (method 5 of Newcombe, Stat. Med. 25,
    2006): the roots of ``(theta_hat - t)^2 = z^2 V(t)``, with the Hanley-McNeil variance
    ``V(t) = t (1 - t) / (m n) [1 + (N* - 1)(1 - t) / (2 - t) + (N* - 1) t / (1 + t)]``
    and ``N* = (m + n) / 2``. Unlike a bootstrap it is not of zero width when every seed
    of one side beats every seed of the other."""
    from scipy.optimize import brentq
    from scipy.stats import norm

    z = float(norm.ppf(1 - (1 - level) / 2))
    k = (m + n) / 2 - 1

    def f(t):
        v = t * (1 - t) / (m * n) * (1 + k * (1 - t) / (2 - t) + k * t / (1 + t))
        return (theta - t) ** 2 - z * z * v

    # f < 0 strictly inside (0, 1) at theta_hat; nudge an end estimate off the root at 0
    # or 1 (V vanishes there) so that each bracket holds the other root.
    eps = 1e-12
    lo = 0.0 if theta <= 0 else brentq(f, 0.0, min(theta, 1 - eps))
    hi = 1.0 if theta >= 1 else brentq(f, max(theta, eps), 1.0)
    return float(lo), float(hi)


def probability_of_improvement(x: Sequence[float], y: Sequence[float], level: float = LEVEL):
    """P(a seed of ``x`` scores higher than a seed of ``y``), ties counting half
    (rliable's estimate), with Newcombe's score interval: ``(p, low, high)``.

    A percentile bootstrap of this statistic has zero width when the two sides do not
    overlap ("1.00 [1.00, 1.00]" against an all-zero baseline), which is no 95%
    interval; Newcombe's interval keeps near-nominal coverage there. The exact test of
    "no difference" is :func:`mann_whitney_test`.

    >>> p, lo, hi = probability_of_improvement([1.0, 1.0, 0.9], [0.0, 0.1, 0.2])
    >>> p, hi, bool(0.3 < lo < 0.9)
    (1.0, 1.0, True)
    """
    from rliable import metrics

    a = np.asarray(x, float).reshape(-1, 1)
    b = np.asarray(y, float).reshape(-1, 1)
    if not a.size or not b.size:
        raise ValueError(f"probability_of_improvement needs seeds on both sides, got "
                         f"{a.size} and {b.size}")
    p = float(metrics.probability_of_improvement(a, b))
    return (p, *_newcombe_interval(p, a.size, b.size, level))


def two_sample_interval(x: Sequence[float], y: Sequence[float],
                        func: Callable[[np.ndarray, np.ndarray], float],
                        level: float = LEVEL, seed: int = 0):
    """``func(x, y)`` (e.g. a % change of means) with a bootstrap interval resampling the
    seeds of ``x`` and ``y`` independently (rliable's ``StratifiedIndependentBootstrap``):
    ``(value, low, high)``. Replicates where ``func`` is undefined (NaN) are dropped.

    >>> v, lo, hi = two_sample_interval([2.0, 2.0], [1.0, 1.0], lambda a, b: a.mean() - b.mean())
    >>> v, lo, hi
    (1.0, 1.0, 1.0)
    """
    from rliable import library as rly

    a = np.asarray(x, float).reshape(-1, 1)
    b = np.asarray(y, float).reshape(-1, 1)
    value = float(func(a[:, 0], b[:, 0]))
    with _seeded(seed):
        boot = rly.StratifiedIndependentBootstrap(a, b, random_state=_rs(seed))
        reps = np.array([func(s[:, 0], t[:, 0]) for (s, t), _ in boot.bootstrap(REPS)], float)
    reps = reps[~np.isnan(reps)]
    if not reps.size:
        return value, math.nan, math.nan
    alpha = (1 - level) / 2
    return value, float(np.quantile(reps, alpha)), float(np.quantile(reps, 1 - alpha))


def mean_interval(samples: Sequence[float], level: float = LEVEL, seed: int = 0):
    """Mean over seeds with rliable's stratified bootstrap interval: ``(mean, low, high)``
    (all equal for one seed), bit for bit what ``rliable.library.get_interval_estimates``
    gives (see :func:`_stratified_replicates`).

    >>> mean_interval([3.0])
    (3.0, 3.0, 3.0)
    """
    x = np.asarray(samples, float).reshape(-1)
    if x.size == 0:
        raise ValueError("mean_interval needs at least one sample")
    if x.size == 1:
        v = float(x[0])
        return v, v, v
    reps = _stratified_replicates(x, seed).mean(axis=1)
    return (float(np.mean(x)), *_percentile_interval(reps, level))


def percent_change(new: float | None, base: float | None, lower_is_better: bool = False):
    """Improvement of ``new`` over ``base`` in percent (positive = better).

    For steps (``lower_is_better``) the paper's "convergence rate" is the inverse of the
    steps, so the change is ``base / new - 1``: converging in half the steps is +100%.
    For means it is ``new / base - 1``.

    Returns:
      The percentage, or ``None`` when either value is missing or a divisor is 0.

    >>> percent_change(50.0, 100.0, lower_is_better=True)
    100.0
    >>> round(percent_change(1.1, 1.0), 6)
    10.0
    """
    if new is None or base is None:
        return None
    if lower_is_better:
        return None if new == 0 else 100.0 * (base / new - 1.0)
    return None if base == 0 else 100.0 * (new / base - 1.0)


def std_reduction(new: float | None, base: float | None):
    """How much lower ``new``'s std is than ``base``'s, in percent (the paper's "std
    -28.7%" is a reduction of 28.7): ``100 (1 - new / base)``; ``None`` when ``base`` is
    0 or missing. Finite when ``new`` is 0 (a 100% reduction), unlike ``base / new - 1``.

    >>> std_reduction(0.5, 2.0)
    75.0
    >>> std_reduction(0.0, 2.0), std_reduction(1.0, 0.0)
    (100.0, None)
    """
    if new is None or base is None or base == 0:
        return None
    return 100.0 * (1.0 - new / base)
