"""The statistics of an experiment's cells and the verdict on each of the paper's claims.

Input: each cell's evaluation rows (``metrics.jsonl``: seed, env_steps, success_rate,
return, ...). Output: :class:`CellStats` per cell, :class:`Comparison` of each cell with
its baseline-reward cell, the n-sweep ranking, and a :class:`ClaimResult` per claim.
The rule behind every verdict is :data:`VERDICT_RULE` (also in docs/statistics.md); the
figures come from :mod:`mjxreward.experiments.stats` (lifelines, rliable).

Why success and not return for the "mean" and "std" claims: the paper compares returns of
*different* reward functions (sparse pays a bonus on arrival, the dense ones pay terms on
every step, on other scales), so a % change of raw returns measures the reward's units,
not the policy. The success rate after convergence is the same quantity in every cell; its
mean and std over the evaluations after convergence replace the paper's return figures.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping, Sequence

from fractions import Fraction

import numpy as np

from mjxreward.experiments import stats

#: The rule, stated in every report (and in docs/statistics.md).
VERDICT_RULE = (
    "Each claim is judged on an interval of ours at 95% (at 1 - 0.05/k each when the claim "
    "covers k cells, Bonferroni), or on a bound, read as the half-line it bounds: "
    "**reproduced in size** when the interval's lower end is at or above the paper's "
    "effect; **direction only** when it excludes no effect but not the paper's effect; "
    "**contradicted** when the whole interval lies below the paper's effect (the claimed "
    "size is excluded); **inconclusive** when it spans both the paper's effect and no "
    "effect, or no interval exists. A claim over several cells is contradicted if any cell "
    "contradicts it, reproduced in size if all reproduce it, direction only if each gives "
    "at least the direction. Convergence claims compare speed-ups (ratio of Kaplan-Meier "
    "median steps to convergence; no effect = 1x, the paper's +X% = (1 + X/100)x; a median "
    "beyond its budget gives a bound only when the exact binomial shows it at one-sided "
    "2.5%); mean and std claims the % change of the mean, and the % reduction of the std, "
    "of the success rate over the evaluations after the converging one (no effect = 0%); "
    "best-n claims test the paper's n against every other n (exact Mann-Whitney test of "
    "per-seed success AUC, Holm-adjusted): contradicted when some n beats it, reproduced "
    "in size when it beats every other n. Log-rank p-values are exact permutation tests "
    "(Monte Carlo above 200,000 labellings), Holm-adjusted over a claim's cells. A claim "
    "that a cell converges at all is judged within that cell's budget: reproduced in size "
    "when its median interval ends within it, contradicted (within that budget) when the "
    "exact binomial places the median beyond it."
)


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
      hazard_ratio: Cox ``(hr, low, high)``, ``None`` when a side never converged.
      poi: ``(p, low, high)``: P(a seed of this cell has the higher success AUC), both
        AUCs taken over the shorter of the two budgets.
      mean: ``(% change, low, high)`` of the after-convergence mean success, or ``None``.
      std: ``(% reduction, low, high)`` of the after-convergence success std, or ``None``.
    """

    this: CellStats
    base: CellStats
    speedup: stats.Speedup
    logrank: stats.PValue
    hazard_ratio: tuple | None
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
        hazard_ratio=stats.hazard_ratio(this.survival, base.survival),
        poi=stats.probability_of_improvement(this.auc_until(horizon), base.auc_until(horizon)),
        mean=after_convergence_interval(this, base, "mean"),
        std=after_convergence_interval(this, base, "std"),
    )


_BASE = ("scene", "reward", "algorithm")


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


# ----------------------------------------------------------------- claims


@dataclasses.dataclass
class ClaimResult:
    """The verdict on one claim: ``verdict`` in :data:`mjxreward.experiments.stats.VERDICTS`, the
    paper's figure, ours (one entry per matching cell, with its interval), and the cells."""

    claim: Any
    verdict: str
    paper: str
    ours: list[str]
    cells: list[dict]
    variant: dict = dataclasses.field(default_factory=dict)  # e.g. {"length_scale": "scene"}


def claim_matches(claim, cell: Mapping[str, Any]) -> bool:
    """Whether a cell has the reward, algorithm and scene a claim names (None: any)."""
    return all(getattr(claim, k) is None or cell.get(k) == getattr(claim, k)
               for k in ("reward", "algorithm", "scene"))


def fmt_steps(x: float) -> str:
    """``1.2 M``, ``307 k``, ``950``; ``∞`` for inf."""
    if not math.isfinite(x):
        return "∞"
    if x >= 1e6:
        return f"{x / 1e6:.3g} M"
    if x >= 1e3:
        return f"{x / 1e3:.3g} k"
    return f"{x:.0f}"


def fmt_ratio(x: float) -> str:
    """``3.2×``; ``∞`` for inf."""
    return "∞" if math.isinf(x) else f"{x:.3g}×"


