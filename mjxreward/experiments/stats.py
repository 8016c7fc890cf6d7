"""Statistics of learning curves and the rule that judges each of the paper's claims.

Three families, each from the field's own library where one exists:

* **Convergence as a censored time to event** (``lifelines``). A seed converges at the
  first evaluation whose success rate reaches the threshold (0.9); a seed that never does
  is right-censored at its last evaluation. Per cell: the Kaplan-Meier curve of "not yet
  converged", its median (exact: the product-limit estimate in rational arithmetic) with
  a confidence interval, and the fraction converged by the budget. Against a baseline:
  the log-rank test (an exact permutation test for small cells), the Cox hazard ratio
  (when both sides have events) and the speed-up (ratio of median steps) with an
  interval, or a one-sided bound when a median lies beyond its budget.
* **Aggregates over seeds** (``rliable``): the interquartile mean (IQM) of the per-seed
  success AUC (also exact, for ranking without rounding), the probability of improvement
  over the baseline with Newcombe's score interval, and stratified bootstrap intervals
  for the after-convergence success figures.
* **Verdicts** (:func:`verdict`): one of :data:`VERDICTS`, from an interval (or a bound,
  a half-line) and the paper's figure, by the rule written in docs/statistics.md.

Everything here is host-side NumPy; nothing traces.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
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
#: Permutation tests enumerate every assignment of the group labels up to this many
#: (C(12, 6) = 924 for 6 against 6, C(20, 10) = 184 756 for 10 against 10); above it
#: they draw :data:`PERMUTATIONS` random assignments (p = (hits + 1) / (draws + 1)).
EXACT_LIMIT = 200_000
PERMUTATIONS = 100_000
#: Two floating-point statistics this close (relative) are equal: a permutation's
#: statistic "as extreme as" the observed one, or a confidence band "at" 0.5, must not
#: hinge on the last bits of a sum of logarithms.
_REL_TIE = 1e-9

#: The graded verdicts, strongest first (docs/statistics.md states the rule).
VERDICTS = ("reproduced in size", "direction only", "contradicted", "inconclusive")


# ----------------------------------------------------------------- the curve of one seed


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
    """The values of the evaluations *after* the converging one (empty when never
    converged, or when it converged at its last evaluation).

    The converging evaluation itself is left out: it was picked for reaching the
    threshold, so counting it would bias the window's mean success upward.

    >>> after_convergence([0, 1, 2, 3], [5.0, 6.0, 7.0, 8.0], [0.0, 1.0, 0.0, 1.0]).tolist()
    [7.0, 8.0]
    """
    c = convergence_step(steps, success, threshold)
    if c is None:
        return np.array([])
    s = np.asarray(steps, float)
    return np.asarray(values, float)[s > c]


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


# ------------------------------------------------------------ censored convergence


def _at_most_half(v: float) -> bool:
    """``v <= 0.5``, with values within :data:`_REL_TIE` of 0.5 counted as 0.5."""
    return v <= 0.5 * (1 + _REL_TIE)


def _first_crossing(times: np.ndarray, values: np.ndarray) -> float:
    """The first time at which ``values`` is at most 0.5 (``inf`` if never)."""
    hit = [t for t, v in zip(times, values) if _at_most_half(float(v))]
    return float(hit[0]) if hit else math.inf


def product_limit(durations: Sequence[float], observed: Sequence[bool]) -> list[tuple[float, Fraction]]:
    """The Kaplan-Meier estimate of "not yet converged" in exact rational arithmetic.

    At each distinct convergence step ``t`` with ``n`` seeds still at risk (duration
    ``>= t``) and ``d`` converging there, the curve is multiplied by ``(n - d) / n``.

    Returns:
      ``[(t, S(t)), ...]`` at the distinct convergence steps, in order.

    >>> product_limit([1, 2, 3, 9, 9, 9], [1, 1, 1, 0, 0, 0])[-1]
    (3.0, Fraction(1, 2))
    """
    d = np.asarray(durations, float)
    e = np.asarray(observed, bool)
    s, out = Fraction(1), []
    for t in np.unique(d[e]):
        n = int((d >= t).sum())
        k = int(((d == t) & e).sum())
        s *= Fraction(n - k, n)
        out.append((float(t), s))
    return out


@dataclasses.dataclass(frozen=True)
class Survival:
    """Convergence of one cell's seeds as a censored time to event.

    Attributes:
      durations: (N,) steps to convergence, or to the last evaluation when censored.
      observed: (N,) bool, True where the seed converged.
      median: Kaplan-Meier median steps to convergence: the first step at which the
        exact product-limit estimate of "not yet converged" is at most 1/2 (``inf`` when
        it stays above 1/2 within the budget).
      median_ci: ``(low, high)`` interval of the median at ``level``: where the lower
        and the upper exponential Greenwood band first reach 0.5 (``inf`` where never).
      converged_by_budget: 1 - KM(budget): the fraction converged by the last evaluation.
      timeline: (M,) steps of the KM curve.
      not_converged: (M,) the KM estimate of "not yet converged" on ``timeline``.
      level: coverage of ``median_ci``.
    """

    durations: np.ndarray
    observed: np.ndarray
    median: float
    median_ci: tuple[float, float]
    converged_by_budget: float
    timeline: np.ndarray
    not_converged: np.ndarray
    level: float = LEVEL

    @property
    def n(self) -> int:
        return int(self.durations.size)

    @property
    def events(self) -> int:
        return int(self.observed.sum())

    @property
    def follow_up(self) -> float:
        """The longest follow-up (the budget): a median not reached lies beyond it."""
        return float(self.durations.max())

    def beyond_budget_p(self) -> float:
        """One-sided p of "the median lies at or before the budget", from the exact
        binomial: with every seed followed to the budget, the number converged by it is
        Binomial(N, F), and a median at or before the budget means F >= 1/2, so
        ``p = P(X <= events | N, 1/2)``. With no seed converged it is 0.5^N: 2 seeds give
        0.25, 6 give 0.016. ``1.0`` when the median is reached or a seed was censored
        before the budget (the binomial needs every seed followed to it).

        >>> kaplan_meier([9.0] * 6, [0] * 6).beyond_budget_p()
        0.015625
        """
        if math.isfinite(self.median) or np.any(~self.observed & (self.durations < self.follow_up)):
            return 1.0
        return sum(math.comb(self.n, k) for k in range(self.events + 1)) / 2 ** self.n

    def median_low(self, alpha: float) -> float:
        """A lower end for the median: its interval's, where finite; else the budget, when
        :meth:`beyond_budget_p` is at most ``alpha``; else 0 (nothing is known)."""
        if math.isfinite(self.median_ci[0]):
            return self.median_ci[0]
        return self.follow_up if self.beyond_budget_p() <= alpha else 0.0


def censor(conv_steps: Sequence[float | None], budgets: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Per-seed ``(durations, observed)`` from convergence steps (``None``: never) and
    each seed's budget (its last evaluation's step).

    >>> d, e = censor([300.0, None], [1000.0, 1000.0])
    >>> d.tolist(), e.tolist()
    ([300.0, 1000.0], [True, False])
    """
    if len(conv_steps) != len(budgets) or not len(budgets):
        raise ValueError(f"need one budget per seed, got {len(conv_steps)} steps and "
                         f"{len(budgets)} budgets")
    d = np.array([b if c is None else c for c, b in zip(conv_steps, budgets)], float)
    return d, np.array([c is not None for c in conv_steps])


