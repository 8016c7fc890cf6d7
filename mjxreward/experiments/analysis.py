"""The statistics of an experiment's cells, each against its baseline, and the n sweep.

Input: each cell's evaluation rows (``metrics.jsonl``: seed, env_steps, success_rate,
return, ...). Output: :class:`CellStats` per cell, :class:`Comparison` of each cell with
its baseline-reward cell and the n-sweep ranking. The verdicts on the paper's claims are
:mod:`mjxreward.experiments.claims`'s; the figures come
from :mod:`mjxreward.stats` (lifelines, rliable).

Why success and not return for the "mean" and "std" claims: the paper compares returns of
*different* reward functions (sparse pays a bonus on arrival, the dense ones pay terms on
every step, on other scales), so a % change of raw returns measures the reward's units,
not the policy. The success rate after convergence is the same quantity in every cell; its
mean and std over the evaluations after convergence replace the paper's return figures.
"""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction
from typing import Mapping, Sequence

import numpy as np

from mjxreward import stats


# ----------------------------------------------------------------- per cell


@dataclasses.dataclass
class CellStats:
    """Statistics of one cell over its seeds (``None`` where no seed converged).

    Attributes (per-seed lists are in seed order):
      convergence_steps: steps to convergence per seed (``None``: never).
      budgets: each seed's last evaluation step (its censoring time).
      survival: the Kaplan-Meier summary of convergence.
      convergence_mean, convergence_ci: mean steps over the converged seeds, interval.
      seed_success_mean, seed_success_std: per converged seed, the mean and std of the
        success rate over the evaluations from convergence on.
      success_mean, success_mean_ci, success_std: their means over seeds.
      return_mean, return_mean_ci, return_std, return_std_ci: the same for the return.
      seed_auc: per seed, the mean success over all evaluations (the area under the
        success curve per unit of budget).
      seed_auc_exact: the same as exact fractions of the logged success values.
      auc_iqm: ``(iqm, low, high)`` of ``seed_auc`` (rliable).
      auc_iqm_exact: the IQM of ``seed_auc_exact`` as a fraction (ranks without rounding).
      success_auc: the plain mean of ``seed_auc``.
      final_success, final_collision, final_distance: the last evaluation's, averaged
        over seeds (NaN when not logged).
    """

    cell: dict
    seeds: int
    converged: int
    convergence_steps: list
    budgets: list
    survival: stats.Survival
    convergence_mean: float | None
    convergence_ci: tuple | None
    seed_success_mean: list
    seed_success_std: list
    success_mean: float | None
    success_mean_ci: tuple | None
    success_std: float | None
    return_mean: float | None
    return_mean_ci: tuple | None
    return_std: float | None
    return_std_ci: tuple | None
    seed_auc: list
    auc_iqm: tuple
    final_success: float
    success_auc: float = math.nan
    seed_auc_exact: list = dataclasses.field(default_factory=list, repr=False)
    auc_iqm_exact: Fraction = Fraction(0)
    final_collision: float = math.nan
    final_distance: float = math.nan
    curves: list = dataclasses.field(default_factory=list, repr=False)  # per seed (steps, success)

    def auc_until(self, budget: float) -> list[float]:
        """Per-seed success AUC over the evaluations at or before ``budget`` steps (so
        that cells with different budgets are compared over the same horizon)."""
        return [float(v[s <= budget].mean()) for s, v in self.curves]


def _final_mean(rows: Sequence[Mapping], metric: str) -> float:
    """Mean over seeds of ``metric`` at each seed's last evaluation (NaN when absent)."""
    from mjxreward.viz.plots import curves_by_seed

    last = [float(v[-1]) for _, v in curves_by_seed(rows, metric).values()]
    return float(np.mean(last)) if last else math.nan


def _mean_ci(xs):
    if not xs:
        return None, None
    v, lo, hi = stats.mean_interval(xs)
    return v, (lo, hi)