def _where(c: CellStats, claim) -> str:
    """The cell's grid values that the claim does not name (e.g. ``scene=A``)."""
    named = {k for k in ("reward", "algorithm", "scene") if getattr(claim, k) is not None}
    return ", ".join(f"{k}={v}" for k, v in c.cell.items() if k not in named)


def _judge_convergence(claim, comp: Comparison, baseline: str, level: float,
                       p_adj: float) -> tuple[str, str]:
    target = 1 + claim.value / 100
    c, b = comp.this, comp.base
    s = stats.speedup(c.survival, b.survival, level)
    counts = (f"{c.converged}/{c.seeds} seeds by {fmt_steps(max(c.budgets))}; {baseline} "
              f"{b.converged}/{b.seeds} by {fmt_steps(max(b.budgets))}")
    extra = f"log-rank p = {comp.logrank}"
    if p_adj != comp.logrank.p:
        extra += f", Holm-adjusted {p_adj:.2g}"
    if comp.hazard_ratio is not None:
        hr, lo, hi = comp.hazard_ratio
        extra += f", hazard ratio {hr:.3g} [{lo:.3g}, {hi:.3g}]"
    v = stats.verdict(s.low, s.high, target, null=1.0, at_least=claim.at_least)
    at = f" at {100 * level:.4g}%" if level != stats.LEVEL else ""
    if s.kind == "interval":
        text = (f"{fmt_ratio(s.ratio)} [{fmt_ratio(s.low)}, {fmt_ratio(s.high)}]{at} "
                f"({100 * (s.ratio - 1):+.0f}%)")
    elif s.kind == "lower bound":
        if s.low <= 1.0:
            # E.g. the cell's median interval is unbounded above: the bound says nothing.
            why = s.note or "the cell's median interval is open above"
            text = f"≥ {fmt_ratio(s.low)}{at}, a bound that does not exclude no speed-up (1×): {why}"
        else:
            reach = "reaches" if s.low >= target else "is below"
            text = f"≥ {fmt_ratio(s.low)}{at}, a bound ({reach} the claimed {fmt_ratio(target)})"
    elif s.kind == "upper bound":
        text = (f"≤ {fmt_ratio(s.high)}{at}, a bound (the cell's median lies beyond its "
                f"budget{'; ' + s.note if s.note else ''})")
    else:
        text = "no median reached on either side: no interval or bound"
    return v, f"{text}; {counts}; {extra}"


def _judge_after_convergence(claim, comp: Comparison, baseline: str, level: float,
                             p_adj: float) -> tuple[str, str]:
    fig = after_convergence_interval(comp.this, comp.base, claim.metric, level)
    what = "mean success" if claim.metric == "mean" else "success std reduction"
    if fig is None:
        who = baseline if not comp.base.seed_success_mean else "this cell"
        return "inconclusive", (f"no interval: {who} has no converged seed with "
                                f"evaluations after the converging one")
    v, lo, hi = fig
    if any(map(math.isnan, (v, lo, hi))):
        return "inconclusive", f"{what}: undefined (the baseline's figure is 0)"
    at = f" at {100 * level:.4g}%" if level != stats.LEVEL else ""
    return (stats.verdict(lo, hi, claim.value, 0.0, claim.at_least),
            f"{what} {v:+.1f}% [{lo:+.1f}, {hi:+.1f}]{at} "
            f"({len(comp.this.seed_success_mean)} and {len(comp.base.seed_success_mean)} "
            f"seeds with a window)")


def _judge_best_n(claim, ranked: list[CellStats]) -> tuple[str, str]:
    """The paper's n against every other n: exact Mann-Whitney tests of per-seed success
    AUC, Holm-adjusted over the other n. Testing every n, not only the one that ranked
    first on the same data, avoids the winner's curse of a best-against-runner-up test."""
    want = int(claim.value)
    ns = [c.cell["sequence_length"] for c in ranked]
    if want not in ns:
        return "inconclusive", f"n = {want} was not run"
    if len(ns) < 2:
        return "inconclusive", "only one n was run"
    ranks = sweep_ranks(ranked)
    mine = ranked[ns.index(want)]
    others = [c for c in ranked if c is not mine]
    tests = [stats.mann_whitney_test(mine.seed_auc, o.seed_auc) for o in others]
    adj = stats.holm([t.p for t in tests])
    ahead = [stats.probability_of_improvement(mine.seed_auc, o.seed_auc)[0] for o in others]
    beats = [o for o, p, a in zip(others, adj, ahead) if p < 1 - stats.LEVEL and a > 0.5]
    beaten = [o for o, p, a in zip(others, adj, ahead) if p < 1 - stats.LEVEL and a < 0.5]
    if beaten:
        v = "contradicted"
    elif len(beats) == len(others):
        v = "reproduced in size"
    else:
        v = "inconclusive"
    best = [c for c, r in zip(ranked, ranks) if r == 1]
    tie = " (tied)" if len(best) > 1 else ""
    lead = (f"best n = {', '.join(str(c.cell['sequence_length']) for c in best)}{tie} (IQM "
            f"success AUC {float(best[0].auc_iqm_exact):.3g}); n = {want} ranks "
            f"{ranks[ns.index(want)]} of {len(ns)} ({float(mine.auc_iqm_exact):.3g})")
    i = int(np.argmin(adj))
    names = lambda cs: ", ".join(str(c.cell["sequence_length"]) for c in cs) or "none"  # noqa: E731
    return v, (f"{lead}; against each other n (exact Mann-Whitney, Holm over {len(others)}): "
               f"beats {names(beats)}, beaten by {names(beaten)}; smallest adjusted p = "
               f"{adj[i]:.2g} (n = {others[i].cell['sequence_length']}, raw {tests[i]})")


