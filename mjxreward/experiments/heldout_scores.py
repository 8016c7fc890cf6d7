"""Held-out scores of an experiment's cells: every seed's policy, one deterministic
episode on each layout of the held-out set that judges it (the workspace set for a
workspace-level run; :func:`mjxreward.envs.heldout.heldout_for`).

A scale that sets ``heldout_layouts = N`` (``train/experiments/dependable_workspace.toml``)
has :func:`~mjxreward.experiments.run.run_experiment` score each finished cell on the first
``N`` held-out layouts: ``OUT/heldout/<cell>/seed{i}.json`` (the figures of ``mjxreward eval
RUN --layouts heldout --seed-index i``, with the env steps the policy was trained for) and
``failures_seed{i}.png``. A seed whose JSON matches the cell's budget and ``N`` is not scored
again, so a stopped experiment resumes its scoring too. The report
(:func:`~mjxreward.experiments.report.rebuild_report`) reads these files back.

A scale that also sets ``heldout_sets = ["heldout", "fresh"]`` scores each seed on the fresh
set too (:data:`mjxreward.envs.heldout.FRESH_SEED`, never used for a choice), into
``OUT/heldout_fresh/<cell>/``; the report then shows the two sets side by side. A tuning
spec may not name the fresh set (:mod:`mjxreward.experiments.spec`), and :func:`score_seed`
refuses it for a cell of a tuning experiment.
"""

from __future__ import annotations

import json
import os
import pathlib
import statistics
from typing import Callable, Mapping, Sequence

import numpy as np

from mjxreward.experiments.spec import CELLS, cell_dir, read_rows
from mjxreward.stats import fmt_fraction

#: Where the scores live, under an experiment's directory (and a published copy of it).
HELDOUT_DIR = "heldout"

#: Where the fresh set's scores live, beside :data:`HELDOUT_DIR`.
FRESH_DIR = "heldout_fresh"

#: Each held-out set's folder of scores (:data:`mjxreward.envs.heldout.LAYOUT_SETS`).
SET_DIRS = {"heldout": HELDOUT_DIR, "fresh": FRESH_DIR}

#: How the report and the logs name each set.
SET_LABELS = {"heldout": "held-out", "fresh": "fresh held-out"}


def refuse_fresh_for_tuning(run_dir: str | os.PathLike) -> None:
    """Refuses the fresh set for a cell of a tuning experiment (``OUT/cells/<cell>`` whose
    ``OUT/provenance.json`` says ``"tuning": true``, or, written before that key, names a
    spec marked ``tuning = true``): what decides a choice never sees the fresh set.

    Raises:
      ValueError: ``run_dir`` is such a cell.

    >>> import json, pathlib, tempfile
    >>> out = pathlib.Path(tempfile.mkdtemp())
    >>> (out / "cells" / "c").mkdir(parents=True)
    >>> _ = (out / "provenance.json").write_text(json.dumps({"experiment": "tuning_b", "tuning": True}))
    >>> refuse_fresh_for_tuning(out / "cells" / "c")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ValueError: --layouts 'fresh' is refused for .../c, a cell of the tuning experiment 'tuning_b' ...
    """
    from mjxreward.experiments.spec import load_spec

    run_dir = pathlib.Path(run_dir)
    if run_dir.parent.name != CELLS:
        return
    prov = _read(run_dir.parent.parent / "provenance.json") or {}
    name = prov.get("experiment")
    tuning = prov.get("tuning")
    if tuning is None and isinstance(name, str):
        try:  # provenance written before the key: the spec of that name says
            tuning = load_spec(name).tuning
        except ValueError:
            tuning = False
    if tuning:
        raise ValueError(f"--layouts 'fresh' is refused for {run_dir}, a cell of the tuning "
                         f"experiment {name!r} (tuning never sees the fresh set); allowed: "
                         "--layouts heldout or run")


