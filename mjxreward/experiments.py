"""Declarative reproductions of the paper's tables: grids of training runs and a report.

An experiment spec is a TOML file in ``train/experiments/`` (``table2.toml`` ...)::

    name = "table5"
    title = "SA reward vs sparse, subtask and azimuth"
    [grid]                      # the cells: the Cartesian product of these lists
    scene = ["A", "B"]
    reward = ["sparse", "subtask", "azimuth", "sa"]
    algorithm = ["ppo"]
    [scales.smoke]              # TrainConfig fields for each scale
    seeds = 2
    timesteps = 20000
    [scales.smoke.ddpg]         # optional: overrides for the cells of one algorithm
    timesteps = 10000
    [scales.paper]
    seeds = 30
    [[claims]]                  # the paper's figures, printed beside ours
    text = "SA: convergence over +200% faster than sparse (DPPO)"
    reward = "sa"
    algorithm = "ppo"
    metric = "convergence"
    value = 200.0
    [[claims]]                  # an n sweep's best sequence length (Table 3)
    text = "n = 9 is best in scene A"
    scene = "A"
    metric = "best_n"
    value = 9

Claims with ``metric`` "convergence", "mean" or "std" compare % changes against the
baseline reward (``sparse``); "best_n" compares the first of :func:`sweep_ranking`.
Grid keys other than ``scene``/``reward``/``algorithm`` that name a ``RewardParams``
field (e.g. ``sequence_length``) become reward overrides. ``run_experiment`` trains each
cell (seeds vmapped in one program) into ``OUT/cells/<cell>/``, skips cells already marked
done (so a killed experiment resumes without redoing them, and a half-done cell resumes
from its checkpoint), then writes ``OUT/report.md``, ``OUT/curves.csv`` and figures. ``workers=N`` trains N cells
at a time, each in its own process (its output in the cell's ``train.log``).

A sub-table of a scale named after an algorithm (``[scales.default.ddpg]``) overrides that
scale's fields for that algorithm's cells only: off-policy training costs many more CPU
seconds per environment step, so its cells get their own budget (the report states each
cell's budget).
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import math
import pathlib
import time
import tomllib
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from mjxreward import stats

def _spec_dir() -> pathlib.Path:
    """``train/experiments`` of the repository, installed as ``mjxreward.experiment_specs``."""
    import importlib.resources

    return pathlib.Path(str(importlib.resources.files("mjxreward.experiment_specs")))


SPEC_DIR = _spec_dir()
SCALES = ("smoke", "default", "paper")
DONE = "DONE"
_BASE_KEYS = ("scene", "reward", "algorithm")
# % changes against the baseline reward, and the best sequence length of an n sweep.
CLAIM_METRICS = ("convergence", "mean", "std", "best_n")


@dataclasses.dataclass(frozen=True)
class Claim:
    """One figure the paper states, compared against the matching cells."""

    text: str
    metric: str  # one of CLAIM_METRICS
    value: float  # the paper's % change (positive = better), or its best n for "best_n"
    reward: str | None = None
    algorithm: str | None = None
    scene: str | None = None
    at_least: bool = True


@dataclasses.dataclass(frozen=True)
class ExperimentSpec:
    """A parsed experiment spec (see the module docstring)."""

    name: str
    title: str
    grid: Mapping[str, Sequence[Any]]
    scales: Mapping[str, Mapping[str, Any]]
    claims: tuple[Claim, ...] = ()
    baseline_reward: str = "sparse"
    threshold: float = 0.9
    exclude: tuple[Mapping[str, Any], ...] = ()

    def cells(self) -> list[dict]:
        """Every cell of the grid, as a dict of grid key -> value, in a stable order, less
        those matching an ``[[exclude]]`` entry (all of its keys equal)."""
        keys = list(self.grid)
        cells = [dict(zip(keys, vals)) for vals in itertools.product(*(self.grid[k] for k in keys))]
        return [c for c in cells
                if not any(all(c.get(k) == v for k, v in ex.items()) for ex in self.exclude)]

    def restrict(self, **keep: Any) -> "ExperimentSpec":
        """The same spec over a slice of its grid: each named key keeps only the given
        value(s), in the grid's own order. Cells already trained in an experiment
        directory are reused by a later, fuller run.

        Raises:
          ValueError: a key the grid does not vary, or a value it does not list.

        >>> spec = load_spec("table5").restrict(scene="A", reward=["sa", "sparse"])
        >>> [(c["scene"], c["reward"]) for c in spec.cells()]
        [('A', 'sparse'), ('A', 'sa')]
        """
        grid = dict(self.grid)
        for key, values in keep.items():
            if key not in grid:
                raise ValueError(f"cannot restrict {self.name} by {key!r}: its grid varies "
                                 f"{list(grid)}")
            wanted = list(values) if isinstance(values, (list, tuple)) else [values]
            for v in wanted:
                if v not in grid[key]:
                    raise ValueError(f"{self.name} has no {key}={v!r}; its grid lists "
                                     f"{key} = {list(grid[key])}")
            grid[key] = [v for v in grid[key] if v in wanted]
        return dataclasses.replace(self, grid=grid)

    def scale(self, name: str, algorithm: str | None = None) -> dict:
        """The ``TrainConfig`` fields of scale ``name``; with ``algorithm``, its sub-table
        (``[scales.NAME.ALGORITHM]``) merged over the shared fields."""
        if name not in self.scales:
            raise ValueError(f"unknown scale {name!r} for {self.name}; choose one of {sorted(self.scales)}")
        raw = self.scales[name]
        out = {k: v for k, v in raw.items() if not isinstance(v, Mapping)}
        if algorithm is not None:
            out.update(raw.get(algorithm, {}))
        return out

    def cell_settings(self, name: str, cell: Mapping[str, Any]) -> dict:
        """The scale's fields for one cell: its algorithm's sub-table, then its reward's
        (``[scales.NAME.sparse]``, e.g. a longer budget for the baseline, which sharpens
        the bound on a speed-up when the baseline never converges) applied over them."""
        out = self.scale(name, cell["algorithm"])
        out.update(self.scales[name].get(cell["reward"], {}))
        return out


def list_specs(spec_dir: pathlib.Path = SPEC_DIR) -> list[str]:
    return sorted(p.stem for p in pathlib.Path(spec_dir).glob("*.toml"))


def load_spec(name_or_path: str | pathlib.Path, spec_dir: pathlib.Path = SPEC_DIR) -> ExperimentSpec:
    """Reads ``train/<name>.toml`` (or a path) into an :class:`ExperimentSpec`."""
    path = pathlib.Path(name_or_path)
    if path.suffix != ".toml":
        path = pathlib.Path(spec_dir) / f"{name_or_path}.toml"
    if not path.exists():
        raise ValueError(f"unknown experiment {str(name_or_path)!r}; choose one of {list_specs(spec_dir)}")
    raw = tomllib.loads(path.read_text())
    try:
        grid = {k: list(v) if isinstance(v, list) else [v] for k, v in raw["grid"].items()}
        for k in _BASE_KEYS:
            if k not in grid:
                raise ValueError(f"{path.name}: [grid] must list {k!r}")
        claims = tuple(Claim(**c) for c in raw.get("claims", []))
        for cl in claims:
            if cl.metric not in CLAIM_METRICS:
                raise ValueError(f"{path.name}: claim {cl.text!r} has unknown metric "
                                 f"{cl.metric!r}; choose one of {list(CLAIM_METRICS)}")
            if cl.metric == "best_n" and "sequence_length" not in grid:
                raise ValueError(f"{path.name}: claim {cl.text!r} is about the best n, but "
                                 f"[grid] does not vary 'sequence_length'")
        for scale_name, fields in raw.get("scales", {}).items():
            for k, v in fields.items():
                if isinstance(v, Mapping) and k not in grid["algorithm"] + grid["reward"]:
                    raise ValueError(
                        f"{path.name}: [scales.{scale_name}.{k}] overrides an algorithm or "
                        f"reward the grid does not have; choose one of "
                        f"{sorted(grid['algorithm'] + grid['reward'])}")
        return ExperimentSpec(
            name=raw.get("name", path.stem),
            title=raw.get("title", path.stem),
            grid=grid,
            scales=raw.get("scales", {}),
            claims=claims,
            baseline_reward=raw.get("baseline_reward", "sparse"),
            threshold=float(raw.get("threshold", 0.9)),
            exclude=tuple(_check_exclude(path.name, grid, raw.get("exclude", []))),
        )
    except (KeyError, TypeError) as e:
        raise ValueError(f"malformed experiment spec {path}: {e}") from e


def _check_exclude(where: str, grid: Mapping, entries) -> list[dict]:
    for e in entries:
        bad = {k: v for k, v in e.items() if k not in grid or v not in grid[k]}
        if bad:
            raise ValueError(f"{where}: [[exclude]] entry {dict(e)} names {bad}, which the "
                             f"grid does not have; grid: {dict(grid)}")
    return [dict(e) for e in entries]


def cell_name(cell: Mapping[str, Any]) -> str:
    return "_".join(f"{k}-{v}" for k, v in cell.items())


# The statistics live in mjxreward.analysis; these names stay importable from here.
from mjxreward.analysis import (  # noqa: E402,F401
    CellStats, ClaimResult, Comparison, VERDICT_RULE, cell_stats, claim_matches, compare, comparisons,
    fmt_ratio, fmt_steps, judge_claims, sweep_ranking)


def _fmt(v, digits=3):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if isinstance(v, tuple):
        return f"[{_fmt(v[0], digits)}, {_fmt(v[1], digits)}]"
    if abs(v) >= 1000:
        return f"{v:,.0f}"
    return f"{v:.{digits}g}"


# ------------------------------------------------------------------------- running


def _read_rows(run_dir: pathlib.Path) -> list[dict]:
    path = run_dir / "metrics.jsonl"
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def cell_config(cell: Mapping, settings: Mapping):
    """The :class:`mjxreward.training.TrainConfig` of one cell: the grid values (reward
    parameters among them become ``reward_overrides``) over the scale's settings. Built, and
    so validated, before anything trains."""
    from mjxreward import rewards
    from mjxreward.training import TrainConfig

    reward_fields = {f.name for f in dataclasses.fields(rewards.RewardParams)}
    overrides = {k: v for k, v in cell.items() if k in reward_fields}
    other = {k: v for k, v in cell.items() if k not in reward_fields}
    settings = {k: tuple(v) if isinstance(v, list) else v for k, v in settings.items()}
    reward_overrides = dict(settings.pop("reward_overrides", {}), **overrides)
    return TrainConfig(**other, **settings, reward_overrides=reward_overrides)


def default_train_cell(cell: Mapping, scale: Mapping, run_dir: pathlib.Path) -> None:
    """Trains one cell with :func:`mjxreward.training.train` (resuming if interrupted)."""
    from mjxreward.training import train

    config = cell_config(cell, scale)
    resume = (run_dir / "config.json").exists()
    train(config, run_dir=str(run_dir), resume=resume)


def available_algorithms() -> set[str]:
    """The algorithms this installation can train (cells of others are reported as not run)."""
    from mjxreward import training

    return set(training.ALGORITHMS)


def run_experiment(
    spec: ExperimentSpec | str,
    scale: str = "smoke",
    out: str | pathlib.Path = "runs/experiment",
    train_cell: Callable[[Mapping, Mapping, pathlib.Path], None] = default_train_cell,
    log: Callable[[str], None] = print,
    workers: int = 1,
    command: str | None = None,
) -> pathlib.Path:
    """Runs every cell of ``spec`` at ``scale`` into ``out`` and writes the report.

    Cells whose folder holds a ``DONE`` marker are not trained again; a cell interrupted
    mid-way resumes from its last checkpoint.

    Args:
      spec: an :class:`ExperimentSpec` or the name of one in ``train/experiments``.
      scale: ``smoke``, ``default`` or ``paper`` (or any scale the spec defines).
      out: the experiment directory.
      train_cell: ``(cell, settings, run_dir) -> None``; a module-level function when
        ``workers > 1`` (it is sent to the worker processes).
      log: where progress lines go.
      workers: cells trained at a time, each in a fresh process (``spawn``: JAX does not
        survive ``fork``). On a CPU two processes use the two cores better than one
        process does; with as many workers as cores each is pinned to its own core.
      command: the command line recorded in ``provenance.json`` (default: this
        process's own).

    Returns:
      The path of ``report.md``.

    Raises:
      ValueError: ``workers < 1`` or an unknown scale.
      RuntimeError: a cell failed; the others still ran and were marked done, and the
        message names the failed cells (rerun to retry just those).
    """
    spec = load_spec(spec) if isinstance(spec, str) else spec
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    spec.scale(scale)  # unknown scale: fail before anything runs
    out = pathlib.Path(out)
    (out / "cells").mkdir(parents=True, exist_ok=True)
    cells = spec.cells()
    algos = available_algorithms() if train_cell is default_train_cell else None
    todo = []
    for i, cell in enumerate(cells):
        run_dir = out / "cells" / cell_name(cell)
        tag = f"[{i + 1}/{len(cells)}] {cell_name(cell)}"
        if algos is not None and cell["algorithm"] not in algos:
            log(f"{tag}: not run, algorithm {cell['algorithm']!r} is not available "
                f"(have {sorted(algos)})")
            continue
        if (run_dir / DONE).exists():
            log(f"{tag}: done earlier, skipped")
            continue
        settings = spec.cell_settings(scale, cell)
        if train_cell is default_train_cell:
            cell_config(cell, settings)  # a bad cell fails now, not hours in
        run_dir.mkdir(parents=True, exist_ok=True)
        todo.append((tag, cell, settings, run_dir))
    failed = []
    started = time.time()
    from mjxreward.training import _git_revision

    revision = _git_revision()  # the code this part starts with
    if workers == 1:
        for tag, cell, settings, run_dir in todo:
            log(f"{tag}: training")
            train_cell(cell, settings, run_dir)
            (run_dir / DONE).write_text("ok\n")
    else:
        failed = _run_parallel(todo, train_cell, log, workers)
    write_provenance(out, spec, scale, cells, [ex[1] for ex in todo], started, time.time(),
                     workers, command, revision)
    report = write_report(spec, scale, out, cells)
    if failed:
        raise RuntimeError(f"{len(failed)} cell(s) failed (see their train.log; rerun to retry "
                           f"them): " + "; ".join(failed))
    return report


PUBLISHED = ("report.md", "curves.csv", "provenance.json")


def publish(out: str | pathlib.Path, dest: str | pathlib.Path) -> list[pathlib.Path]:
    """Copies what a reader needs of an experiment (``report.md``, ``curves.csv``,
    ``provenance.json`` and the figures, not the cells' checkpoints) from ``out`` to
    ``dest`` (e.g. ``results/table5``), replacing what was there.

    Raises:
      FileNotFoundError: ``out`` holds no report yet.
    """
    import shutil

    out, dest = pathlib.Path(out), pathlib.Path(dest)
    if not (out / "report.md").exists():
        raise FileNotFoundError(f"{out} holds no report.md to publish; run the experiment first")
    dest.mkdir(parents=True, exist_ok=True)
    for old in dest.glob("*.png"):
        old.unlink()
    files = [out / n for n in PUBLISHED if (out / n).exists()] + sorted(out.glob("*.png"))
    return [pathlib.Path(shutil.copy2(f, dest / f.name)) for f in files]


def _machine() -> dict:
    import os
    import platform

    model = None
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cores": cores, "cpu": model or platform.processor() or None,
            "platform": platform.platform(), "python": platform.python_version()}


def write_provenance(out: pathlib.Path, spec: ExperimentSpec, scale: str,
                     cells: Sequence[Mapping], trained: Sequence[Mapping], started: float,
                     finished: float, workers: int, command: str | None = None,
                     git: dict | None = None) -> pathlib.Path:
    """Adds this invocation as a part to ``out/provenance.json``: command, dates, wall time,
    git revision (at the part's start), package versions, machine, and every cell's seeds,
    budget and the git revision it was started with (its config.json). A table run in
    parts (killed and resumed, or several sittings) lists each part."""
    import datetime
    import shlex
    import sys

    from mjxreward.training import _git_revision, _versions

    path = out / "provenance.json"
    try:
        prev = json.loads(path.read_text())
    except (OSError, ValueError):
        prev = {}
    iso = lambda t: datetime.datetime.fromtimestamp(t, datetime.timezone.utc).isoformat(  # noqa: E731
        timespec="seconds")
    part = {"command": command or shlex.join(["mjxreward" if sys.argv[0].endswith("mjxreward")
                                              else sys.argv[0], *sys.argv[1:]]),
            "started": iso(started), "finished": iso(finished),
            "wall_seconds": round(finished - started, 1), "workers": workers,
            "cells_trained": [cell_name(c) for c in trained], "git": git or _git_revision(),
            "versions": _versions(), "machine": _machine()}
    parts = prev.get("parts", []) + [part]
    budgets = {}
    for c in cells:
        d = out / "cells" / cell_name(c)
        try:
            conf = json.loads((d / "config.json").read_text())
            budgets[cell_name(c)] = {
                "seeds": conf["config"]["seeds"], "num_envs": conf["config"]["num_envs"],
                "env_steps_per_seed": conf["iterations"] * conf["steps_per_iteration"],
                "done": (d / DONE).exists(), "git": conf.get("git")}
        except (OSError, ValueError, KeyError, TypeError):
            continue
    doc = {"experiment": spec.name, "scale": scale, "parts": parts,
           "wall_seconds_total": round(sum(p["wall_seconds"] for p in parts), 1),
           # Trained in parts: more than one invocation trained cells (a rerun that only
           # rebuilds the report adds a part that trained none).
           "in_parts": sum(1 for p in parts if p["cells_trained"]) > 1, "cells": budgets}
    path.write_text(json.dumps(doc, indent=2) + "\n")
    return path


def _worker_init(counter, n_workers: int) -> None:
    """Pins each worker process to its own core when there is one core per worker."""
    import os

    with counter.get_lock():
        index = counter.value
        counter.value += 1
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if cores and len(cores) >= n_workers:
        share = len(cores) // n_workers
        os.sched_setaffinity(0, cores[index * share:(index + 1) * share])


def _train_logged(train_cell, cell, settings, run_dir: pathlib.Path) -> None:
    """Runs in a worker process: one cell, its output appended to ``run_dir/train.log``.

    File descriptors 1 and 2 are redirected, not just ``sys.stdout``: XLA's C++ logging
    writes to them directly.
    """
    import os
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with open(run_dir / "train.log", "a") as f:
        os.dup2(f.fileno(), 1)
        os.dup2(f.fileno(), 2)
        try:
            train_cell(cell, settings, run_dir)
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


def _run_parallel(todo, train_cell, log, workers: int) -> list[str]:
    import concurrent.futures as cf
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    counter = ctx.Value("i", 0)
    failed = []
    with cf.ProcessPoolExecutor(max_workers=min(workers, max(len(todo), 1)), mp_context=ctx,
                                initializer=_worker_init, initargs=(counter, workers)) as pool:
        futures = {}
        for tag, cell, settings, run_dir in todo:
            log(f"{tag}: queued (log: {run_dir / 'train.log'})")
            futures[pool.submit(_train_logged, train_cell, cell, settings, run_dir)] = (tag, run_dir)
        for fut in cf.as_completed(futures):
            tag, run_dir = futures[fut]
            try:
                fut.result()
            except Exception as e:  # noqa: BLE001  (reported, the other cells go on)
                failed.append(f"{tag}: {type(e).__name__}: {e}")
                log(f"{tag}: FAILED ({type(e).__name__}: {e})")
                continue
            (run_dir / DONE).write_text("ok\n")
            log(f"{tag}: done")
    return failed


CURVE_COLUMNS = ("seed", "env_steps", "success_rate", "return", "collision_rate",
                 "final_distance")


def write_report(spec: ExperimentSpec, scale: str, out: pathlib.Path,
                 cells: Sequence[Mapping] | None = None) -> pathlib.Path:
    """Collects the cells' ``metrics.jsonl`` into ``curves.csv``, then writes the report
    from that file alone (so :func:`rebuild_report` gives the same report)."""
    cells = spec.cells() if cells is None else cells
    with open(out / "curves.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(cells[0]) + ["budget", *CURVE_COLUMNS])
        for cell in cells:
            run_dir = out / "cells" / cell_name(cell)
            rows = _read_rows(run_dir)
            budget = _cell_budget(run_dir)
            if budget is None and rows:
                budget = max(float(r["env_steps"]) for r in rows)
            for r in rows:
                w.writerow(list(cell.values()) + [_csv(budget)] + [_csv(r.get(k)) for k in CURVE_COLUMNS])
    return rebuild_report(spec, scale, out, cells)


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


def rebuild_report(spec: ExperimentSpec, scale: str, out: pathlib.Path,
                   cells: Sequence[Mapping] | None = None) -> pathlib.Path:
    """Writes ``report.md`` and the figures from ``out/curves.csv`` alone."""
    from mjxreward import plots

    cells = spec.cells() if cells is None else cells
    all_rows, budgets = read_curves(out / "curves.csv", cells)
    table = [cell_stats(c, all_rows[cell_name(c)], spec.threshold) for c in cells
             if all_rows[cell_name(c)]]
    figures = _figures(spec, cells, all_rows, table, out, plots)
    comps = comparisons(table, spec.baseline_reward)
    lines = [f"# {spec.title}", "",
             f"Experiment `{spec.name}`, scale `{scale}`, {len(cells)} cells. A seed converges "
             f"at the first evaluation whose success rate reaches {spec.threshold}; a seed "
             f"that never does is censored at its budget. Steps to convergence are "
             f"Kaplan-Meier medians (lifelines) with 95% intervals (∞: the median lies beyond "
             f"the budget). IQM: the interquartile mean over seeds of each seed's mean success "
             f"over all evaluations (the success AUC), with rliable's stratified bootstrap 95% "
             f"interval. Success after convergence: mean (std) over the evaluations from "
             f"convergence on, averaged over converged seeds. Final figures: the last "
             f"evaluation's, averaged over all seeds.",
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
        lines.append(head + f"{c.converged}/{c.seeds} | {med} | {_fmt(c.auc_iqm[0])} "
                     f"{_fmt(tuple(c.auc_iqm[1:]))} | {_fmt(c.success_mean)} "
                     f"({_fmt(c.success_std)}) | {_fmt(c.return_mean)} {_fmt(c.return_mean_ci)} | "
                     f"{_fmt(c.final_success)} | {_fmt(c.final_collision)} | "
                     f"{_fmt(c.final_distance)} |")
    lines += ["", f"## Against `{spec.baseline_reward}`", ""]
    if comps:
        lines += ["Speed-up: the baseline's median steps to convergence over the cell's, with "
                  "a 95% interval, or a bound (≥: the baseline's median lies beyond its budget). "
                  "P(improvement): the probability that a seed of the cell has a higher success "
                  "AUC than a seed of the baseline (rliable). Mean and std: the % change of the "
                  "mean and the % reduction of the std of the success rate after convergence.", "",
                  "| cell | speed-up | log-rank p | hazard ratio | P(improvement) | mean success "
                  "after conv. | std reduction |", "|---|---|---|---|---|---|---|"]
        for c in comps:
            lines.append(f"| {cell_name(c.cell)} | {_speedup_text(c.speedup)} | "
                         f"{c.logrank_p:.2g} | {_hr_text(c.hazard_ratio)} | "
                         f"{c.poi[0]:.2f} [{c.poi[1]:.2f}, {c.poi[2]:.2f}] | "
                         f"{_pct_text(c.mean)} | {_pct_text(c.std)} |")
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
    lines += ["", "## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures]
    lines += ["", "Raw per-seed curves: `curves.csv` (and each cell's `metrics.jsonl`)."]
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report


def _speedup_text(s) -> str:
    r = fmt_ratio
    if s.kind == "interval":
        return f"{r(s.ratio)} [{r(s.low)}, {r(s.high)}]"
    if s.kind == "lower bound":
        return f"≥ {r(s.low)}"
    if s.kind == "upper bound":
        return f"≤ {r(s.high)}"
    return "– (no median on either side)"


def _hr_text(hr) -> str:
    return "–" if hr is None else f"{hr[0]:.3g} [{hr[1]:.3g}, {hr[2]:.3g}]"


def _pct_text(v) -> str:
    if v is None or any(map(math.isnan, v)):
        return "–"
    return f"{v[0]:+.1f}% [{v[1]:+.1f}, {v[2]:+.1f}]"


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
             "all evaluations), then the fewest median steps to convergence.", "",
             "| group | rank | n | seeds converged | median steps to convergence | IQM success AUC |",
             "|---|---|---|---|---|---|"]
    for g, ranked in sweep_ranking(table).items():
        name = ", ".join(f"{k}={v}" for k, v in g)
        for i, c in enumerate(ranked, 1):
            conv = "not converged" if c.converged == 0 else fmt_steps(c.survival.median)
            lines.append(f"| {name} | {i} | {c.cell['sequence_length']} | {c.converged}/{c.seeds} "
                         f"| {conv} | {_fmt(c.auc_iqm[0])} {_fmt(tuple(c.auc_iqm[1:]))} |")
    return lines


def _cell_budget(run_dir: pathlib.Path) -> float | None:
    """Environment steps per seed the cell was configured for (its ``config.json``)."""
    try:
        d = json.loads((run_dir / "config.json").read_text())
        return float(d["iterations"] * d["steps_per_iteration"])
    except (OSError, KeyError, TypeError, ValueError):
        return None


def _safe_algorithms() -> set[str]:
    try:
        return available_algorithms()
    except ImportError:  # reports can be rebuilt without the training stack
        return set()


def _figures(spec, cells, all_rows, table, out, plots) -> list[pathlib.Path]:
    """One learning-curve figure per group of cells differing only in the reward, and
    the sequence-length sweep (the paper's Fig. 12) when the grid varies it."""
    import matplotlib.pyplot as plt

    paths = []
    groups: dict = {}
    for cell in cells:
        key = tuple((k, v) for k, v in cell.items() if k not in ("reward", "sequence_length"))
        groups.setdefault(key, []).append(cell)
    for key, members in groups.items():
        fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
        drew = False
        for i, cell in enumerate(members):
            rows = all_rows[cell_name(cell)]
            label = cell["reward"] + (f" n={cell['sequence_length']}" if "sequence_length" in cell else "")
            for ax, metric in zip(axes, ("success_rate", "return")):
                curves = plots.curves_by_seed(rows, metric)
                if not curves:
                    continue
                grid, mean, std = plots.mean_band(curves)
                ax.plot(grid, mean, color=f"C{i % 10}", label=label)
                lo, hi = mean - std, mean + std
                if metric == "success_rate":  # a rate's band stays in [0, 1]
                    lo, hi = np.clip(lo, 0, 1), np.clip(hi, 0, 1)
                ax.fill_between(grid, lo, hi, color=f"C{i % 10}", alpha=0.2)
                drew = True
        if not drew:
            plt.close(fig)
            continue
        for ax, metric in zip(axes, ("success rate", "return")):
            ax.set_xlabel("environment steps")
            ax.set_ylabel(metric)
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=7)
        title = ", ".join(f"{k}={v}" for k, v in key)
        fig.suptitle(title)
        fig.tight_layout()
        path = out / f"curves_{'_'.join(str(v) for _, v in key)}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    km = _km_figure(spec, groups, table, out, plots)
    if km is not None:
        paths.append(km)
    if "sequence_length" in spec.grid:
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
        path = out / "n_sweep.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def _km_figure(spec, groups, table, out, plots) -> pathlib.Path | None:
    """Kaplan-Meier curves of "not yet converged", one panel per group of cells that differ
    only in the reward (or n), all rewards in each panel."""
    import matplotlib.pyplot as plt

    by_name = {cell_name(c.cell): c for c in table}
    panels = [(key, [by_name[cell_name(m)] for m in members if cell_name(m) in by_name])
              for key, members in groups.items()]
    panels = [(k, cs) for k, cs in panels if cs]
    if not panels:
        return None
    cols = min(len(panels), 3)
    rows_ = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows_, cols, figsize=(4.6 * cols, 3.4 * rows_), squeeze=False)
    for ax, (key, cs) in zip(axes.flat, panels):
        for i, c in enumerate(cs):
            label = c.cell["reward"] + (f" n={c.cell['sequence_length']}" if "sequence_length" in c.cell else "")
            plots.km_curve(ax, c.survival, label=f"{label} ({c.converged}/{c.seeds})", color=f"C{i % 10}")
        ax.set_title(", ".join(f"{k}={v}" for k, v in key), fontsize=9)
        ax.set_xlabel("environment steps")
        ax.set_ylabel("fraction not yet converged")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    fig.tight_layout()
    path = out / "km.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