def kaplan_meier(durations: Sequence[float], observed: Sequence[bool],
                 level: float = LEVEL) -> Survival:
    """Kaplan-Meier fit of steps to convergence.

    The curve and its exponential Greenwood band come from lifelines. The median is
    taken from the exact product limit (:func:`product_limit`), not from lifelines'
    floating-point curve: lifelines builds the curve as ``exp(sum(log(...)))``, so "3 of 6
    converged" evaluates to 0.5000000000000001, which is not at most 0.5, and its median
    would skip to the next convergence or to infinity. The band's crossings of 0.5 count
    values within a relative 1e-9 of 0.5 as 0.5, for the same reason.

    Args:
      durations: (N,) steps to convergence or censoring.
      observed: (N,) True where the seed converged.
      level: coverage of the median's interval.

    >>> s = kaplan_meier([100, 200, 300, 1000, 1000, 1000], [1, 1, 1, 0, 0, 0])
    >>> s.median, round(s.converged_by_budget, 4)
    (300.0, 0.5)
    >>> kaplan_meier([1000, 1000], [0, 0]).median
    inf
    """
    from lifelines import KaplanMeierFitter

    d = np.asarray(durations, float)
    e = np.asarray(observed, bool)
    if d.ndim != 1 or d.shape != e.shape or not d.size:
        raise ValueError(f"durations and observed must be non-empty 1-D of equal length, "
                         f"got {d.shape} and {e.shape}")
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level}")
    km = KaplanMeierFitter(alpha=1 - level).fit(d, e)
    exact = product_limit(d, e)
    median = next((t for t, s in exact if s <= Fraction(1, 2)), math.inf)
    band = km.confidence_interval_
    t = np.asarray(band.index, float)
    lo, hi = (_first_crossing(t, np.asarray(band.iloc[:, j], float)) for j in (0, 1))
    sf = km.survival_function_
    return Survival(
        durations=d, observed=e, median=float(median), median_ci=(lo, hi),
        converged_by_budget=float(1 - exact[-1][1]) if exact else 0.0,
        timeline=np.asarray(sf.index, float), not_converged=np.asarray(sf.iloc[:, 0], float),
        level=level,
    )


