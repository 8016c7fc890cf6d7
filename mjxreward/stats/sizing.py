"""The sizing rule: the baseline budget and seed count at which a convergence claim's
bound can reach the claimed speed-up, computed from published cells before the runs that
decide (docs/statistics.md, "Sizing a baseline").

When the baseline never converges, the speed-up is only bounded below, by
``baseline budget / c_hi`` (:func:`mjxreward.stats.speedup`), where ``c_hi`` is
the claimed cell's exact upper end on its median at the share of the claim's error that
the baseline's binomial leaves it (the baseline is planned with ``converged`` of its
seeds converging, and spends what that attains of its half). The bound
reaches a claimed speed-up T once the budget is at least ``T * c_hi``; the rule asks for a
margin on top, and for enough baseline seeds that "its median lies beyond the budget"
holds by the exact binomial. Nothing here looks at a verdict: the inputs are the claimed
cell's interval, the claim's figure and its number of cells.

Where the claimed cell's interval is open above (too few of its seeds converged), the
rule first sizes the cell itself (:func:`cell_seeds`): the fewest seeds at which a cell
like the published one closes its interval in at least :data:`POWER` of resampled
replicates, and the budget then comes from the replicates' median ``c_hi``.

Pure, as the rest of :mod:`mjxreward.stats`: the inputs are fits and numbers.
``python -m mjxreward.experiments.sizing table5 results/table5`` applies the rule to the
convergence claims of a published table.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mjxreward.stats.aggregates import LEVEL
from mjxreward.stats.curves import Survival, kaplan_meier
from mjxreward.stats.exact import half_binomial_cdf

#: Head-room over the bare ``T * c_hi`` (a fresh set of seeds moves ``c_hi``).
MARGIN = 1.25
#: The share of resampled replicates in which the cell's interval must close.
POWER = 0.8
#: Replicates per seed count, the most seeds the rule will ask of a cell, and the step
#: between the seed counts it tries (the cell's own, then multiples of STEP).
RESAMPLES, MAX_SEEDS, STEP = 200, 32, 4


@dataclasses.dataclass(frozen=True)
class Sizing:
    """The rule's answer for one claimed cell: ``budget`` (env steps per seed, or ``None``
    when the cell's median interval is open above: no budget decides it, more seeds of the
    cell are needed first) and ``seeds`` of the baseline, with the inputs."""

    c_hi: float
    level: float
    budget: int | None
    seeds: int
    cell_seeds: int | None = None


def baseline_seeds(alpha: float, converged: int = 0) -> int:
    """The fewest baseline seeds N for which ``converged`` of N converging still shows
    its median beyond the budget: ``P(X <= converged | N, 1/2) <= alpha``.

    >>> baseline_seeds(0.025), baseline_seeds(0.0125), baseline_seeds(0.0125, converged=1)
    (6, 7, 10)
    """
    n = converged + 1
    while half_binomial_cdf(converged, n) > alpha:
        n += 1
    return n


def cell_seeds(cell: Survival, level: float, power: float = POWER,
               resamples: int = RESAMPLES, max_seeds: int = MAX_SEEDS,
               seed: int = 0) -> tuple[int | None, float]:
    """The fewest seeds ``n`` (the cell's own count, then multiples of :data:`STEP` up to
    ``max_seeds``) at which the
    median interval at ``level`` is finite above in at least ``power`` of ``resamples``
    replicates of ``n`` seeds drawn with replacement from the cell's (duration, converged)
    pairs, and the replicates' median ``c_hi`` there; ``(None, inf)`` when none does.

    >>> fast = kaplan_meier([100.0, 200.0, 300.0, 400.0], [True] * 4)
    >>> cell_seeds(fast, 0.95, resamples=50)   # 4 seeds: X_(4) is missed 1/16 > 2.5%
    (8, 400.0)
    >>> cell_seeds(kaplan_meier([9.0] * 4, [False] * 4), 0.95, resamples=10)
    (None, inf)
    """
    rng = np.random.default_rng(seed)
    for n in [cell.n] + list(range(STEP * (cell.n // STEP + 1), max_seeds + 1, STEP)):
        highs = []
        for _ in range(resamples):
            i = rng.integers(0, cell.n, n)
            highs.append(kaplan_meier(cell.durations[i], cell.observed[i], level).median_ci[1])
        if np.mean(np.isfinite(highs)) >= power:
            return n, float(np.median(highs))
    return None, math.inf


def size_baseline(cell: Survival, claimed: float, cells: int = 1, margin: float = MARGIN,
                  grid: int = 1, converged: int = 1, resample: bool = True) -> Sizing:
    """The baseline budget and seeds for a claimed speed-up ``claimed`` (e.g. 3.0).

    Args:
      cell: the claimed cell's published fit.
      claimed: the claimed speed-up (the paper's +X% is 1 + X/100).
      cells: how many cells the claim covers (Bonferroni: level 1 - 0.05 / cells).
      margin: head-room factor over ``claimed * c_hi``.
      grid: round the budget up to a multiple of this many steps (the evaluation
        interval, so the budget ends on an evaluation).
      converged: baseline seeds allowed to converge while the bound still holds.
      resample: when the cell's interval is open above, size the cell by
        :func:`cell_seeds` and take ``c_hi`` from its replicates.

    >>> fast = kaplan_meier([100.0] * 8, [True] * 8)
    >>> size_baseline(fast, 3.0, grid=64)   # 1.25 * 3 * 100 = 375 -> 384
    Sizing(c_hi=100.0, level=0.95, budget=384, seeds=10, cell_seeds=8)
    """
    level = 1 - (1 - LEVEL) / cells
    end = (1 - level) / 2  # the speed-up's lower end may be missed this often
    seeds = baseline_seeds(end / 2, converged)
    tail = end - half_binomial_cdf(converged, seeds)  # what the baseline leaves
    c_hi, n = cell.upper_end(tail)[0], cell.n
    if not math.isfinite(c_hi) and resample:
        n, c_hi = cell_seeds(cell, 1 - 2 * tail)
    budget = None
    if math.isfinite(c_hi):
        budget = int(math.ceil(margin * claimed * c_hi / grid - 1e-9) * grid)
    return Sizing(c_hi=c_hi, level=level, budget=budget, seeds=seeds, cell_seeds=n)


__all__ = ["MARGIN", "MAX_SEEDS", "POWER", "RESAMPLES", "STEP", "Sizing", "baseline_seeds",
           "cell_seeds", "size_baseline"]
