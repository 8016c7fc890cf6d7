"""Statistics of learning curves and the rule that judges each of the paper's claims.

Three families, each from the field's own library where one exists:

* **Convergence as a censored time to event** (``lifelines``). A seed converges at the
  first evaluation whose success rate reaches the threshold (0.9); a seed that never does
  is right-censored at its last evaluation. Per cell: the Kaplan-Meier curve of "not yet
  converged", its median with a confidence interval, and the fraction converged by the
  budget. Against a baseline: the log-rank test, the Cox hazard ratio (when both sides
  have events) and the speed-up (ratio of median steps) with an interval, or a one-sided
  bound when a median is not reached within the budget.
* **Aggregates over seeds** (``rliable``): the interquartile mean (IQM) of the per-seed
  success AUC, the probability of improvement over the baseline, and stratified
  bootstrap intervals for both and for the after-convergence success figures.
* **Verdicts** (:func:`verdict`): one of "reproduced", "contradicted", "inconclusive",
  "bound only", from an interval (or bound) and the paper's figure, by the rule written
  in docs/statistics.md.

Everything here is host-side NumPy; nothing traces.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import warnings
from typing import Callable, Sequence

import numpy as np

#: Coverage of every interval in the reports.
LEVEL = 0.95
#: Bootstrap replications (rliable's default is 50 000; 2 000 keeps a report in seconds
#: and moves a 95% percentile bound by well under its own width).
REPS = 2000

VERDICTS = ("reproduced", "contradicted", "inconclusive", "bound only")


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
    """The values of the evaluations from convergence on (empty when never converged).

    >>> after_convergence([0, 1, 2], [5.0, 6.0, 7.0], [0.0, 1.0, 1.0]).tolist()
    [6.0, 7.0]
    """
    c = convergence_step(steps, success, threshold)
    if c is None:
        return np.array([])
    s = np.asarray(steps, float)
    return np.asarray(values, float)[s >= c]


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


@dataclasses.dataclass(frozen=True)
class Survival:
    """Convergence of one cell's seeds as a censored time to event.

    Attributes:
      durations: (N,) steps to convergence, or to the last evaluation when censored.
      observed: (N,) bool, True where the seed converged.
      median: Kaplan-Meier median steps to convergence (``inf`` when the curve of "not
        yet converged" stays above 0.5 within the budget).
      median_ci: ``(low, high)`` interval of the median at ``level`` (``inf`` where
        unbounded).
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
    """Kaplan-Meier fit (lifelines) of steps to convergence.

    The median is lifelines' ``median_survival_time_``: the first step at which the
    estimate of "not yet converged" is at most 0.5; its interval comes from the
    pointwise (exponential Greenwood) band of the curve.

    Args:
      durations: (N,) steps to convergence or censoring.
      observed: (N,) True where the seed converged.
      level: coverage of the median's interval.

    >>> s = kaplan_meier([100, 200, 300, 400, 1000, 1000], [1, 1, 1, 1, 0, 0])
    >>> s.median, round(s.converged_by_budget, 4)
    (400.0, 0.6667)
    >>> kaplan_meier([1000, 1000], [0, 0]).median
    inf
    """
    from lifelines import KaplanMeierFitter
    from lifelines.utils import median_survival_times

    d = np.asarray(durations, float)
    e = np.asarray(observed, bool)
    if d.ndim != 1 or d.shape != e.shape or not d.size:
        raise ValueError(f"durations and observed must be non-empty 1-D of equal length, "
                         f"got {d.shape} and {e.shape}")
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level}")
    km = KaplanMeierFitter(alpha=1 - level).fit(d, e)
    ci = median_survival_times(km.confidence_interval_)
    lo, hi = (float(v) for v in np.asarray(ci, float).ravel()[:2])
    sf = km.survival_function_
    return Survival(
        durations=d, observed=e, median=float(km.median_survival_time_),
        median_ci=(lo, hi),
        converged_by_budget=float(1.0 - km.survival_function_at_times(d.max()).iloc[0]),
        timeline=np.asarray(sf.index, float), not_converged=np.asarray(sf.iloc[:, 0], float),
        level=level,
    )