def cell_stats(cell: Mapping, rows: Sequence[Mapping], threshold: float = 0.9) -> CellStats:
    """Convergence (censored), after-convergence and aggregate statistics of one cell.

    Per seed: the convergence step (first evaluation with success rate >= threshold, else
    censored at the last evaluation), and the mean and std of success rate and return
    over the evaluations after the converging one (that one was picked for its success,
    so it is left out; a seed that converged at its last evaluation has no window).

    >>> rows = [{"seed": s, "env_steps": t, "success_rate": float(t >= 200 * (s + 1)),
    ...          "return": 1.0} for s in (0, 1) for t in (0, 100, 200, 300)]
    >>> c = cell_stats({"reward": "sa"}, rows)
    >>> c.convergence_steps, c.budgets, c.survival.median
    ([200.0, None], [300.0, 300.0], 200.0)
    """
    from mjxreward.viz.plots import curves_by_seed

    succ = curves_by_seed(rows, "success_rate")
    ret = curves_by_seed(rows, "return")
    if not succ:
        raise ValueError(f"cell {dict(cell)} has no evaluation rows with a success_rate")
    conv, budgets, s_mean, s_std, r_mean, r_std, final, auc, exact = ([] for _ in range(9))
    for seed, (steps, sv) in sorted(succ.items()):
        c = stats.convergence_step(steps, sv, threshold)
        conv.append(c)
        budgets.append(float(steps[-1]))
        final.append(float(sv[-1]))
        auc.append(float(sv.mean()))
        exact.append(sum(map(Fraction, sv.tolist()), Fraction(0)) / len(sv))
        after = steps > c if c is not None else np.zeros(len(steps), bool)
        if not after.any():
            continue
        s_mean.append(float(sv[after].mean()))
        s_std.append(float(sv[after].std()))
        if seed in ret:
            rs, rv = ret[seed]
            tail = rv[rs > c]
            if tail.size:
                r_mean.append(float(tail.mean()))
                r_std.append(float(tail.std()))
    done = [c for c in conv if c is not None]
    cm, cci = _mean_ci(done)
    sm, sci = _mean_ci(s_mean)
    rm, rci = _mean_ci(r_mean)
    rs_, rsci = _mean_ci(r_std)
    return CellStats(
        cell=dict(cell), seeds=len(conv), converged=len(done), convergence_steps=conv,
        budgets=budgets, survival=stats.kaplan_meier(*stats.censor(conv, budgets)),
        convergence_mean=cm, convergence_ci=cci, seed_success_mean=s_mean,
        seed_success_std=s_std, success_mean=sm, success_mean_ci=sci,
        success_std=float(np.mean(s_std)) if s_std else None, return_mean=rm,
        return_mean_ci=rci, return_std=rs_, return_std_ci=rsci, seed_auc=auc,
        curves=[succ[s] for s in sorted(succ)],
        auc_iqm=stats.iqm(auc), final_success=float(np.mean(final)),
        success_auc=float(np.mean(auc)), seed_auc_exact=exact,
        auc_iqm_exact=stats.exact_iqm(exact),
        final_collision=_final_mean(rows, "collision_rate"),
        final_distance=_final_mean(rows, "final_distance"),
    )


# ----------------------------------------------------------------- against the baseline


@dataclasses.dataclass
class Comparison:
    """One cell against the baseline-reward cell with the same other grid values.

    Attributes:
      speedup: ratio of median steps to convergence, interval or bound.
      logrank: log-rank test of equal convergence rates (exact permutation when small).
      poi: ``(p, low, high)``: P(a seed of this cell has the higher success AUC), both
        AUCs taken over the shorter of the two budgets.
      mean: ``(% change, low, high)`` of the after-convergence mean success, or ``None``.
      std: ``(% reduction, low, high)`` of the after-convergence success std, or ``None``.
    """

    this: CellStats
    base: CellStats
    speedup: stats.Speedup
    logrank: stats.PValue
    poi: tuple
    mean: tuple | None
    std: tuple | None

    @property
    def cell(self) -> dict:
        return self.this.cell

    @property
    def logrank_p(self) -> float:
        return self.logrank.p


def _mean_change(a: np.ndarray, b: np.ndarray) -> float:
    v = stats.percent_change(float(a.mean()), float(b.mean()))
    return math.nan if v is None else v


def _std_reduction(a: np.ndarray, b: np.ndarray) -> float:
    v = stats.std_reduction(float(a.mean()), float(b.mean()))
    return math.nan if v is None else v


