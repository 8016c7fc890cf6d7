"""Statistics of learning curves, as the paper's tables report them (host-side NumPy).

Convergence is the number of environment steps until the evaluation success rate first
reaches a threshold (0.9); the "mean" and "standard deviation" of a converged run are taken
over the evaluations from convergence on. Intervals are percentile bootstraps over seeds.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np


def convergence_step(steps: Sequence[float], success: Sequence[float],
                     threshold: float = 0.9) -> float | None:
    """Environment steps at the first evaluation whose success rate reaches ``threshold``.

    Args:
      steps: (T,) environment steps of each evaluation, increasing.
      success: (T,) success rate at each evaluation, in [0, 1].
      threshold: the success rate that counts as converged.

    Returns:
      The step, or ``None`` when the curve never reaches the threshold.

    >>> convergence_step([0, 10, 20, 30], [0.1, 0.5, 0.95, 0.8])
    20.0
    >>> convergence_step([0, 10], [0.1, 0.2]) is None
    True
    """
    s = np.asarray(steps, float)
    v = np.asarray(success, float)
    if s.shape != v.shape or s.ndim != 1:
        raise ValueError(f"steps and success must be 1-D of equal length, got {s.shape}, {v.shape}")
    hit = np.nonzero(v >= threshold)[0]
    return float(s[hit[0]]) if hit.size else None


def after_convergence(steps, values, success, threshold: float = 0.9) -> np.ndarray:
    """The values of the evaluations from convergence on (empty when never converged).

    >>> after_convergence([0, 1, 2], [5.0, 6.0, 7.0], [0.0, 1.0, 1.0]).tolist()
    [6.0, 7.0]
    """
    c = convergence_step(steps, success, threshold)
    if c is None:
        return np.array([])
    s = np.asarray(steps, float)
    return np.asarray(values, float)[s >= c]


def bootstrap_ci(samples: Sequence[float], stat: Callable = np.mean, level: float = 0.95,
                 n_boot: int = 2000, seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of ``stat`` over ``samples`` (e.g. one value per seed).

    Args:
      samples: (N,) values; N >= 1.
      stat: statistic of a 1-D array (mean, std, ...).
      level: coverage of the interval.
      n_boot: bootstrap resamples.
      seed: RNG seed (the interval is deterministic for a given seed).

    Returns:
      ``(low, high)``; both equal ``stat(samples)`` when N == 1.

    >>> lo, hi = bootstrap_ci([1.0, 2.0, 3.0, 4.0])
    >>> bool(lo < 2.5 < hi)
    True
    """
    x = np.asarray(samples, float)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"bootstrap_ci needs a non-empty 1-D sample, got shape {x.shape}")
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level}")
    if x.size == 1:
        v = float(stat(x))
        return v, v
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(n_boot, x.size))
    try:  # vectorised when stat takes an axis (np.mean, np.std, ...)
        boots = np.asarray(stat(x[idx], axis=1), float)
    except TypeError:
        boots = np.array([stat(x[i]) for i in idx])
    alpha = (1 - level) / 2
    return float(np.quantile(boots, alpha)), float(np.quantile(boots, 1 - alpha))


def percent_change(new: float | None, base: float | None, lower_is_better: bool = False):
    """Improvement of ``new`` over ``base`` in percent (positive = better).

    For convergence steps (``lower_is_better``) the paper's "convergence rate" is the
    inverse of the steps, so the change is ``base / new - 1``: converging in half the
    steps is +100%. For means and stds it is ``new / base - 1``.

    Returns:
      The percentage, or ``None`` when either value is missing or ``base`` is 0.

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