def score_seed(run_dir: str | os.PathLike, seed_index: int = 0, n: int | None = None,
               figure: str | os.PathLike | None = None, seed: int = 12345,
               layouts: str = "heldout") -> dict:
    """One seed of a trained run on the held-out set that judges it.

    Args:
      run_dir: a training run directory (scene A or B).
      seed_index: which of the run's seeds.
      n: how many held-out layouts (None: the whole set: 3,000 for the workspace level,
        1,000 for a scene's own layouts).
      figure: where to draw the top view of the failures (None: no figure).
      seed: the PRNG seed of the episodes (start-pose noise, when the env has any).
      layouts: which set: ``"heldout"`` (the tuning stages' set) or ``"fresh"``
        (:data:`mjxreward.envs.heldout.LAYOUT_SETS`; refused for a tuning experiment's cell).

    Returns:
      ``{"set", "layouts", "success_rate", "collision_rate", "path_length_median" (m),
      "time_to_target_median" (s), "rollout_seconds"}``, ``"by_obstacles"`` for the
      workspace set (``{count: the same figures}``), ``"obstacles"`` for a scene's set,
      ``"figure"`` when drawn, ``"provenance"`` (the date, revision and versions),
      ``"layout_set"`` and ``"layout_seed"`` (files written before the fresh set existed
      lack these two and are of the held-out set).

    Raises:
      ValueError: ``n < 1``, an unknown ``layouts``, the fresh set for a tuning
        experiment's cell, or a run of a scene without held-out layouts.

    >>> score_seed("runs/ws", seed_index=1, n=0)
    Traceback (most recent call last):
    ValueError: the held-out layout count must be an integer >= 1, got 0
    """
    from mjxreward.envs.heldout import heldout_for, is_workspace, layout_set_seed
    from mjxreward.evaluation import evaluate_layouts, summarize_layouts
    from mjxreward.runner.rundir import read_run_config, stamp

    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
        raise ValueError(f"the held-out layout count must be an integer >= 1, got {n!r}")
    layout_seed = layout_set_seed(layouts)
    run_dir = pathlib.Path(run_dir)
    if layouts == "fresh":
        refuse_fresh_for_tuning(run_dir)
    cfg, _ = read_run_config(run_dir)
    if cfg.scene not in ("A", "B"):
        raise ValueError(f"held-out layouts exist for scenes A and B, not {cfg.scene!r}")
    lay = heldout_for(cfg.scene, cfg.env_overrides, n, layouts)
    r = evaluate_layouts(run_dir, lay, seed_index=seed_index, seed=seed)
    workspace = is_workspace(cfg.env_overrides)
    which = "workspace" if workspace else f"scene {cfg.scene}"
    summary = {"set": which, **summarize_layouts(r, lay)}
    summary.update(layout_set=layouts, layout_seed=layout_seed)
    if not workspace:
        summary["obstacles"] = int(lay.obstacles.shape[1])
    add_failures(summary, r, getattr(lay, "active", None))
    if figure is not None:
        from mjxreward.viz.plots import heldout_failures_png

        summary["figure"] = heldout_failures_png(
            lay.target, lay.obstacles, r["success"], r["collision"], pathlib.Path(figure),
            f"{run_dir.name}: {len(r['success'])} {SET_LABELS[layouts]} layouts ({which})",
            active=getattr(lay, "active", None))
    summary["provenance"] = stamp()
    return summary


def add_failures(summary: dict, result: Mapping, active=None) -> dict:
    """Adds to held-out figures how the failed layouts failed (``"failures"``:
    :func:`~mjxreward.experiments.outcome_rule.episode_failures`), overall and, with the
    layouts' ``active`` mask, in each ``by_obstacles`` entry.

    Args:
      summary: :func:`mjxreward.evaluation.summarize_layouts`'s figures (changed in place).
      result: :func:`~mjxreward.evaluation.evaluate_layouts`'s per-layout arrays.
      active: (N, K) the layouts' active obstacle slots, or ``None``.

    >>> import numpy as np
    >>> r = {"success": np.array([1., 0., 0.]), "collision": np.array([0., 1., 0.]),
    ...      "final_distance": np.array([0.02, 0.3, 0.1]), "start_distance": np.full(3, 0.5)}
    >>> s = add_failures({"by_obstacles": {1: {}, 2: {}}}, r, np.array([[1, 0], [1, 1], [1, 1]]))
    >>> s["failures"], s["by_obstacles"][2]["failures"]
    ({'collided': 1, 'parked': 1, 'stalled': 0}, {'collided': 1, 'parked': 1, 'stalled': 0})
    """
    from mjxreward.experiments.outcome_rule import episode_failures

    cols = ("success", "collision", "final_distance", "start_distance")
    arrays = [np.asarray(result[k]) for k in cols]
    summary["failures"] = episode_failures(*arrays)
    if active is not None and "by_obstacles" in summary:
        counts = np.asarray(active).sum(-1)
        for c, figures in summary["by_obstacles"].items():
            figures["failures"] = episode_failures(*(a[counts == int(c)] for a in arrays))
    return summary


