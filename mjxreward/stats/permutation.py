"""Permutation tests of two cells' seeds: the log-rank test of convergence and the
Mann-Whitney test of per-seed scores, exact for small cells, with Holm's adjustment (of
the Mann-Whitney tests of an n sweep).

Under "no difference" the group labels of the pooled seeds are exchangeable when every
seed is followed to the same fixed budget, so the share of labellings whose statistic is
at least as extreme as the observed one is an exact p-value; the chi-square
approximation of the log-rank test overstates small samples, and is not used. Re-exported by
:mod:`mjxreward.stats`.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Callable, Sequence

import numpy as np

#: Permutation tests enumerate every assignment of the group labels up to this many
#: (C(12, 6) = 924 for 6 against 6, C(20, 10) = 184 756 for 10 against 10); above it
#: they draw :data:`PERMUTATIONS` random assignments (p = (hits + 1) / (draws + 1)).
EXACT_LIMIT = 200_000
PERMUTATIONS = 100_000
#: Two floating-point statistics this close (relative) are equal: a permutation's
#: statistic "as extreme as" the observed one, or a confidence band "at" 0.5, must not
#: hinge on the last bits of a sum of logarithms.
REL_TIE = 1e-9

@dataclasses.dataclass(frozen=True)
class PValue:
    """A two-sided test's p-value and how it was computed.

    ``method`` is ``"exact"`` (every assignment of the group labels enumerated),
    ``"Monte Carlo"`` (:data:`PERMUTATIONS` random assignments), ``"none"`` (nothing to
    compare: p = 1) or ``"not exchangeable"`` (a seed was cut short before the common
    horizon, so no permutation test is valid: p is NaN).

    A Monte Carlo p at its floor (no drawn labelling as extreme: ``1 / (draws + 1)``)
    prints as a bound, since the draws only show that the exact p is small:

    >>> str(PValue(1 / 100_001, "Monte Carlo", 100_000)), str(PValue(0.0123, "exact", 924))
    ('< 2e-05 (Monte Carlo)', '0.012 (exact)')
    """

    p: float
    method: str
    permutations: int = 0

    def __str__(self) -> str:
        if math.isnan(self.p):
            return f"– ({self.method})"
        if self.method == "Monte Carlo" and self.p * (self.permutations + 1) < 1.5:
            return f"< {2 / self.permutations:.0e} (Monte Carlo)"
        return f"{self.p:.2g} ({self.method})"


def _label_assignments(n: int, k: int, seed: int = 0) -> tuple[np.ndarray, bool]:
    """``(masks, exact)``: (P, n) bool rows, each marking ``k`` of ``n`` seeds as group a;
    all C(n, k) of them when that is at most :data:`EXACT_LIMIT`, else random draws."""
    count = math.comb(n, k)
    if count <= EXACT_LIMIT:
        # itertools' lexicographic order, filled in one step: a Python loop over the rows
        # took 8.5 s of a 65 s cProfile of results/table3's rebuild.
        idx = np.fromiter(itertools.chain.from_iterable(itertools.combinations(range(n), k)),
                          dtype=np.intp, count=count * k).reshape(count, k)
        masks = np.zeros((count, n), bool)
        masks[np.arange(count)[:, None], idx] = True
        return masks, True
    rng = np.random.default_rng(seed)
    order = np.argsort(rng.random((PERMUTATIONS, n)), axis=1)
    masks = np.zeros((PERMUTATIONS, n), bool)
    np.put_along_axis(masks, order[:, :k], True, axis=1)
    return masks, False


def _permutation_test(stat: Callable[[np.ndarray], np.ndarray], n: int, k: int,
                      seed: int = 0) -> PValue:
    """Two-sided permutation test: ``stat`` maps (P, n) label masks to (P,) statistics,
    large meaning extreme; row 0 of the call is the observed labelling (the first ``k``
    seeds are group a)."""
    observed = np.zeros((1, n), bool)
    observed[0, :k] = True
    obs = float(stat(observed)[0])
    masks, exact = _label_assignments(n, k, seed)
    vals = stat(masks)
    hits = int(np.sum(vals >= obs - REL_TIE * max(abs(obs), 1e-300)))
    if exact:
        return PValue(hits / len(masks), "exact", len(masks))
    return PValue((hits + 1) / (len(masks) + 1), "Monte Carlo", len(masks))


def _logrank_chi2(d: np.ndarray, e: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """The log-rank chi-square statistic ``(O_a - E_a)^2 / V`` as a function of the
    group masks, over the pooled seeds' ``(durations, observed)``."""
    times = np.unique(d[e])
    at_risk = (d[:, None] >= times[None, :]).astype(float)             # (n, J)
    event = ((d[:, None] == times[None, :]) & e[:, None]).astype(float)  # (n, J)
    n_j, d_j = at_risk.sum(0), event.sum(0)
    shrink = np.where(n_j > 1, (n_j - d_j) / np.maximum(n_j - 1, 1), 0.0)

    def stat(masks: np.ndarray) -> np.ndarray:
        m = masks.astype(float)
        n_a, d_a = m @ at_risk, m @ event
        frac = n_a / n_j
        o_e = (d_a - d_j * frac).sum(1)
        v = (d_j * frac * (1 - frac) * shrink).sum(1)
        return np.where(v > 0, o_e ** 2 / np.where(v > 0, v, 1.0), 0.0)

    return stat