def after_convergence_interval(this: CellStats, base: CellStats, metric: str,
                               level: float = stats.LEVEL) -> tuple | None:
    """``(figure, low, high)`` of the after-convergence ``metric`` ("mean": % change of
    the mean success; "std": % reduction of its std), resampling the converged seeds of
    both cells; ``None`` when a side has no seed with an after-convergence window."""
    if not (this.seed_success_mean and base.seed_success_mean):
        return None
    if metric == "mean":
        return stats.two_sample_interval(this.seed_success_mean, base.seed_success_mean,
                                         _mean_change, level)
    return stats.two_sample_interval(this.seed_success_std, base.seed_success_std,
                                     _std_reduction, level)


def compare(this: CellStats, base: CellStats) -> Comparison:
    """The statistics of ``this`` against ``base`` (see :class:`Comparison`)."""
    horizon = min(max(this.budgets), max(base.budgets))  # AUCs over the same steps
    return Comparison(
        this=this, base=base, speedup=stats.speedup(this.survival, base.survival),
        logrank=stats.logrank_test(this.survival, base.survival),
        poi=stats.probability_of_improvement(this.auc_until(horizon), base.auc_until(horizon)),
        mean=after_convergence_interval(this, base, "mean"),
        std=after_convergence_interval(this, base, "std"),
    )


BASE_AXES = ("scene", "reward", "algorithm")


def _other_keys(cell: Mapping, drop: str = "reward") -> tuple:
    return tuple((k, v) for k, v in cell.items() if k != drop)


def baseline_for(cell: Mapping, table: Sequence[CellStats],
                 baseline_reward: str = "sparse") -> CellStats | None:
    """The baseline-reward cell with the same other grid values as ``cell``.

    A grid key on which the baseline's cells take a single value need not match: a spec
    that runs a reward parameter (e.g. ``length_scale``) at several values, but the
    baseline (which ignores it) at one, compares every value with that one baseline.
    """
    base = [c for c in table if c.cell["reward"] == baseline_reward]
    single = {k for k in cell if k != "reward" and len({repr(b.cell.get(k)) for b in base}) == 1}
    for b in base:
        if all(b.cell.get(k) == v for k, v in cell.items() if k != "reward" and k not in single):
            if all(b.cell.get(k) == v for k, v in cell.items() if k != "reward"):
                return b  # exact match first
    for b in base:
        if all(b.cell.get(k) == v for k, v in cell.items() if k != "reward" and k not in single):
            return b
    return None


def comparisons(table: Sequence[CellStats], baseline_reward: str = "sparse") -> list[Comparison]:
    """Every non-baseline cell against its :func:`baseline_for` cell."""
    out = []
    for c in table:
        if c.cell["reward"] == baseline_reward:
            continue
        b = baseline_for(c.cell, table, baseline_reward)
        if b is not None:
            out.append(compare(c, b))
    return out


# ----------------------------------------------------------------- the n sweep


def sweep_key(c: CellStats):
    """Sort key of a sweep, best first: the highest IQM of per-seed success AUC (speed and
    reliability in one score), compared exactly, then the fewest median steps to
    convergence. Cells with equal keys are tied (:func:`sweep_ranks`)."""
    return (-c.auc_iqm_exact, c.survival.median)


def sweep_ranks(ranked: Sequence[CellStats]) -> list[int]:
    """Competition ranks of cells sorted by :func:`sweep_key`: tied cells share the best
    rank of their tie (1, 1, 3, ...)."""
    keys = [sweep_key(c) for c in ranked]
    return [1 + sum(k < key for k in keys) for key in keys]


def sweep_ranking(table: Sequence[CellStats], key: str = "sequence_length") -> dict[tuple, list[CellStats]]:
    """The cells of an n sweep grouped by every other grid key, each group best first
    (tied cells in grid order).

    Returns:
      ``{((grid key, value), ...): [CellStats, ...]}`` over the cells that vary ``key``.
    """
    groups: dict[tuple, list[CellStats]] = {}
    for c in table:
        if key in c.cell:
            groups.setdefault(_other_keys(c.cell, key), []).append(c)
    return {g: sorted(cs, key=sweep_key) for g, cs in groups.items()}