def _trained(run_dir: pathlib.Path) -> dict[int, tuple[int, int]]:
    """Each seed index's ``(seed, env steps at its last evaluation)`` (``metrics.jsonl``)."""
    out: dict[int, tuple[int, int]] = {}
    for r in read_rows(run_dir):
        i = int(r.get("seed_index", r["seed"]))
        out[i] = (int(r["seed"]), max(out.get(i, (0, 0))[1], int(r["env_steps"])))
    return out


def score_cell(run_dir: str | os.PathLike, dest: str | os.PathLike, n: int,
               log: Callable[[str], None] = print, score: Callable[..., dict] | None = None,
               stop: Callable[[], object] | None = None, layouts: str = "heldout") -> list[dict]:
    """Scores every seed of a finished cell into ``dest/seed{i}.json`` (and
    ``failures_seed{i}.png``), skipping a seed already scored on ``n`` layouts of the same
    set at the cell's present budget.

    Each JSON is :func:`score_seed`'s figures plus ``seed_index``, ``seed`` (the seed
    itself, e.g. 1003) and ``env_steps`` (what the scored policy was trained for). It is
    written whole or not at all, so a kill loses only the seed being scored.

    Args:
      run_dir: the cell's run directory (trained).
      dest: the folder of its scores (:data:`SET_DIRS` of ``layouts``, under the experiment).
      n: the held-out layouts per seed.
      log: where progress lines go.
      score: the scorer (None: :func:`score_seed`), called as
        ``score(run_dir, seed_index=i, n=n, figure=path, layouts=layouts)``.
      stop: asked before each seed is scored; when it returns something true (a stop
        signal's name), no further seed is scored and the call returns early.
      layouts: which held-out set (``"heldout"`` or ``"fresh"``).

    Returns:
      Every seed's figures, by seed index (up to where ``stop`` ended it).

    >>> import json, pathlib, tempfile
    >>> run = pathlib.Path(tempfile.mkdtemp())
    >>> row = {"seed": 0, "seed_index": 0, "env_steps": 500, "success_rate": 1.0}
    >>> _ = (run / "metrics.jsonl").write_text(json.dumps(row) + "\\n")
    >>> fake = lambda run_dir, seed_index, n, figure, layouts: {"layouts": n, "success_rate": 0.9,
    ...                                                         "layout_set": layouts}
    >>> [d["env_steps"] for d in score_cell(run, run / "ho", 10, score=fake)]
    tmp...: held-out score of seed 0 (index 0; 10 layouts)
    [500]
    >>> score_cell(run, run / "ho", 10, score=None)[0]["success_rate"]  # scored already
    0.9
    >>> [d["layout_set"] for d in score_cell(run, run / "fr", 10, score=fake, layouts="fresh")]
    tmp...: fresh held-out score of seed 0 (index 0; 10 layouts)
    ['fresh']
    """
    run_dir, dest = pathlib.Path(run_dir), pathlib.Path(dest)
    score = score_seed if score is None else score
    dest.mkdir(parents=True, exist_ok=True)
    trained = _trained(run_dir)
    out = []
    for i in sorted(trained):
        seed, steps = trained[i]
        path = dest / f"seed{i}.json"
        old = _read(path)
        if _current(old, steps, n, layouts):
            out.append(old)
            continue
        if stop is not None and stop():
            break
        log(f"{run_dir.name}: {SET_LABELS[layouts]} score of seed {seed} (index {i}; {n:,} layouts)")
        doc = {"seed_index": i, "seed": seed, "env_steps": steps,
               **score(run_dir, seed_index=i, n=n, figure=dest / f"failures_seed{i}.png",
                       layouts=layouts)}
        if "figure" in doc:
            doc["figure"] = pathlib.Path(doc["figure"]).name  # beside the JSON, wherever it is copied
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(doc, indent=2) + "\n")
        tmp.replace(path)
        out.append(doc)
    return out


