"""Experiments: declarative reproductions of the paper's tables, their statistics and report.

Modules: ``spec`` (the TOML specs of ``train/experiments/``: grid, scales, claims),
``experiment`` (:class:`Experiment`, one spec at one scale into one folder, the value the
report, populations, provenance and cell imports take; :class:`Part`, one invocation),
``run`` (training every cell, in worker processes, resumable; provenance), ``report``
(``curves.csv``, ``report.md`` and figures, rebuilt from ``curves.csv``), ``analysis``
(per-cell statistics, comparisons, the n sweep; the pure statistics are
:mod:`mjxreward.stats`, also reached as ``experiments.stats``), ``claims`` (the verdict on
each claim), ``status`` (where a running or stopped
experiment stands, and the time it has left), ``cells`` (cells imported from a published
table, and finished cells extended by new seeds) and ``sizing`` (the rule that sizes a
baseline's budget and seeds from published cells), ``heldout_scores`` (each seed of a
cell on the held-out layouts, for a scale with ``heldout_layouts``), and ``executors``
(where the cells train: this machine's workers; ``celltask``, a cell's task wherever it
runs). Their names are re-exported. A Ray cluster or SLURM (the optional ``cluster``
extra) is :mod:`mjxreward.cluster`, above this package, and so is the failure evidence
(the anatomy of seeds, DDPG's diagnosis, the exploration probe, the reward landscape),
:mod:`mjxreward.evidence`.
"""

from mjxreward import stats
from mjxreward.experiments import sizing
from mjxreward.experiments.cells import (import_published, merge_extensions, plan_extension, share_cells,
                                         plan_longer_budget)
from mjxreward.experiments.analysis import (CellStats, Comparison, baseline_for, cell_stats,
                                            compare, comparisons, sweep_ranking, sweep_ranks)
from mjxreward.experiments.executors import Executor, LocalExecutor, Task
from mjxreward.experiments.experiment import Experiment, Part
from mjxreward.experiments.heldout_scores import (heldout_summary, read_scores, score_cell,
                                                  score_seed)
from mjxreward.experiments.claims import (VERDICT_RULE, ClaimResult, claim_matches, fmt_ratio,
                                          fmt_steps, judge_claims)
from mjxreward.experiments.report import (CURVE_COLUMNS, read_curves, rebuild_report,
                                          write_report)
from mjxreward.experiments.run import (PUBLISHED, CellInterrupted, check_publishable,
                                       default_train_cell, publish, published_slice, rebuild,
                                       run_experiment, write_provenance)
from mjxreward.experiments.spec import (CLAIM_METRICS, DONE, SCALES, SPEC_DIR, CellRun, Claim,
                                        ExperimentSpec, available_algorithms, cell_config,
                                        cell_dir, cell_name, cells_dir, list_specs, load_spec,
                                        read_cell_run, read_rows)
from mjxreward.experiments.status import CellProgress, experiment_progress, format_progress

__all__ = [
    "CLAIM_METRICS", "CURVE_COLUMNS", "DONE", "PUBLISHED", "SCALES", "SPEC_DIR", "VERDICT_RULE",
    "CellInterrupted", "CellProgress", "CellRun", "CellStats", "Claim", "ClaimResult", "Comparison",
    "Executor", "Experiment", "ExperimentSpec", "Part", "LocalExecutor", "Task",
    "available_algorithms", "baseline_for", "cell_config", "cell_dir", "cell_name", "cells_dir",
    "cell_stats", "check_publishable", "claim_matches", "compare", "comparisons", "default_train_cell",
    "experiment_progress", "heldout_summary", "read_scores", "score_cell",
    "score_seed", "import_published", "share_cells", "merge_extensions", "plan_extension", "plan_longer_budget", "fmt_ratio", "fmt_steps", "format_progress", "judge_claims",
    "list_specs", "load_spec", "publish", "published_slice", "read_cell_run", "read_curves", "read_rows", "rebuild", "rebuild_report",
    "run_experiment", "sizing", "stats", "sweep_ranking", "sweep_ranks", "write_provenance", "write_report",
]