# ------------------------------------------------------------ permutation tests


@dataclasses.dataclass(frozen=True)
class PValue:
    """A two-sided test's p-value and how it was computed.

    ``method`` is ``"exact"`` (every assignment of the group labels enumerated),
    ``"Monte Carlo"`` (:data:`PERMUTATIONS` random assignments), ``"chi-square"`` (the
    large-sample approximation) or ``"none"`` (nothing to compare: p = 1).
    """

    p: float
    method: str
    permutations: int = 0

    def __str__(self) -> str:
        return f"{self.p:.2g} ({self.method})"


def _label_assignments(n: int, k: int, seed: int = 0) -> tuple[np.ndarray, bool]:
    """``(masks, exact)``: (P, n) bool rows, each marking ``k`` of ``n`` seeds as group a;
    all C(n, k) of them when that is at most :data:`EXACT_LIMIT`, else random draws."""
    if math.comb(n, k) <= EXACT_LIMIT:
        masks = np.zeros((math.comb(n, k), n), bool)
        for row, idx in enumerate(itertools.combinations(range(n), k)):
            masks[row, list(idx)] = True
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
    hits = int(np.sum(vals >= obs - _REL_TIE * max(abs(obs), 1e-300)))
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


def logrank_test(a: Survival, b: Survival, seed: int = 0) -> PValue:
    """Two-sided log-rank test of "a and b converge at the same rate".

    A permutation test of the log-rank chi-square statistic (exact when the label
    assignments number at most :data:`EXACT_LIMIT`, else Monte Carlo): under the null
    the group labels are exchangeable, because every seed is followed to the same fixed
    budget. When the two budgets differ, both sides are censored at the shorter one
    first, so that the censoring is common. A seed censored before that horizon (a run
    cut short) breaks exchangeability: then lifelines' chi-square approximation is used.
    The chi-square approximation overstates small samples: at 6 against 6 no
    permutation p can be below 2/924.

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
        from lifelines.statistics import logrank_test as chi2_test

        return PValue(float(chi2_test(a.durations, b.durations, a.observed, b.observed).p_value),
                    "chi-square")
    return _permutation_test(_logrank_chi2(d, e), len(d), a.n, seed)


def logrank_p(a: Survival, b: Survival) -> float:
    """The p-value of :func:`logrank_test`.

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


def hazard_ratio(a: Survival, b: Survival, level: float = LEVEL):
    """Cox proportional-hazards ratio (lifelines) of converging, ``a`` against ``b``, with
    its interval: ``(hr, low, high)``; > 1 means ``a`` converges sooner. ``None`` when a
    side has no event (the partial likelihood has no finite maximum; use
    :func:`speedup`'s bound instead), or when the fit has no finite interval (groups
    perfectly separated in time)."""
    import pandas as pd
    from lifelines import CoxPHFitter

    if a.events == 0 or b.events == 0:
        return None
    df = pd.DataFrame({"T": np.r_[a.durations, b.durations],
                       "E": np.r_[a.observed, b.observed].astype(int),
                       "a": np.r_[np.ones(a.n), np.zeros(b.n)]})
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            cph = CoxPHFitter(alpha=1 - level).fit(df, "T", "E")
        except Exception:  # noqa: BLE001 -- lifelines' ConvergenceError and kin
            return None
        lo, hi = np.exp(np.asarray(cph.confidence_intervals_, float)[0])
        hr = float(cph.hazard_ratios_.iloc[0])
    # Perfectly separated groups drive the coefficient to infinity: no finite interval.
    if not all(map(math.isfinite, (hr, lo, hi))) or lo == 0:
        return None
    return hr, float(lo), float(hi)