def _judge_converges(claim, c: CellStats, cells: int) -> tuple[str, str]:
    """"The cell converges": its median is reached within its budget (reproduced in size
    when the median interval's upper end lies within it too), or is shown beyond it by the
    exact binomial at one-sided ``(1 - LEVEL) / (2 k)`` (contradicted within that budget:
    a claim of convergence at some unstated budget cannot be excluded beyond it)."""
    alpha = (1 - stats.LEVEL) / (2 * cells)
    s, budget = c.survival, max(c.budgets)
    km = stats.kaplan_meier(s.durations, s.observed, 1 - alpha)
    head = f"{c.converged}/{c.seeds} seeds converged by {fmt_steps(budget)}"
    if math.isfinite(s.median):
        v = "reproduced in size" if km.median_ci[1] <= budget else "inconclusive"
        return v, f"{head}; median {fmt_steps(s.median)} [{fmt_steps(km.median_ci[0])}, {fmt_steps(km.median_ci[1])}]"
    p = s.beyond_budget_p()
    if p <= alpha:
        return "contradicted", (f"{head}: within that budget it does not converge (its "
                                f"median lies beyond it: exact binomial P = {p:.2g} ≤ {alpha:.3g})")
    return "inconclusive", f"{head}: too few seeds to place the median (P = {p:.2g} > {alpha:.3g})"


def judge_claims(claims: Sequence, table: Sequence[CellStats], comps: Sequence[Comparison],
                 baseline_reward: str = "sparse") -> list[ClaimResult]:
    """A :class:`ClaimResult` per claim, by :data:`VERDICT_RULE`."""
    out = []
    ranking = sweep_ranking(table)
    for cl in claims:
        verdicts, ours, cells = [], [], []
        if cl.metric == "converges":
            matching = [c for c in table if claim_matches(cl, c.cell)]
            paper = "converges (budget not stated)"
            for c in matching:
                v, text = _judge_converges(cl, c, len(matching))
                verdicts.append(v)
                ours.append(f"{_where(c, cl)}: {text}")
                cells.append(c.cell)
        elif cl.metric == "best_n":
            paper = f"n = {int(cl.value)}"
            for g, ranked in ranking.items():
                if claim_matches(cl, dict(g)):
                    v, text = _judge_best_n(cl, ranked)
                    verdicts.append(v)
                    ours.append(", ".join(f"{k}={x}" for k, x in g) + ": " + text)
                    cells.append(dict(g))
        else:
            paper = (f"{cl.value:+.1f}% ({fmt_ratio(1 + cl.value / 100)} the convergence rate)"
                     if cl.metric == "convergence" else
                     f"{'-' if cl.metric == 'std' else '+'}{abs(cl.value):.1f}% ({cl.metric})")
            judge = _judge_convergence if cl.metric == "convergence" else _judge_after_convergence
            # One verdict per value of the grid keys beyond scene/reward/algorithm (e.g. the
            # printed and the scene-scaled length_scale are two tests of the claim).
            variants: dict[tuple, list] = {}
            for comp in comps:
                if claim_matches(cl, comp.cell):
                    extra = tuple((k, v) for k, v in comp.cell.items() if k not in _BASE)
                    variants.setdefault(extra, []).append(comp)
            for extra, group in variants.items():
                # k cells test one claim: each interval at 1 - (1 - LEVEL) / k (Bonferroni),
                # the log-rank p-values Holm-adjusted over the k.
                level = 1 - (1 - stats.LEVEL) / len(group)
                adj = stats.holm([c.logrank.p for c in group])
                vs, texts = [], []
                for comp, p_adj in zip(group, adj):
                    v, text = judge(cl, comp, baseline_reward, level, p_adj)
                    vs.append(v)
                    texts.append(f"{_where(comp.this, cl)}: {text}")
                out.append(ClaimResult(cl, stats.combine(vs), paper, texts, [c.cell for c in group],
                                       dict(extra)))
            if not variants:
                out.append(ClaimResult(cl, "inconclusive", paper, ["no matching cell was run"], []))
            continue
        if not verdicts:
            out.append(ClaimResult(cl, "inconclusive", paper, ["no matching cell was run"], []))
            continue
        out.append(ClaimResult(cl, stats.combine(verdicts), paper, ours, cells))
    return out
