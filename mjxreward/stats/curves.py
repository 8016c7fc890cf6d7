"""Statistics of learning curves and the rule that judges each of the paper's claims
(re-exported, with the other modules' names, by :mod:`mjxreward.stats`).

Four families, each from the field's own library where one exists:

* **Convergence as a censored time to event** (``lifelines``). A seed converges at the
  first evaluation whose success rate reaches the threshold (0.9); a seed that never does
  is right-censored at its last evaluation. Per cell: the Kaplan-Meier curve of "not yet
  converged", its median (exact: the product-limit estimate in rational arithmetic) with
  a confidence interval, and the fraction converged by the budget. The median's
  interval is the exact, distribution-free order-statistic interval (binomial ranks)
  wherever every censored seed is censored at one common budget, as in every cell
  trained to its budget. Against a baseline: the log-rank test (an exact permutation
  test) and the speed-up (ratio of median steps) with an interval, or a one-sided bound
  when a median lies beyond its budget.
* **Fractions** (of seeds, of layouts) with their exact Clopper-Pearson interval.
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
from fractions import Fraction
from typing import Sequence

import numpy as np

from mjxreward.stats.aggregates import LEVEL
from mjxreward.stats.exact import half_binomial_cdf, upper_rank
from mjxreward.stats.permutation import REL_TIE

#: The graded verdicts, strongest first (docs/statistics.md states the rule).
VERDICTS = ("reproduced in size", "direction only", "contradicted", "inconclusive")
#: The verdict on "the cell converges" when its median lies beyond its budget: the paper
#: states no budget, so this is not among the decisive verdicts (:data:`DECISIVE`).
NOT_WITHIN = "not reproduced within its budget"
#: The verdicts that decide a claim of the paper.
DECISIVE = ("reproduced in size", "direction only", "contradicted")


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


# ------------------------------------------------------------ censored convergence


def _at_most_half(v: float) -> bool:
    """``v <= 0.5``, with values within :data:`REL_TIE` of 0.5 counted as 0.5."""
    return v <= 0.5 * (1 + REL_TIE)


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
      median_ci: ``(low, high)`` interval of the median at ``level``, equal tails: the
        exact order-statistic interval when :attr:`common_budget` (:meth:`lower_end`,
        :meth:`upper_end`); else where lifelines' exponential Greenwood bands reach 0.5.
        ``high`` is ``inf`` where the interval is open above; ``low`` is the budget where
        the median is shown to lie beyond it, and 0 where nothing bounds it below.
      converged_by_budget: 1 - KM(budget): the fraction converged by the last evaluation.
      timeline: (M,) steps of the KM curve.
      not_converged: (M,) the KM estimate of "not yet converged" on ``timeline``.
      level: coverage of ``median_ci``.
      common_budget: True when every censored seed is censored at the follow-up (the
        budget): the seeds were followed to one budget, and the exact ends apply.
    """

    durations: np.ndarray
    observed: np.ndarray
    median: float
    median_ci: tuple[float, float]
    converged_by_budget: float
    timeline: np.ndarray
    not_converged: np.ndarray
    level: float = LEVEL
    common_budget: bool = True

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
        if math.isfinite(self.median) or not self.common_budget:
            return 1.0
        return half_binomial_cdf(self.events, self.n)

    def at_level(self, level: float) -> "Survival":
        """The same seeds' fit with the median interval at ``level``."""
        return self if level == self.level else kaplan_meier(self.durations, self.observed, level)

    def upper_end(self, tail: float) -> tuple[float, float]:
        """A one-sided upper bound on the median, missed with probability at most ``tail``.

        With one common budget it is the order statistic ``X_(u)`` of the smallest rank
        ``u`` with ``P(Bin(N, 1/2) >= u) <= tail`` (the median lies above ``X_(u)`` only
        if ``u`` or more seeds converge before it): exact and distribution-free.
        ``X_(u)`` of a censored seed, or ``u = N + 1``, is open above (``inf``). Otherwise
        it is where lifelines' upper Greenwood band (at two-sided ``1 - 2 tail``) reaches
        0.5 while the curve is still above 0: a band that gets there only at S = 0,
        where lifelines sets it to 0, bounds nothing.

        Returns:
          ``(bound, attained)``: the bound in steps and the miss probability it attains
          (at most ``tail``; the binomial's steps leave the rest unspent).

        >>> kaplan_meier([100, 200, 300, 400, 500, 600], [1] * 6).upper_end(0.025)  # 2^-6
        (600.0, 0.015625)
        >>> kaplan_meier([100, 200, 300, 400, 500, 600], [1] * 6).upper_end(0.01)
        (inf, 0.0)
        """
        if not self.common_budget:
            t, band, sf = _greenwood(self, 1 - 2 * tail, upper=True)
            return _first_crossing(t[sf > 0], band[sf > 0]), tail
        u = upper_rank(self.n, tail)
        events = np.sort(self.durations[self.observed])
        bound = float(events[u - 1]) if u <= events.size else math.inf
        return bound, (half_binomial_cdf(self.n - u, self.n) if u <= self.n else 0.0)

    def lower_end(self, tail: float) -> tuple[float, float]:
        """A one-sided lower bound on the median, missed with probability at most ``tail``.

        With one common budget it is ``X_(l)`` for the largest rank ``l`` with
        ``P(Bin(N, 1/2) <= l - 1) <= tail``; ``l = 0`` bounds nothing (0 steps), and a
        censored ``X_(l)`` gives the budget: the median lies beyond it (the exact binomial
        of :meth:`beyond_budget_p`). Otherwise where lifelines' lower Greenwood band
        reaches 0.5, else 0.

        Returns:
          ``(bound, attained)`` as for :meth:`upper_end`.

        >>> kaplan_meier([1600.0] * 6, [0] * 6).lower_end(0.025)   # 2^-6 <= 0.025
        (1600.0, 0.015625)
        >>> kaplan_meier([1600.0] * 6, [0] * 6).lower_end(0.01)
        (0.0, 0.0)
        """
        if not self.common_budget:
            t, band, _ = _greenwood(self, 1 - 2 * tail, upper=False)
            low = _first_crossing(t, band)
            return (low if math.isfinite(low) else 0.0), tail
        l = self.n + 1 - upper_rank(self.n, tail)
        events = np.sort(self.durations[self.observed])
        if l == 0:
            return 0.0, 0.0
        bound = float(events[l - 1]) if l <= events.size else self.follow_up
        return bound, half_binomial_cdf(l - 1, self.n)


