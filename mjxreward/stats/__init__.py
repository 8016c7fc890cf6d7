"""The pure statistics of the reports: host-side NumPy, lifelines and rliable; no JAX, and
nothing else of this package (``tests/test_stats.py`` checks the imports).

Modules: ``curves`` (convergence as a censored time to event: Kaplan–Meier curves and
their exact medians, speed-ups, the verdict rule and its combination over cells),
``exact`` (the exact binomial tail and Clopper–Pearson intervals), ``aggregates``
(rliable's aggregates, the exact IQM, Newcombe's interval, % changes), ``permutation``
(exact log-rank and Mann–Whitney tests, Holm) and ``sizing`` (the rule that sizes a
baseline's budget and seeds, and a claimed cell's seeds). Every public name of the five is
a name of this package too (``stats.kaplan_meier``, ``stats.iqm``, ``stats.logrank_test``, ...).

>>> from mjxreward import stats
>>> lo, hi = stats.clopper_pearson(7, 10)
>>> round(lo, 3), round(hi, 3)
(0.348, 0.933)
"""

from mjxreward.stats import aggregates, curves, exact, permutation, sizing
from mjxreward.stats.aggregates import (LEVEL, REPS, exact_iqm, iqm, iqm_point, mean_interval,
                                        percent_change, probability_of_improvement,
                                        std_reduction, two_sample_interval)
from mjxreward.stats.curves import (DECISIVE, NOT_WITHIN, VERDICTS, Speedup, Survival,
                                    after_convergence, censor, combine,
                                    convergence_step, kaplan_meier, product_limit, speedup,
                                    verdict)
from mjxreward.stats.exact import clopper_pearson, fmt_fraction, half_binomial_cdf, upper_rank
from mjxreward.stats.permutation import (EXACT_LIMIT, PERMUTATIONS, REL_TIE, PValue, holm,
                                         logrank_p, logrank_test, mann_whitney_test)
from mjxreward.stats.sizing import Sizing, baseline_seeds, cell_seeds, size_baseline

__all__ = [
    "DECISIVE", "EXACT_LIMIT", "LEVEL", "NOT_WITHIN", "PERMUTATIONS", "PValue", "REL_TIE", "REPS",
    "Sizing", "Speedup", "Survival", "VERDICTS", "after_convergence", "aggregates", "baseline_seeds",
    "cell_seeds", "censor", "clopper_pearson", "combine", "convergence_step", "curves", "exact", "exact_iqm",
    "fmt_fraction", "half_binomial_cdf", "holm", "iqm", "iqm_point", "kaplan_meier", "logrank_p",
    "logrank_test", "mann_whitney_test", "mean_interval", "percent_change", "permutation",
    "probability_of_improvement", "product_limit", "size_baseline", "sizing", "speedup",
    "std_reduction",
    "two_sample_interval", "upper_rank", "verdict",
]
