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

import dataclasses
import math
import warnings
from fractions import Fraction
from typing import Sequence

import numpy as np

# The aggregates and the permutation tests live in their own modules; their names are
# this module's too (``stats.iqm``, ``stats.logrank_test``, ...).
from mjxreward.experiments.aggregates import (LEVEL, REPS, exact_iqm, iqm,  # noqa: F401
                                              iqm_point,
                                              mean_interval, probability_of_improvement,
                                              two_sample_interval)
from mjxreward.experiments.permutation import (_REL_TIE, EXACT_LIMIT,  # noqa: F401
                                               PERMUTATIONS, PValue, holm, logrank_p,
                                               logrank_test, mann_whitney_test)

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
        return half_binomial_cdf(self.events, self.n)

    def at_level(self, level: float) -> "Survival":
        """The same seeds' fit with the median interval at ``level``."""
        return self if level == self.level else kaplan_meier(self.durations, self.observed, level)

    def median_low(self, alpha: float) -> float:
        """A lower end for the median: its interval's, where finite; else the budget, when
        :meth:`beyond_budget_p` is at most ``alpha``; else 0 (nothing is known)."""
        if math.isfinite(self.median_ci[0]):
            return self.median_ci[0]
        return self.follow_up if self.beyond_budget_p() <= alpha else 0.0


def half_binomial_cdf(k: int, n: int) -> float:
    """``P(X <= k)`` for ``X ~ Binomial(n, 1/2)``, exactly: ``sum C(n, i), i <= k`` over 2^n.

    >>> half_binomial_cdf(0, 6), half_binomial_cdf(1, 10)
    (0.015625, 0.0107421875)
    """
    return sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n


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
    c, b = cell.at_level(1 - alpha), base.at_level(1 - alpha)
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
