"""The verdict on each of the paper's claims, from the cells' statistics
(:mod:`mjxreward.experiments.analysis`) by the rule :data:`VERDICT_RULE` (also in
docs/statistics.md).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping, Sequence

import numpy as np

from mjxreward import stats
from mjxreward.experiments.analysis import (BASE_AXES, CellStats, Comparison,
                                            after_convergence_interval, sweep_ranking,
                                            sweep_ranks)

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
    "when its median interval ends within it, not reproduced within its budget (not a "
    "decisive verdict: the paper states no budget) when the exact binomial places the "
    "median beyond it."
)


@dataclasses.dataclass
class ClaimResult:
    """The verdict on one claim: ``verdict`` in :data:`mjxreward.stats.VERDICTS`, the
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


def _judge_convergence(claim, comp: Comparison, baseline: str, level: float) -> tuple[str, str]:
    target = 1 + claim.value / 100
    c, b = comp.this, comp.base
    # At the report's own level the comparison already holds these figures.
    s = comp.speedup if level == stats.LEVEL else stats.speedup(c.survival, b.survival, level)
    counts = (f"{c.converged}/{c.seeds} seeds by {fmt_steps(max(c.budgets))}; {baseline} "
              f"{b.converged}/{b.seeds} by {fmt_steps(max(b.budgets))}")
    extra = f"log-rank p = {comp.logrank}"
    v = stats.verdict(s.low, s.high, target, null=1.0)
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


def _judge_after_convergence(claim, comp: Comparison, baseline: str, level: float) -> tuple[str, str]:
    fig = (getattr(comp, claim.metric) if level == stats.LEVEL else
           after_convergence_interval(comp.this, comp.base, claim.metric, level))
    what = "mean success" if claim.metric == "mean" else "success std reduction"
    if fig is None:
        who = baseline if not comp.base.seed_success_mean else "this cell"
        return "inconclusive", (f"no interval: {who} has no converged seed with "
                                f"evaluations after the converging one")
    v, lo, hi = fig
    if any(map(math.isnan, (v, lo, hi))):
        return "inconclusive", f"{what}: undefined (the baseline's figure is 0)"
    at = f" at {100 * level:.4g}%" if level != stats.LEVEL else ""
    return (stats.verdict(lo, hi, claim.value, 0.0),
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
    exact binomial at one-sided ``(1 - LEVEL) / (2 k)``: then "not reproduced within its
    budget", which is not a decisive verdict (the paper states no budget, so a claim of
    convergence at some budget cannot be excluded)."""
    alpha = (1 - stats.LEVEL) / (2 * cells)
    s, budget = c.survival, max(c.budgets)
    km = s.at_level(1 - alpha)
    head = f"{stats.fmt_fraction(c.converged, c.seeds)} seeds converged by {fmt_steps(budget)}"
    if math.isfinite(s.median):
        v = "reproduced in size" if km.median_ci[1] <= budget else "inconclusive"
        return v, f"{head}; median {fmt_steps(s.median)} [{fmt_steps(km.median_ci[0])}, {fmt_steps(km.median_ci[1])}]"
    p = s.beyond_budget_p()
    if p <= alpha:
        return stats.NOT_WITHIN, (f"{head}: not reproduced within {fmt_steps(budget)} steps "
                                  f"(its median lies beyond them: exact binomial P = {p:.2g} "
                                  f"≤ {alpha:.3g})")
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
                ours.append(f"{_where(c, cl)}: {text}" + (f" → {v}" if len(matching) > 1 else ""))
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
                    extra = tuple((k, v) for k, v in comp.cell.items() if k not in BASE_AXES)
                    variants.setdefault(extra, []).append(comp)
            for extra, group in variants.items():
                # k cells test one claim: each interval at 1 - (1 - LEVEL) / k (Bonferroni).
                # The log-rank p is printed as evidence; no verdict reads it.
                level = 1 - (1 - stats.LEVEL) / len(group)
                vs, texts = [], []
                for comp in group:
                    v, text = judge(cl, comp, baseline_reward, level)
                    vs.append(v)
                    texts.append(f"{_where(comp.this, cl)}: {text}"
                                 + (f" → {v}" if len(group) > 1 else ""))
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