def heldout_progress(out: str | os.PathLike, names: Sequence[str], n: int,
                     layouts: str = "heldout") -> str:
    """One line per cell: how many of its seeds are scored on ``n`` layouts of the set
    ``layouts`` at its present budget (what a rerun of the experiment would still score).

    >>> import pathlib, tempfile
    >>> heldout_progress(pathlib.Path(tempfile.mkdtemp()), ["cell"], 3000)
    'held-out scores (3,000 layouts): cell: not trained yet'
    >>> heldout_progress(pathlib.Path(tempfile.mkdtemp()), ["cell"], 3000, "fresh")
    'fresh held-out scores (3,000 layouts): cell: not trained yet'
    """
    out = pathlib.Path(out)
    lines = []
    for name in names:
        trained = _trained(cell_dir(out, name))
        if not trained:
            lines.append(f"{name}: not trained yet")
            continue
        done = sum(_current(_read(out / SET_DIRS[layouts] / name / f"seed{i}.json"), steps, n,
                            layouts)
                   for i, (_, steps) in trained.items())
        lines.append(f"{name}: {done} of {len(trained)} seeds scored")
    return f"{SET_LABELS[layouts]} scores ({n:,} layouts): " + "; ".join(lines)


def _current(doc: Mapping | None, steps: int, n: int, layouts: str = "heldout") -> bool:
    """Whether a seed's scores are of its policy at ``steps`` env steps, on ``n`` layouts of
    the set ``layouts`` (a file without ``layout_set`` predates the fresh set: held-out)."""
    return (doc is not None and doc.get("env_steps") == steps and doc.get("layouts") == n
            and doc.get("layout_set", "heldout") == layouts)