@dataclasses.dataclass(frozen=True)
class Speedup:
    """How many times fewer steps a cell needs to converge than its baseline.

    ``ratio`` is ``baseline median / cell median``; ``[low, high]`` holds it at the
    level asked for (a half-line for a bound). ``kind`` says what is known:
    ``"interval"`` (both medians reached), ``"lower bound"`` (the baseline's median lies
    beyond its budget: ratio >= ``low``), ``"upper bound"`` (the cell's median lies
    beyond its budget: ratio <= ``high``), or ``"none"`` (neither median reached, or the
    cell's median is 0 steps: it met the threshold untrained). ``note`` says why a bound
    is weaker than the budgets suggest.
    """

    kind: str
    ratio: float
    low: float
    high: float
    note: str = ""


def speedup(cell: Survival, base: Survival, level: float | None = None) -> Speedup:
    """The speed-up of ``cell`` over ``base`` in median steps to convergence.

    The interval divides the baseline's median interval by the cell's:
    ``[base_low / cell_high, base_high / cell_low]``, each median interval taken at
    coverage ``1 - (1 - level) / 2`` so that both hold together with probability at least
    ``level`` (Bonferroni). A median beyond its budget has an open upper end; its lower
    end is its interval's where that is finite (some seeds converged), else the budget,
    but only when "the median lies beyond the budget" itself holds at one-sided
    ``(1 - level) / 2`` by the exact binomial (:meth:`Survival.beyond_budget_p`: 6 seeds
    with none converged suffice, 2 do not); else it is 0 and the bound says nothing.

    Args:
      cell, base: the two cells' fits.
      level: joint coverage (default: the cell's ``level``); a claim over k cells asks
        for ``1 - (1 - LEVEL) / k``.

    >>> fast = kaplan_meier([100, 100, 100, 100, 100, 100, 100, 100], [1] * 8)
    >>> never = kaplan_meier([1600] * 8, [0] * 8)
    >>> s = speedup(fast, never)
    >>> s.kind, s.low
    ('lower bound', 16.0)
    >>> speedup(fast, kaplan_meier([1600] * 2, [0] * 2)).low   # 0.5^2 > 0.025: no bound
    0.0
    >>> speedup(kaplan_meier([0] * 8, [1] * 8), never).kind
    'none'
    """
    level = cell.level if level is None else level
    alpha = (1 - level) / 2
    c = kaplan_meier(cell.durations, cell.observed, 1 - alpha)
    b = kaplan_meier(base.durations, base.observed, 1 - alpha)
    c_reached, b_reached = math.isfinite(c.median), math.isfinite(b.median)
    if c_reached and c.median == 0:
        # Converged at the first evaluation, before any training: no ratio to speak of.
        return Speedup("none", math.nan, 0.0, math.inf)
    c_hi, b_hi = c.median_ci[1], b.median_ci[1]
    c_lo, b_lo = c.median_low(alpha), b.median_low(alpha)
    low = b_lo / c_hi if math.isfinite(c_hi) else 0.0
    high = b_hi / c_lo if c_lo > 0 else math.inf
    if c_reached and b_reached:
        return Speedup("interval", b.median / c.median, low, high)

    def why(s: Survival, who: str) -> str:
        if math.isfinite(s.median_ci[0]) or s.median_low(alpha) > 0:
            return ""
        return (f"{who}'s median is not shown to lie beyond its budget ({s.events}/{s.n} "
                f"seeds converged: P = {s.beyond_budget_p():.2g} > {alpha:.3g})")

    if c_reached:
        return Speedup("lower bound", math.inf, low, math.inf, why(b, "the baseline"))
    if b_reached:
        return Speedup("upper bound", 0.0, 0.0, high, why(c, "the cell"))
    return Speedup("none", math.nan, 0.0, math.inf)