def logrank_test(a: "Survival", b: "Survival", seed: int = 0) -> PValue:
    """Two-sided log-rank test of "a and b converge at the same rate".

    A permutation test of the log-rank chi-square statistic (exact when the label
    assignments number at most :data:`EXACT_LIMIT`, else Monte Carlo): under the null
    the group labels are exchangeable, because every seed is followed to the same fixed
    budget. When the two budgets differ, both sides are censored at the shorter one
    first, so that the censoring is common. A seed censored before that horizon (a run
    cut short) breaks exchangeability: then no p-value is given (method "not
    exchangeable", p NaN) rather than the chi-square approximation, which overstates
    small samples (at 6 against 6 no permutation p can be below 2/924, where chi-square
    reports 1e-4) and which no published cell needs.

    >>> from mjxreward.stats import kaplan_meier
    >>> fast = kaplan_meier([1, 2, 3, 4], [1, 1, 1, 1])
    >>> never = kaplan_meier([10, 10, 10, 10], [0, 0, 0, 0])
    >>> t = logrank_test(fast, never)
    >>> t.p, t.method, t.permutations   # 2 of the 70 labellings are as extreme
    (0.02857142857142857, 'exact', 70)
    """
    if a.events + b.events == 0:
        return PValue(1.0, "none")
    horizon = min(a.follow_up, b.follow_up)
    d = np.minimum(np.r_[a.durations, b.durations], horizon)
    e = np.r_[a.observed, b.observed] & (np.r_[a.durations, b.durations] <= horizon)
    if not e.any():
        return PValue(1.0, "none")
    if np.any(~e & (d < horizon)):
        return PValue(math.nan, "not exchangeable")
    return _permutation_test(_logrank_chi2(d, e), len(d), a.n, seed)


def logrank_p(a: "Survival", b: "Survival") -> float:
    """The p-value of :func:`logrank_test`.

    >>> from mjxreward.stats import kaplan_meier
    >>> logrank_p(kaplan_meier([5, 5], [0, 0]), kaplan_meier([5, 5], [0, 0]))
    1.0
    """
    return logrank_test(a, b).p


def mann_whitney_test(x: Sequence[float], y: Sequence[float], seed: int = 0) -> PValue:
    """Two-sided Mann-Whitney (Wilcoxon rank-sum) permutation test of "a seed of ``x``
    and a seed of ``y`` are equally likely to score higher", on midranks (ties share
    their rank), exact up to :data:`EXACT_LIMIT` labellings.

    >>> mann_whitney_test([3.0, 4.0, 5.0], [0.0, 1.0, 2.0]).p   # 2 of 20 as extreme
    0.1
    """
    from scipy.stats import rankdata

    pooled = np.r_[np.asarray(x, float), np.asarray(y, float)]
    k, n = len(x), len(pooled)
    if k == 0 or k == n:
        raise ValueError(f"mann_whitney_test needs seeds on both sides, got {k} and {n - k}")
    ranks = rankdata(pooled)
    centre = k * (n + 1) / 2
    return _permutation_test(lambda m: np.abs(m.astype(float) @ ranks - centre), n, k, seed)


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm's step-down adjustment of several p-values (one claim over several cells, or
    one n against every other n): the family-wise error stays at most the level.

    >>> [round(v, 9) for v in holm([0.01, 0.04, 0.03])]  # 3 x 0.01, 2 x 0.03, max(.06, .04)
    [0.03, 0.06, 0.06]
    """
    p = np.asarray(pvalues, float)
    m = p.size
    out = np.empty(m)
    running = 0.0
    for rank, i in enumerate(np.argsort(p, kind="stable")):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return [float(v) for v in out]