def _read(path: pathlib.Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def read_scores(folder: str | os.PathLike) -> list[dict]:
    """The ``seed{i}.json`` files of one cell's scores, by seed index ([] if none)."""
    docs = [_read(p) for p in pathlib.Path(folder).glob("seed*.json")]
    return sorted((d for d in docs if d is not None), key=lambda d: d.get("seed_index", 0))


def heldout_summary(scores: Sequence[Mapping], threshold: float = 0.9) -> dict:
    """The goal's figures over a cell's seeds: how many reach ``threshold`` held-out
    success, the median seed's success, and the worst and best seeds'.

    >>> heldout_summary([{"success_rate": s} for s in (0.8, 0.95, 0.91, 0.97)])
    {'seeds': 4, 'at_threshold': 3, 'median': 0.93, 'worst': 0.8, 'best': 0.97}
    """
    rates = [float(s["success_rate"]) for s in scores]
    if not rates:
        raise ValueError("no held-out scores to summarise")
    return {"seeds": len(rates), "at_threshold": sum(r >= threshold for r in rates),
            "median": round(statistics.median(rates), 12), "worst": min(rates),
            "best": max(rates)}


def _seed_label(figures: Mapping) -> str:
    """A seed's name in the report's tables: its seed, else its index (older JSONs)."""
    return str(figures.get("seed", figures.get("seed_index", "–")))


def heldout_section(out: pathlib.Path, names: Sequence[str], threshold: float = 0.9) -> list[str]:
    """The report's lines on the held-out scores of the cells ``names`` ([] if none).

    With scores on the fresh set (``heldout_fresh/``) too, each table gains a ``set`` column
    and a table puts each seed's success on the two sets side by side; without them the
    section is the held-out set's alone, as published before the fresh set existed.
    """
    found = {key: {name: read_scores(out / folder / name) for name in names}
             for key, folder in SET_DIRS.items()}
    found = {key: {k: v for k, v in sc.items() if v} for key, sc in found.items()}
    found = {key: sc for key, sc in found.items() if sc}
    if not found:
        return []
    multi = "fresh" in found
    # (cell, set label, its scores), cell by cell, the held-out set first.
    scored = [(name, SET_LABELS[key], found[key][name]) for name in names for key in found
              if name in found[key]]
    set_head, set_rule = ("set | ", "---|") if multi else ("", "")

    def set_col(label):
        return f"{label} | " if multi else ""

    lines = ["", "## Held-out layouts", "",
             f"Each seed's last policy, one deterministic episode on each held-out layout "
             f"(`{HELDOUT_DIR}/<cell>/seed<i>.json`; `mjxreward eval CELL --layouts heldout "
             f"--seed-index i` gives the same figures). Seeds at {threshold}: those whose "
             f"held-out success reaches it, with the exact (Clopper-Pearson) 95% interval of "
             f"their share.", ""]
    if multi:
        from mjxreward.envs.heldout import FRESH_SEED, HELDOUT_SEED

        lines += [f"Two sets, drawn alike under two seeds: **held-out** (seed {HELDOUT_SEED}), "
                  f"the set the tuning stages were scored and chosen on, and **fresh held-out** "
                  f"(seed {FRESH_SEED}; `{FRESH_DIR}/<cell>/`, `--layouts fresh`), never used "
                  "for a choice.", ""]
    lines += [f"| cell | {set_head}layouts | seeds at the threshold | median seed | worst seed | "
              "success per seed | collision per seed |", f"|---|{set_rule}---|---|---|---|---|---|"]
    for name, label, scores in scored:
        s = heldout_summary(scores, threshold)
        per = ", ".join(f"{x['success_rate']:.3f}" for x in scores)
        coll = ", ".join(f"{x['collision_rate']:.3f}" for x in scores)
        sizes = sorted({int(x["layouts"]) for x in scores})
        lines.append(f"| {name} | {set_col(label)}{'/'.join(f'{v:,}' for v in sizes)} | "
                     f"{fmt_fraction(s['at_threshold'], s['seeds'])} | {s['median']:.3f} | {s['worst']:.3f} | "
                     f"{per} | {coll} |")
    if multi:
        lines += ["", "Each seed on both sets:", "",
                  "| cell | seed | held-out success | fresh held-out success | fresh − held-out |",
                  "|---|---|---|---|---|"]
        for name in names:
            held = {_seed_label(x): x for x in found.get("heldout", {}).get(name, [])}
            fresh = {_seed_label(x): x for x in found["fresh"].get(name, [])}
            for seed in [k for k in held if k in fresh] + [k for k in fresh if k not in held]:
                a = held[seed]["success_rate"] if seed in held else None
                b = fresh[seed]["success_rate"]
                lines.append(f"| {name} | {seed} | {'–' if a is None else f'{a:.3f}'} | {b:.3f} | "
                             f"{'–' if a is None else f'{b - a:+.3f}'} |")
    counts = sorted({k for _, _, sc in scored for x in sc for k in x.get("by_obstacles", {})},
                    key=int)
    if counts:
        lines += ["", "Success by obstacle count, per seed:", "",
                  f"| cell | {set_head}seed | " + " | ".join(f"{k} obstacle(s)" for k in counts)
                  + " |", f"|---|{set_rule}---|" + "---|" * len(counts)]
        for name, label, scores in scored:
            for x in scores:
                by = x.get("by_obstacles", {})
                lines.append(f"| {name} | {set_col(label)}{_seed_label(x)} | " + " | ".join(
                    f"{by[k]['success_rate']:.3f}" if k in by else "–" for k in counts) + " |")
    if any("failures" in x for _, _, sc in scored for x in sc):
        from mjxreward.experiments.outcome_rule import EPISODE_FAILURES, PARK_FRACTION

        def kinds(figures):
            f = figures.get("failures")
            return "–" if f is None else " / ".join(str(f[k]) for k in EPISODE_FAILURES)

        lines += ["", "How the failed layouts failed, per seed: collided / parked / stalled (the "
                  "failure anatomy's rule applied to each episode: parked ends, without contact, "
                  f"within {PARK_FRACTION:g} of its start distance from the target; stalled ends "
                  "farther):", "",
                  f"| cell | {set_head}seed | all | " + " | ".join(f"{k} obstacle(s)" for k in counts)
                  + " |", f"|---|{set_rule}---|---|" + "---|" * len(counts)]
        for name, label, scores in scored:
            for x in scores:
                by = x.get("by_obstacles", {})
                lines.append(f"| {name} | {set_col(label)}{_seed_label(x)} | {kinds(x)} | "
                             + " | ".join(kinds(by[k]) if k in by else "–" for k in counts) + " |")
    return lines


__all__ = ["FRESH_DIR", "HELDOUT_DIR", "SET_DIRS", "add_failures", "heldout_progress", "heldout_section", "heldout_summary", "read_scores",
           "refuse_fresh_for_tuning", "score_cell", "score_seed"]