def _greenwood(s: "Survival", level: float, upper: bool):
    """``(times, band, curve)``: lifelines' exponential Greenwood band at ``level`` (the
    upper or the lower one) and the KM curve on the band's times, for seeds censored
    before the common budget."""
    from lifelines import KaplanMeierFitter

    km = KaplanMeierFitter(alpha=1 - level).fit(s.durations, s.observed)
    band = km.confidence_interval_
    t = np.asarray(band.index, float)
    sf = np.asarray(km.survival_function_at_times(t), float)
    return t, np.asarray(band.iloc[:, 1 if upper else 0], float), sf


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

    The curve comes from lifelines. The median is taken from the exact product limit
    (:func:`product_limit`), not from lifelines' floating-point curve: lifelines builds
    the curve as ``exp(sum(log(...)))``, so "3 of 6 converged" evaluates to
    0.5000000000000001, which is not at most 0.5, and its median would skip to the next
    convergence or to infinity. The median's interval is exact where every censored seed
    is censored at the budget (:meth:`Survival.upper_end`); Greenwood's band, which
    undershoots its level at 10-30 seeds, is used only where a seed was cut short.

    Args:
      durations: (N,) steps to convergence or censoring.
      observed: (N,) True where the seed converged.
      level: coverage of the median's interval (equal tails).

    >>> s = kaplan_meier([100, 200, 300, 1000, 1000, 1000], [1, 1, 1, 0, 0, 0])
    >>> s.median, round(s.converged_by_budget, 4), s.median_ci   # ranks 1 and 6 of 6
    (300.0, 0.5, (100.0, inf))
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
    km = KaplanMeierFitter().fit(d, e)
    exact = product_limit(d, e)
    median = next((t for t, s in exact if s <= Fraction(1, 2)), math.inf)
    sf = km.survival_function_
    fit = Survival(
        durations=d, observed=e, median=float(median), median_ci=(math.nan, math.nan),
        converged_by_budget=float(1 - exact[-1][1]) if exact else 0.0,
        timeline=np.asarray(sf.index, float), not_converged=np.asarray(sf.iloc[:, 0], float),
        level=level, common_budget=bool(np.all(d[~e] == d.max())),
    )
    tail = (1 - level) / 2
    return dataclasses.replace(fit, median_ci=(fit.lower_end(tail)[0], fit.upper_end(tail)[0]))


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

    The interval is ``[base_low / cell_high, base_high / cell_low]``. Each of its two
    ends may be missed with probability at most ``(1 - level) / 2``, and each end's share
    is split between the two medians by a rule fixed in advance: the baseline's median
    end (:meth:`Survival.lower_end` or :meth:`~Survival.upper_end`) gets at most half,
    and the cell's end gets what the baseline's exact binomial leaves unspent (its ranks
    attain only discrete tails, such as 2^-10 for 10 seeds; the attained tail depends on
    the seed counts, never on the curves). So with no baseline seed converged, its median
    lies beyond its budget when ``0.5^N`` is at most a quarter of ``1 - level``. A median
    beyond its budget has an open upper end.

    Args:
      cell, base: the two cells' fits.
      level: joint coverage (default: the cell's ``level``); a claim over k cells asks
        for ``1 - (1 - LEVEL) / k``.

    >>> fast = kaplan_meier([100, 100, 100, 100, 100, 100, 100, 100], [1] * 8)
    >>> never = kaplan_meier([1600] * 8, [0] * 8)
    >>> s = speedup(fast, never)
    >>> s.kind, s.low
    ('lower bound', 16.0)
    >>> speedup(fast, kaplan_meier([1600] * 5, [0] * 5)).low   # 0.5^5 > 0.0125: no bound
    0.0
    >>> speedup(kaplan_meier([0] * 8, [1] * 8), never).kind
    'none'
    """
    level = cell.level if level is None else level
    end = (1 - level) / 2
    c_reached, b_reached = math.isfinite(cell.median), math.isfinite(base.median)
    if c_reached and cell.median == 0:
        # Converged at the first evaluation, before any training: no ratio to speak of.
        return Speedup("none", math.nan, 0.0, math.inf)
    b_lo, spent = base.lower_end(end / 2)
    c_hi = cell.upper_end(end - spent)[0]
    b_hi, spent = base.upper_end(end / 2)
    c_lo = cell.lower_end(end - spent)[0]
    low = b_lo / c_hi if math.isfinite(c_hi) else 0.0
    high = b_hi / c_lo if c_lo > 0 else math.inf
    if c_reached and b_reached:
        return Speedup("interval", base.median / cell.median, low, high)

    def why(s: Survival, who: str, lo: float) -> str:
        if lo > 0:
            return ""
        return (f"{who}'s median is not shown to lie beyond its budget ({s.events}/{s.n} "
                f"seeds converged: P = {s.beyond_budget_p():.2g} > {end / 2:.3g})")

    if c_reached:
        return Speedup("lower bound", math.inf, low, math.inf, why(base, "the baseline", b_lo))
    if b_reached:
        return Speedup("upper bound", 0.0, 0.0, high, why(cell, "the cell", c_lo))
    return Speedup("none", math.nan, 0.0, math.inf)


# ------------------------------------------------------------------ the verdict rule


def verdict(low: float, high: float, claimed: float, null: float = 0.0) -> str:
    """The graded verdict on a claimed effect from an interval ``[low, high]`` of ours.

    ``claimed`` is the paper's effect and ``null`` the value of no effect, both on the
    interval's scale (e.g. % change: null 0; speed-up ratio: null 1), with the claimed
    effect above the null; every claim of the paper is an "at least" claim. A one-sided
    bound is the half-line it bounds (``[L, inf]`` for a lower bound) and is judged by the
    same rule:

    * reproduced in size: ``low >= claimed`` (an effect at least as large as claimed);
    * contradicted: ``high < claimed`` (the claimed size is excluded: the effect is
      smaller, or of the other sign);
    * direction only: ``low > null`` (a real effect in the claimed direction; its size
      is neither shown nor excluded);
    * inconclusive: otherwise (the interval spans both the claim and no effect).

    >>> verdict(250, 400, claimed=200), verdict(50, 250, claimed=200)
    ('reproduced in size', 'direction only')
    >>> verdict(-10, 300, claimed=200), verdict(5, 120, claimed=200)
    ('inconclusive', 'contradicted')
    >>> verdict(1.01, 50, claimed=3, null=1), verdict(0.9, math.inf, claimed=3, null=1)
    ('direction only', 'inconclusive')
    """
    if any(map(math.isnan, (low, high))):
        return "inconclusive"
    if high < claimed:
        return "contradicted"
    if low >= claimed:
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
    if NOT_WITHIN in verdicts and "inconclusive" not in verdicts:
        return NOT_WITHIN
    if all(v == "reproduced in size" for v in verdicts):
        return "reproduced in size"
    if all(v in ("reproduced in size", "direction only") for v in verdicts):
        return "direction only"
    return "inconclusive"
