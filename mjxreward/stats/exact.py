"""Exact binomial tools: the Binomial(n, 1/2) tail behind the median's order-statistic
ends and the "median beyond its budget" rule, and Clopper-Pearson's interval of a
fraction. Re-exported by :mod:`mjxreward.stats`; host-side, no JAX.
"""

from __future__ import annotations

import math

import numpy as np

from mjxreward.stats.aggregates import LEVEL


def half_binomial_cdf(k: int, n: int) -> float:
    """``P(X <= k)`` for ``X ~ Binomial(n, 1/2)``, exactly: ``sum C(n, i), i <= k`` over 2^n.

    >>> half_binomial_cdf(0, 6), half_binomial_cdf(1, 10)
    (0.015625, 0.0107421875)
    """
    return sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n


def upper_rank(n: int, tail: float) -> int:
    """The smallest rank ``u`` in 1..n+1 with ``P(Bin(n, 1/2) >= u) <= tail``: the order
    statistic ``X_(u)`` of ``n`` seeds is an upper bound on their median missed with
    probability at most ``tail`` (``n + 1``: no order statistic is). By symmetry
    ``n + 1 - u`` is the lower rank.

    >>> upper_rank(6, 0.025), upper_rank(6, 0.0156), upper_rank(10, 0.0125), upper_rank(20, 0.025)
    (6, 7, 9, 15)
    """
    u = n + 1
    while u > 1 and half_binomial_cdf(n - (u - 1), n) <= tail:
        u -= 1
    return u


def clopper_pearson(k: int, n: int, level: float = LEVEL) -> tuple[float, float]:
    """The exact (Clopper-Pearson) interval of a fraction ``k`` of ``n`` (seeds that
    converged, layouts solved): the beta quantiles ``B(a/2; k, n-k+1)`` and
    ``B(1-a/2; k+1, n-k)``, 0 and 1 at the extremes. Coverage is at least ``level``.

    >>> [round(v, 3) for v in clopper_pearson(9, 10)], [round(v, 3) for v in clopper_pearson(8, 10)]
    ([0.555, 0.997], [0.444, 0.975])
    """
    from scipy.stats import beta

    if not (isinstance(k, (int, np.integer)) and isinstance(n, (int, np.integer)) and 0 <= k <= n and n > 0):
        raise ValueError(f"need integers 0 <= k <= n, n > 0; got k={k!r}, n={n!r}")
    a = 1 - level
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def fmt_fraction(k: int, n: int, level: float = LEVEL) -> str:
    """``"9/10 [0.555, 0.997]"``: a count with its exact interval (:func:`clopper_pearson`).

    >>> fmt_fraction(9, 10), fmt_fraction(0, 6)
    ('9/10 [0.555, 0.997]', '0/6 [0, 0.459]')
    """
    lo, hi = clopper_pearson(k, n, level)
    return f"{k}/{n} [{lo:.3g}, {hi:.3g}]"