def logrank_p(a: Survival, b: Survival) -> float:
    """Two-sided log-rank p-value (lifelines) of "a and b converge at the same rate";
    1.0 when neither side has an event (nothing to compare).

    >>> round(logrank_p(kaplan_meier([1, 2, 3, 4], [1, 1, 1, 1]),
    ...                 kaplan_meier([10, 10, 10, 10], [0, 0, 0, 0])), 4)
    0.0067
    """
    from lifelines.statistics import logrank_test

    if a.events + b.events == 0:
        return 1.0
    return float(logrank_test(a.durations, b.durations, a.observed, b.observed).p_value)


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

    ``ratio`` is ``baseline median / cell median``. ``kind`` says what is known:
    ``"interval"`` (both medians reached: ``low <= ratio <= high``), ``"lower bound"``
    (the baseline's median lies beyond its budget: ratio > ``low``), ``"upper bound"``
    (the cell's median lies beyond its budget: ratio < ``high``), or ``"none"`` (neither
    median reached, or the cell's median is 0 steps: it met the threshold untrained).
    """

    kind: str
    ratio: float
    low: float
    high: float


def speedup(cell: Survival, base: Survival) -> Speedup:
    """The speed-up of ``cell`` over ``base`` in median steps to convergence.

    The interval divides the baseline's median interval by the cell's:
    ``[base_low / cell_high, base_high / cell_low]``, each median interval taken at
    coverage ``1 - (1 - level) / 2`` so that both hold together with probability at least
    ``level`` (Bonferroni). A median not reached is only known to lie beyond the budget:
    the baseline's then bounds the ratio from below by ``base.follow_up / cell_high``,
    the cell's bounds it from above by ``base_high / cell.follow_up``.

    >>> fast = kaplan_meier([100, 100, 100, 100, 100, 100, 100, 100], [1] * 8)
    >>> never = kaplan_meier([1600] * 8, [0] * 8)
    >>> s = speedup(fast, never)
    >>> s.kind, s.low
    ('lower bound', 16.0)
    >>> speedup(kaplan_meier([0] * 8, [1] * 8), never).kind
    'none'
    """
    level = 1 - (1 - cell.level) / 2
    c = kaplan_meier(cell.durations, cell.observed, level)
    b = kaplan_meier(base.durations, base.observed, level)
    c_reached, b_reached = math.isfinite(c.median), math.isfinite(b.median)
    if c_reached and c.median == 0:
        # Converged at the first evaluation, before any training: no ratio to speak of.
        return Speedup("none", math.nan, 0.0, math.inf)
    c_hi = c.median_ci[1] if c_reached else math.inf
    c_lo = c.median_ci[0] if c_reached else c.follow_up
    b_lo = b.median_ci[0] if b_reached else b.follow_up
    b_hi = b.median_ci[1] if b_reached else math.inf
    low = b_lo / c_hi if math.isfinite(c_hi) else 0.0
    high = b_hi / c_lo if c_lo > 0 else math.inf
    if c_reached and b_reached:
        return Speedup("interval", b.median / c.median, low, high)
    if c_reached:
        return Speedup("lower bound", math.inf, low, math.inf)
    if b_reached:
        return Speedup("upper bound", 0.0, 0.0, high)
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


def probability_of_improvement(x: Sequence[float], y: Sequence[float], level: float = LEVEL,
                               seed: int = 0):
    """P(a seed of ``x`` scores higher than a seed of ``y``), ties counting half
    (rliable), with its stratified bootstrap interval: ``(p, low, high)``.

    >>> probability_of_improvement([1.0, 1.0, 0.9], [0.0, 0.1, 0.2])[0]
    1.0
    """
    from rliable import library as rly
    from rliable import metrics

    a = np.asarray(x, float).reshape(-1, 1)
    b = np.asarray(y, float).reshape(-1, 1)
    with _seeded(seed):
        point, ci = rly.get_interval_estimates(
            {"p": [a, b]}, lambda s, t: np.array([metrics.probability_of_improvement(s, t)]),
            reps=REPS, confidence_interval_size=level, random_state=_rs(seed))
    return float(point["p"][0]), float(ci["p"][0, 0]), float(ci["p"][1, 0])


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
    """The verdict on a claimed effect from an interval ``[low, high]`` of ours.

    ``claimed`` is the paper's effect and ``null`` the value of no effect, both on the
    interval's scale (e.g. % change: null 0; speed-up ratio: null 1), with the claimed
    effect above the null. For an "at least" claim:

    * contradicted: ``high < claimed`` (the effect is surely smaller than claimed, or of
      the other sign);
    * reproduced: ``low > null`` and ``high >= claimed`` (a real effect, as large as
      claimed is within reach);
    * inconclusive: otherwise (the interval spans the claimed effect and no effect).

    For a point claim (``at_least=False``) "contradicted" is also ``low > claimed``.

    >>> verdict(50, 250, claimed=200), verdict(-10, 300, claimed=200), verdict(5, 120, claimed=200)
    ('reproduced', 'inconclusive', 'contradicted')
    """
    if any(map(math.isnan, (low, high))):
        return "inconclusive"
    if high < claimed or (not at_least and low > claimed):
        return "contradicted"
    if low > null:
        return "reproduced"
    return "inconclusive"


def bound_verdict(kind: str, bound: float, claimed: float) -> str:
    """The verdict when only a one-sided bound is known (a median beyond its budget).

    A lower bound (ours > ``bound``) is "bound only" whatever its size: it cannot
    contradict an "at least" claim, and it confirms one only as far as the bound goes
    (the report says whether it reaches the claim). An upper bound below the claim
    contradicts it (ours < ``bound`` < claimed); otherwise it is "inconclusive".

    >>> bound_verdict("lower bound", 16.0, 3.0), bound_verdict("upper bound", 0.5, 3.0)
    ('bound only', 'contradicted')
    """
    if kind == "lower bound":
        return "bound only"
    if kind == "upper bound" and bound < claimed:
        return "contradicted"
    return "inconclusive"