# ------------------------------------------------------------ aggregates (rliable)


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


def iqm(scores: Sequence[float], level: float = LEVEL, seed: int = 0):
    """Interquartile mean of per-seed scores with rliable's stratified bootstrap
    interval: ``(iqm, low, high)``.

    >>> v, lo, hi = iqm([0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.0, 1.0])
    >>> round(v, 4), bool(lo <= v <= hi)
    (0.7, True)
    """
    from rliable import library as rly
    from rliable import metrics

    x = np.asarray(scores, float).reshape(-1, 1)
    if not x.size:
        raise ValueError("iqm needs at least one score")
    with _seeded(seed):
        point, ci = rly.get_interval_estimates(
            {"x": x}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=REPS,
            confidence_interval_size=level, random_state=_rs(seed))
    return float(point["x"][0]), float(ci["x"][0, 0]), float(ci["x"][1, 0])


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
    (all equal for one seed).

    >>> mean_interval([3.0])
    (3.0, 3.0, 3.0)
    """
    from rliable import library as rly

    x = np.asarray(samples, float).reshape(-1, 1)
    if x.size == 0:
        raise ValueError("mean_interval needs at least one sample")
    if x.size == 1:
        v = float(x[0, 0])
        return v, v, v
    with _seeded(seed):
        point, ci = rly.get_interval_estimates(
            {"x": x}, lambda s: np.array([np.mean(s)]), reps=REPS,
            confidence_interval_size=level, random_state=_rs(seed))
    return float(point["x"][0]), float(ci["x"][0, 0]), float(ci["x"][1, 0])


# ------------------------------------------------------------------ the verdict rule


def verdict(low: float, high: float, claimed: float, null: float = 0.0,
            at_least: bool = True) -> str:
    """The graded verdict on a claimed effect from an interval ``[low, high]`` of ours.

    ``claimed`` is the paper's effect and ``null`` the value of no effect, both on the
    interval's scale (e.g. % change: null 0; speed-up ratio: null 1), with the claimed
    effect above the null. A one-sided bound is the half-line it bounds (``[L, inf]``
    for a lower bound) and is judged by the same rule. For an "at least" claim:

    * reproduced in size: ``low >= claimed`` (an effect at least as large as claimed);
    * contradicted: ``high < claimed`` (the claimed size is excluded: the effect is
      smaller, or of the other sign);
    * direction only: ``low > null`` (a real effect in the claimed direction; its size
      is neither shown nor excluded);
    * inconclusive: otherwise (the interval spans both the claim and no effect).

    For a point claim (``at_least=False``) "contradicted" is also ``low > claimed``, and
    "reproduced in size" is an interval holding the claim and excluding no effect.

    >>> verdict(250, 400, claimed=200), verdict(50, 250, claimed=200)
    ('reproduced in size', 'direction only')
    >>> verdict(-10, 300, claimed=200), verdict(5, 120, claimed=200)
    ('inconclusive', 'contradicted')
    >>> verdict(1.01, 50, claimed=3, null=1), verdict(0.9, math.inf, claimed=3, null=1)
    ('direction only', 'inconclusive')
    """
    if any(map(math.isnan, (low, high))):
        return "inconclusive"
    if high < claimed or (not at_least and low > claimed):
        return "contradicted"
    if low >= claimed or (not at_least and null < low <= claimed <= high):
        return "reproduced in size"
    if low > null:
        return "direction only"
    return "inconclusive"


def combine(verdicts: Sequence[str]) -> str:
    """One verdict for a claim over several cells (e.g. both scenes), each judged at the
    Bonferroni level: contradicted if any cell contradicts it, reproduced in size if all
    do, direction only if each cell gives at least the direction, else inconclusive.

    >>> combine(["reproduced in size", "direction only"]), combine(["contradicted", "reproduced in size"])
    ('direction only', 'contradicted')
    """
    if not verdicts:
        return "inconclusive"
    if "contradicted" in verdicts:
        return "contradicted"
    if all(v == "reproduced in size" for v in verdicts):
        return "reproduced in size"
    if all(v in ("reproduced in size", "direction only") for v in verdicts):
        return "direction only"
    return "inconclusive"
