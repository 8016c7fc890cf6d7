"""The report of an experiment: ``curves.csv`` (every evaluation of every cell), and
``report.md`` and the figures rebuilt from that file alone, so a published report can be
checked by rebuilding it.
"""

from __future__ import annotations

import csv
import math
import pathlib
from typing import Mapping, Sequence

import numpy as np

from mjxreward import stats
from mjxreward.experiments.analysis import (CellStats, cell_stats, comparisons, sweep_ranking,
                                            sweep_ranks)
from mjxreward.experiments.claims import VERDICT_RULE, fmt_ratio, fmt_steps, judge_claims
from mjxreward.experiments.heldout_scores import heldout_section
from mjxreward.experiments.experiment import Experiment
from mjxreward.experiments.spec import available_algorithms, cell_name, read_rows


def _fmt(v, digits=3):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if isinstance(v, tuple):
        return f"[{_fmt(v[0], digits)}, {_fmt(v[1], digits)}]"
    if abs(v) >= 1000:
        return f"{v:,.0f}"
    return f"{v:.{digits}g}"


CURVE_COLUMNS = ("seed", "env_steps", "success_rate", "return", "collision_rate",
                 "final_distance")


def write_report(exp: Experiment, cells: Sequence[Mapping] | None = None) -> pathlib.Path:
    """Collects the cells' ``metrics.jsonl`` into ``curves.csv``, then writes the report
    from that file alone (so :func:`rebuild_report` gives the same report)."""
    out = exp.out
    cells = exp.spec.cells() if cells is None else cells
    with open(out / "curves.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(cells[0]) + ["budget", *CURVE_COLUMNS])
        for cell in cells:
            run_dir = exp.cell_dir(cell)
            rows = read_rows(run_dir)
            budget = _cell_budget(run_dir)
            if budget is None and rows:
                budget = max(float(r["env_steps"]) for r in rows)
            for r in rows:
                w.writerow(list(cell.values()) + [_csv(budget)] + [_csv(r.get(k)) for k in CURVE_COLUMNS])
    return rebuild_report(exp, cells)


def _csv(v):
    return "" if v is None else repr(v) if isinstance(v, float) else v


def read_curves(path: pathlib.Path, cells: Sequence[Mapping]):
    """``curves.csv`` back into ``({cell name: rows}, {cell name: budget})``."""
    rows: dict[str, list] = {cell_name(c): [] for c in cells}
    budgets: dict[str, float | None] = {}
    by_values = {tuple(str(v) for v in c.values()): cell_name(c) for c in cells}
    with open(path, newline="") as f:
        r = csv.reader(f)
        header = next(r)
        nkeys = len(header) - 1 - len(CURVE_COLUMNS)
        for line in r:
            name = by_values.get(tuple(line[:nkeys]))
            if name is None:
                continue
            budgets[name] = float(line[nkeys]) if line[nkeys] else None
            row = {}
            for k, v in zip(CURVE_COLUMNS, line[nkeys + 1:]):
                if v != "":
                    row[k] = int(v) if k == "seed" else float(v)
            rows[name].append(row)
    return rows, budgets


def rebuild_report(exp: Experiment, cells: Sequence[Mapping] | None = None,
                   figures: bool = True) -> pathlib.Path:
    """Writes ``report.md`` and the figures from ``exp.out / "curves.csv"`` alone; with
    ``figures=False`` only ``report.md`` (naming the figures a full rebuild draws)."""
    from mjxreward.viz import plots

    spec, scale, out = exp.spec, exp.scale, exp.out
    cells = spec.cells() if cells is None else cells
    all_rows, budgets = read_curves(out / "curves.csv", cells)
    table = [cell_stats(c, all_rows[cell_name(c)], spec.threshold) for c in cells
             if all_rows[cell_name(c)]]
    figure_paths = _figures(spec, cells, all_rows, table, out, plots, draw=figures)
    comps = comparisons(table, spec.baseline_reward)
    lines = [f"# {spec.title}", "",
             f"Experiment `{spec.name}`, scale `{scale}`, {len(cells)} cells. A seed converges "
             f"at the first evaluation whose success rate reaches {spec.threshold}; a seed "
             f"that never does is censored at its budget. Steps to convergence are "
             f"Kaplan-Meier medians (the exact product limit: the first step where the share "
             f"not yet converged is at most 1/2) with exact 95% intervals (order statistics "
             f"at binomial ranks, distribution-free; ∞: open above). Seeds converged: the "
             f"count with its exact (Clopper-Pearson) 95% interval. IQM: the interquartile "
             f"mean over seeds of each seed's mean success over all evaluations (the success "
             f"AUC), with rliable's stratified bootstrap 95% interval. Success after "
             f"convergence: mean (std) over the evaluations after the converging one, "
             f"averaged over the converged seeds that have such evaluations. Final figures: "
             f"the last evaluation's, averaged over all seeds.",
             "", "## How the claims are judged", "", VERDICT_RULE,
             "", "## Cells", ""]
    keys = list(cells[0])
    lines.append("| " + " | ".join(keys) + " | budget (steps/seed) | seeds converged | median steps "
                 "to convergence | IQM success AUC | success after conv. (std) | return after "
                 "conv. | final success | final collision | final distance (m) |")
    lines.append("|" + "---|" * (len(keys) + 9))
    by_name = {cell_name(c.cell): c for c in table}
    for cell in cells:
        c = by_name.get(cell_name(cell))
        head = ("| " + " | ".join(str(v) for v in cell.values()) + " | "
                + _fmt(budgets.get(cell_name(cell))) + " | ")
        if c is None:
            why = "not run"
            if cell["algorithm"] not in _safe_algorithms():
                why = f"not run: no {cell['algorithm']!r} in this version"
            lines.append(head + f"{why} | – | – | – | – | – | – | – |")
            continue
        km = c.survival
        med = (f"{fmt_steps(km.median)} [{fmt_steps(km.median_ci[0])}, {fmt_steps(km.median_ci[1])}]"
               if c.converged else "not converged")
        lines.append(head + f"{stats.fmt_fraction(c.converged, c.seeds)} | {med} | {_fmt(c.auc_iqm[0])} "
                     f"{_fmt(tuple(c.auc_iqm[1:]))} | {_fmt(c.success_mean)} "
                     f"({_fmt(c.success_std)}) | {_fmt(c.return_mean)} {_fmt(c.return_mean_ci)} | "
                     f"{_fmt(c.final_success)} | {_fmt(c.final_collision)} | "
                     f"{_fmt(c.final_distance)} |")
    lines += ["", f"## Against `{spec.baseline_reward}`", ""]
    if comps:
        lines += ["Speed-up: the baseline's median steps to convergence over the cell's, with "
                  "a 95% interval, or a bound (≥: the baseline's median lies beyond its budget, "
                  "shown by the exact binomial at one-sided 1.25%; ≥ 0×: not shown). Each end "
                  "of the interval may be missed with probability 2.5%, split between the two "
                  "medians' exact ends (docs/statistics.md). Log-rank p: a permutation test, "
                  "exact (every labelling of the seeds) or Monte Carlo (100,000 labellings; "
                  "< 2e-05: none as extreme). P(improvement): the probability that a seed of "
                  "the cell has a higher success AUC than a seed of the baseline (rliable's "
                  "estimate, Newcombe's 95% score interval; –: every seed of both cells has "
                  "the same AUC, so there is nothing to order).", "",
                  "| cell | speed-up | log-rank p | P(improvement) |", "|---|---|---|---|"]
        for c in comps:
            lines.append(f"| {cell_name(c.cell)} | {_speedup_text(c.speedup)} | "
                         f"{c.logrank} | {_poi_text(c)} |")
    else:
        lines.append("No cell has a baseline to compare with.")
    if "sequence_length" in spec.grid:
        lines += _sweep_section(table)
    if len(spec.grid.get("length_scale", ())) > 1:
        lines += _length_scale_section(table, spec.grid["length_scale"])
    lines += ["", "## The paper's claims", ""]
    results = judge_claims(spec.claims, table, comps, spec.baseline_reward)
    if results:
        lines += ["| claim | paper | ours | verdict |", "|---|---|---|---|"]
        for r in results:
            ours = "<br>".join(r.ours).replace("|", "\\|")
            variant = "".join(f" ({k} = {v})" for k, v in r.variant.items())
            lines.append(f"| {r.claim.text}{variant} | {r.paper} | {ours} | **{r.verdict}** |")
    else:
        lines.append("This table states no figure to compare.")
    lines += heldout_section(out, [cell_name(c) for c in cells], spec.threshold)
    lines += _retried_section(out)
    lines += ["", "## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figure_paths]
    lines += ["", "Raw per-seed curves: `curves.csv` (and each cell's `metrics.jsonl`)."]
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report


def _retried_section(out: pathlib.Path) -> list[str]:
    """The cells a cluster started more than once (``provenance.json``'s attempts), so a
    reader knows which curves were trained across a lost task; nothing when none was."""
    import json

    try:
        cells = json.loads((out / "provenance.json").read_text()).get("cells", {})
    except (OSError, ValueError):
        return []
    lines = []
    for name, info in sorted(cells.items()):
        attempts = info.get("attempts") or []
        lost = [a for a in attempts if a.get("event") == "lost"]
        if len(attempts) > 1 and lost:
            nodes = ", ".join(f"{a.get('node')} ({a.get('event')})" for a in attempts)
            lines.append(f"| {name} | {len(attempts)} | {len(lost)} | {nodes} |")
    if not lines:
        return []
    return ["", "## Retried cells", "",
            "Cells whose cluster task died (node or process lost) and was started again; each "
            "retry resumed from the cell's last checkpoint, so its curve is one training run.",
            "", "| cell | attempts | lost | nodes (outcome) |", "|---|---|---|---|", *lines]


def _speedup_text(s) -> str:
    r = fmt_ratio
    if s.kind == "interval":
        return f"{r(s.ratio)} [{r(s.low)}, {r(s.high)}]"
    if s.kind == "lower bound":
        return f"≥ {r(s.low)}"
    if s.kind == "upper bound":
        return f"≤ {r(s.high)}"
    return "– (no median on either side)"


def _poi_text(c) -> str:
    """P(improvement) with its interval; "–" when every AUC of both cells is the same
    value (all ties: the 0.5 would be ties counted half, not an estimate)."""
    horizon = min(max(c.this.budgets), max(c.base.budgets))
    if np.unique(np.r_[c.this.auc_until(horizon), c.base.auc_until(horizon)]).size == 1:
        return "–"
    return f"{c.poi[0]:.2f} [{c.poi[1]:.2f}, {c.poi[2]:.2f}]"


def _length_scale_section(table: Sequence[CellStats], values: Sequence) -> list[str]:
    """Each reward that uses eqs. 1-2 side by side at every length scale of the grid."""
    groups: dict[tuple, dict] = {}
    for c in table:
        if "length_scale" in c.cell:
            key = tuple((k, v) for k, v in c.cell.items() if k != "length_scale")
            groups.setdefault(key, {})[c.cell["length_scale"]] = c
    head = " | ".join(f"l = {v}: converged, IQM success AUC, final distance (m)" for v in values)
    lines = ["", "## As printed against scene-scaled", "",
             "Eqs. 1-2 evaluated on distances divided by the length scale l: 1 m is the "
             "printed equations, `scene` the scene's start-target distance (docs/rewards.md).", "",
             f"| cell | {head} |", "|---|" + "---|" * len(values)]
    for key, by_l in groups.items():
        if len(by_l) < 2:
            continue
        parts = []
        for v in values:
            c = by_l.get(v)
            parts.append("–" if c is None else f"{c.converged}/{c.seeds}, {_fmt(c.auc_iqm[0])}, "
                                                 f"{_fmt(c.final_distance)}")
        lines.append("| " + ", ".join(f"{k}={v}" for k, v in key) + " | " + " | ".join(parts) + " |")
    return lines


def _sweep_section(table: Sequence[CellStats]) -> list[str]:
    lines = ["", "## Sequence length n", "",
             "Each group best first: the highest IQM of per-seed success AUC (mean success over "
             "all evaluations, compared exactly), then the fewest median steps to convergence; "
             "cells equal on both share a rank.", "",
             "| group | rank | n | seeds converged | median steps to convergence | IQM success AUC |",
             "|---|---|---|---|---|---|"]
    for g, ranked in sweep_ranking(table).items():
        name = ", ".join(f"{k}={v}" for k, v in g)
        for i, c in zip(sweep_ranks(ranked), ranked):
            conv = "not converged" if c.converged == 0 else fmt_steps(c.survival.median)
            lines.append(f"| {name} | {i} | {c.cell['sequence_length']} | {c.converged}/{c.seeds} "
                         f"| {conv} | {_fmt(c.auc_iqm[0])} {_fmt(tuple(c.auc_iqm[1:]))} |")
    return lines


def _cell_budget(run_dir: pathlib.Path) -> float | None:
    """Environment steps per seed the cell was configured for (its ``config.json``)."""
    from mjxreward.runner.rundir import read_run

    budget = read_run(run_dir).budget
    return None if budget is None else float(budget)


def _safe_algorithms() -> set[str]:
    try:
        return available_algorithms()
    except ImportError:  # reports can be rebuilt without the training stack
        return set()


def _figures(spec, cells, all_rows, table, out, plots, draw: bool = True) -> list[pathlib.Path]:
    """One learning-curve figure per group of cells differing only in the reward, and
    the sequence-length sweep (the paper's Fig. 12) when the grid varies it. Returns the
    figures' paths; with ``draw=False`` the same paths, nothing drawn or written."""
    paths = []
    groups: dict = {}
    for cell in cells:
        key = tuple((k, v) for k, v in cell.items() if k not in ("reward", "sequence_length"))
        groups.setdefault(key, []).append(cell)
    for key, members in groups.items():
        bands = []  # (panel, colour index, label, grid, low, mean, high)
        for i, cell in enumerate(members):
            rows = all_rows[cell_name(cell)]
            label = cell["reward"] + (f" n={cell['sequence_length']}" if "sequence_length" in cell else "")
            for panel, metric in enumerate(("success_rate", "return")):
                curves = plots.curves_by_seed(rows, metric)
                if not curves:
                    continue
                grid, mean, std = plots.mean_band(curves)
                lo, hi = mean - std, mean + std
                if metric == "success_rate":  # a rate's band stays in [0, 1]
                    lo, hi = np.clip(lo, 0, 1), np.clip(hi, 0, 1)
                bands.append((panel, i, label, grid, lo, mean, hi))
        if not bands:
            continue
        path = out / f"curves_{'_'.join(str(v) for _, v in key)}.png"
        paths.append(path)
        if draw:
            _curves_figure(path, key, bands, plots)
    km = _km_figure(spec, groups, table, out, plots, draw)
    if km is not None:
        paths.append(km)
    if "sequence_length" in spec.grid:
        path = out / "n_sweep.png"
        paths.append(path)
        if draw:
            _sweep_figure(path, table)
    return paths


def _curves_figure(path: pathlib.Path, key, bands, plots) -> None:
    """The learning curves of one group of cells: success rate and return, mean +- std."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for panel, i, label, grid, lo, mean, hi in bands:
        axes[panel].plot(grid, mean, color=f"C{i % 10}", label=label)
        axes[panel].fill_between(grid, lo, hi, color=f"C{i % 10}", alpha=0.2)
    for ax, metric in zip(axes, ("success rate", "return")):
        plots.steps_in_millions(ax)
        ax.set_ylabel(metric)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(", ".join(f"{k}={v}" for k, v in key))
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _sweep_figure(path: pathlib.Path, table) -> None:
    """The sequence-length sweep: median steps to convergence and IQM success AUC per n."""
    import matplotlib.pyplot as plt

    fig, (ax_c, ax_s) = plt.subplots(1, 2, figsize=(11, 3.8))
    for j, (g, ranked) in enumerate(sweep_ranking(table).items()):
        by_n = sorted(ranked, key=lambda c: c.cell["sequence_length"])
        ns = [c.cell["sequence_length"] for c in by_n]
        label = ", ".join(f"{k}={v}" for k, v in g)
        conv = [c.survival.median if c.converged else np.nan for c in by_n]
        ax_c.plot(ns, conv, "o-", color=f"C{j % 10}", label=label)
        for n, c, y in zip(ns, by_n, conv):
            if c.converged:
                ax_c.annotate(f"{c.converged}/{c.seeds}", (n, y), fontsize=6,
                              textcoords="offset points", xytext=(0, 4), ha="center")
        iq = np.array([c.auc_iqm for c in by_n])
        ax_s.errorbar(ns, iq[:, 0], yerr=[iq[:, 0] - iq[:, 1], iq[:, 2] - iq[:, 0]], fmt="o-",
                      color=f"C{j % 10}", label=label, capsize=2)
    ax_c.set_ylabel("median steps to convergence (gap: beyond budget)")
    ax_s.set_ylabel("IQM success AUC (95% CI)")
    ax_s.set_ylim(-0.05, 1.05)
    for ax in (ax_c, ax_s):
        ax.set_xlabel("sequence length n")
        ax.grid(alpha=0.3)
    ax_s.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _km_figure(spec, groups, table, out, plots, draw: bool = True) -> pathlib.Path | None:
    """Kaplan-Meier curves of "not yet converged", one panel per group of cells that differ
    only in the reward (or n), all rewards in each panel; its path (None: no cell has
    rows), drawn when ``draw``."""
    by_name = {cell_name(c.cell): c for c in table}
    panels = [(key, [by_name[cell_name(m)] for m in members if cell_name(m) in by_name])
              for key, members in groups.items()]
    panels = [(k, cs) for k, cs in panels if cs]
    if not panels:
        return None
    path = out / "km.png"
    if not draw:
        return path
    import matplotlib.pyplot as plt

    cols = min(len(panels), 3)
    rows_ = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows_, cols, figsize=(4.6 * cols, 3.4 * rows_), squeeze=False)
    for ax, (key, cs) in zip(axes.flat, panels):
        for i, c in enumerate(cs):
            label = c.cell["reward"] + (f" n={c.cell['sequence_length']}" if "sequence_length" in c.cell else "")
            plots.km_curve(ax, c.survival, label=f"{label} ({c.converged}/{c.seeds})", color=f"C{i % 10}")
        ax.set_title(", ".join(f"{k}={v}" for k, v in key), fontsize=9)
        plots.steps_in_millions(ax)
        ax.set_ylabel("fraction not yet converged")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
