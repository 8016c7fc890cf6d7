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

    def cells(self) -> list[dict]:
        """Every cell of the grid, as a dict of grid key -> value, in a stable order."""
        keys = list(self.grid)
        return [dict(zip(keys, vals)) for vals in itertools.product(*(self.grid[k] for k in keys))]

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
        """The scale's fields for one cell (its algorithm's overrides applied)."""
        return self.scale(name, cell["algorithm"])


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
                if isinstance(v, Mapping) and k not in grid["algorithm"]:
                    raise ValueError(
                        f"{path.name}: [scales.{scale_name}.{k}] overrides an algorithm the "
                        f"grid does not have; choose one of {sorted(grid['algorithm'])}")
        return ExperimentSpec(
            name=raw.get("name", path.stem),
            title=raw.get("title", path.stem),
            grid=grid,
            scales=raw.get("scales", {}),
            claims=claims,
            baseline_reward=raw.get("baseline_reward", "sparse"),
            threshold=float(raw.get("threshold", 0.9)),
        )
    except (KeyError, TypeError) as e:
        raise ValueError(f"malformed experiment spec {path}: {e}") from e


def cell_name(cell: Mapping[str, Any]) -> str:
    return "_".join(f"{k}-{v}" for k, v in cell.items())


# ----------------------------------------------------------------- statistics per cell


@dataclasses.dataclass
class CellStats:
    cell: dict
    seeds: int
    converged: int
    convergence_steps: list  # per seed, None = not converged
    convergence_mean: float | None
    convergence_ci: tuple | None
    success_mean: float | None
    success_mean_ci: tuple | None
    success_std: float | None
    return_mean: float | None
    return_mean_ci: tuple | None
    return_std: float | None
    return_std_ci: tuple | None
    final_success: float
    # Mean success over all evaluations (the area under the success curve, per unit of
    # budget), averaged over seeds: ranks cells of the same budget that never converged.
    success_auc: float = math.nan
    # The last evaluation's collision rate and final distance to the target (m), averaged
    # over seeds: what a run that never converged did learn (avoid, approach).
    final_collision: float = math.nan
    final_distance: float = math.nan


def cell_stats(cell: Mapping, rows: Sequence[Mapping], threshold: float = 0.9) -> CellStats:
    """Convergence and after-convergence statistics of one cell's evaluation rows.

    Per seed: the convergence step (first evaluation with success rate >= threshold), and
    the mean and std of success rate and return over the evaluations from then on.
    Across seeds: means of those, with percentile-bootstrap 95% intervals over seeds.
    """
    from mjxreward.plots import curves_by_seed

    succ = curves_by_seed(rows, "success_rate")
    ret = curves_by_seed(rows, "return")
    conv, s_mean, s_std, r_mean, r_std, final, auc = [], [], [], [], [], [], []
    for seed, (steps, sv) in sorted(succ.items()):
        c = stats.convergence_step(steps, sv, threshold)
        conv.append(c)
        final.append(float(sv[-1]))
        auc.append(float(sv.mean()))
        if c is None:
            continue
        after = steps >= c
        s_mean.append(float(sv[after].mean()))
        s_std.append(float(sv[after].std()))
        if seed in ret:
            rs, rv = ret[seed]
            tail = rv[rs >= c]
            if tail.size:
                r_mean.append(float(tail.mean()))
                r_std.append(float(tail.std()))

    def mean_ci(xs):
        if not xs:
            return None, None
        return float(np.mean(xs)), stats.bootstrap_ci(xs)

    done = [c for c in conv if c is not None]
    cm, cci = mean_ci(done)
    sm, sci = mean_ci(s_mean)
    rm, rci = mean_ci(r_mean)
    rs_, rsci = mean_ci(r_std)
    return CellStats(
        cell=dict(cell), seeds=len(conv), converged=len(done), convergence_steps=conv,
        convergence_mean=cm, convergence_ci=cci, success_mean=sm, success_mean_ci=sci,
        success_std=float(np.mean(s_std)) if s_std else None, return_mean=rm,
        return_mean_ci=rci, return_std=rs_, return_std_ci=rsci,
        final_success=float(np.mean(final)) if final else float("nan"),
        success_auc=float(np.mean(auc)) if auc else float("nan"),
        final_collision=_final_mean(rows, "collision_rate"),
        final_distance=_final_mean(rows, "final_distance"),
    )


def _final_mean(rows: Sequence[Mapping], metric: str) -> float:
    """Mean over seeds of ``metric`` at each seed's last evaluation (NaN when absent)."""
    from mjxreward.plots import curves_by_seed

    last = [float(v[-1]) for _, v in curves_by_seed(rows, metric).values()]
    return float(np.mean(last)) if last else math.nan


def comparisons(spec: ExperimentSpec, table: Sequence[CellStats]) -> list[dict]:
    """% change of each cell against the baseline-reward cell with the same other keys.

    Convergence: ``base_steps / steps - 1`` (the paper's convergence *rate*); mean:
    ``mean / base_mean - 1``; std: ``base_std / std - 1`` (lower std is better), all in %.
    """
    def key(c):
        return tuple((k, v) for k, v in c.cell.items() if k != "reward")

    base = {key(c): c for c in table if c.cell["reward"] == spec.baseline_reward}
    out = []
    for c in table:
        b = base.get(key(c))
        if b is None or c is b:
            continue
        out.append({
            "cell": c.cell,
            # A baseline that never converged, beaten by a cell that did: infinitely faster.
            "convergence": (math.inf if b.converged == 0 and c.converged > 0 else
                            stats.percent_change(c.convergence_mean, b.convergence_mean, True)),
            "mean": stats.percent_change(c.return_mean, b.return_mean),
            "std": stats.percent_change(c.return_std, b.return_std, True),
            "baseline_converged": b.converged,
            "converged": c.converged,
        })
    return out


def _fmt(v, digits=3):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if isinstance(v, tuple):
        return f"[{_fmt(v[0], digits)}, {_fmt(v[1], digits)}]"
    if abs(v) >= 1000:
        return f"{v:,.0f}"
    return f"{v:.{digits}g}"


def _sweep_key(c: CellStats):
    """Sort key of a sweep, best first: most seeds converged, then fewest steps to
    convergence, then the highest mean success over all evaluations."""
    conv = c.convergence_mean if c.convergence_mean is not None else math.inf
    auc = c.success_auc if not math.isnan(c.success_auc) else -math.inf
    return (-c.converged / max(c.seeds, 1), conv, -auc)


def sweep_ranking(table: Sequence[CellStats], key: str = "sequence_length") -> dict[tuple, list[CellStats]]:
    """The cells of an n sweep grouped by every other grid key, each group best first.

    Returns:
      ``{((grid key, value), ...): [CellStats, ...]}`` over the cells that vary ``key``.
    """
    groups: dict[tuple, list[CellStats]] = {}
    for c in table:
        if key in c.cell:
            g = tuple((k, v) for k, v in c.cell.items() if k != key)
            groups.setdefault(g, []).append(c)
    return {g: sorted(cs, key=_sweep_key) for g, cs in groups.items()}


def _claim_matches(cl: Claim, cell: Mapping[str, Any]) -> bool:
    """Whether a cell has the reward, algorithm and scene a claim names (None: any)."""
    return all(getattr(cl, k) is None or cell.get(k) == getattr(cl, k)
               for k in ("reward", "algorithm", "scene"))


def _best_n_verdict(cl: Claim, ranking: Mapping[tuple, list[CellStats]]) -> str:
    want = int(cl.value)
    parts, oks = [], []
    for g, ranked in ranking.items():
        if not _claim_matches(cl, dict(g)):
            continue
        ns = [c.cell["sequence_length"] for c in ranked]
        best = [c.cell["sequence_length"] for c in ranked if _sweep_key(c) == _sweep_key(ranked[0])]
        where = ", ".join(f"{k}={v}" for k, v in g)
        how = "" if ranked[0].converged else " (no n converged: ranked by mean success)"
        rank = (f"the paper's n ranks {ns.index(want) + 1} of {len(ns)}" if want in ns
                else f"n = {want} was not run")
        tie = f"n = {', '.join(map(str, best))} tie for best" if len(best) > 1 else f"best n = {best[0]}"
        parts.append(f"{tie} in {where}{how}; {rank}")
        oks.append(want in best)
    if not parts:
        return f"- {cl.text} — **not measurable here**: no matching cell was run."
    verdict = "reproduces" if all(oks) else "does **not** reproduce"
    return f"- {cl.text} (paper: n = {want}) — ours: {'; '.join(parts)}: {verdict}."


def claim_verdicts(spec: ExperimentSpec, comps: Sequence[dict],
                   table: Sequence[CellStats] = ()) -> list[str]:
    """A plain sentence per paper claim: reproduced, not reproduced, or not measurable.

    ``comps`` are :func:`comparisons` (for the % change claims); ``table`` the cells'
    statistics (for ``best_n`` claims, judged on :func:`sweep_ranking`).
    """
    lines = []
    ranking = sweep_ranking(table)
    for cl in spec.claims:
        if cl.metric == "best_n":
            lines.append(_best_n_verdict(cl, ranking))
            continue
        match = [c for c in comps if _claim_matches(cl, c["cell"])]
        vals = [c[cl.metric] for c in match if c[cl.metric] is not None]
        if not vals:
            lines.append(f"- {cl.text} — **not measurable here**: no matching cell has a value "
                         f"(the baseline or the cell did not converge, or the cell was not run).")
            continue
        ours = ", ".join("+∞ (baseline never converged)" if v == math.inf else f"{v:+.1f}%"
                         for v in vals)
        ok = all(v >= cl.value for v in vals) if cl.at_least else all(
            abs(v - cl.value) <= 0.5 * abs(cl.value) for v in vals)
        verdict = "reproduces" if ok else "does **not** reproduce"
        lines.append(f"- {cl.text} (paper: {cl.value:+.1f}%) — ours: {ours}: {verdict}.")
    return lines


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
    if workers == 1:
        for tag, cell, settings, run_dir in todo:
            log(f"{tag}: training")
            train_cell(cell, settings, run_dir)
            (run_dir / DONE).write_text("ok\n")
    else:
        failed = _run_parallel(todo, train_cell, log, workers)
    report = write_report(spec, scale, out, cells)
    if failed:
        raise RuntimeError(f"{len(failed)} cell(s) failed (see their train.log; rerun to retry "
                           f"them): " + "; ".join(failed))
    return report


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


def write_report(spec: ExperimentSpec, scale: str, out: pathlib.Path,
                 cells: Sequence[Mapping] | None = None) -> pathlib.Path:
    """Computes the statistics from the cells' ``metrics.jsonl`` and writes the report."""
    from mjxreward import plots

    cells = spec.cells() if cells is None else cells
    all_rows, table = {}, []
    for cell in cells:
        rows = _read_rows(out / "cells" / cell_name(cell))
        all_rows[cell_name(cell)] = rows
        if rows:
            table.append(cell_stats(cell, rows, spec.threshold))
    with open(out / "curves.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(cells[0]) + ["seed", "env_steps", "success_rate", "return"])
        for cell in cells:
            for r in all_rows[cell_name(cell)]:
                w.writerow(list(cell.values()) + [r.get("seed"), r.get("env_steps"),
                                                  r.get("success_rate"), r.get("return")])
    figures = _figures(spec, cells, all_rows, table, out, plots)
    comps = comparisons(spec, table)
    lines = [f"# {spec.title}", "",
             f"Experiment `{spec.name}`, scale `{scale}`, {len(cells)} cells. Convergence: "
             f"environment steps until the evaluation success rate first reaches "
             f"{spec.threshold}. Means and stds are over the evaluations after convergence, "
             f"averaged over the converged seeds; brackets are bootstrap 95% intervals over seeds. "
             f"Final success, collision rate and distance to the target are the last "
             f"evaluation's, averaged over all seeds.",
             "", "## Cells", ""]
    keys = list(cells[0])
    lines.append("| " + " | ".join(keys) + " | budget (steps/seed) | seeds converged | convergence steps "
                 "| success after conv. (std) | return after conv. | return std | final success "
                 "| final collision | final distance (m) |")
    lines.append("|" + "---|" * (len(keys) + 9))
    by_name = {cell_name(c.cell): c for c in table}
    for cell in cells:
        c = by_name.get(cell_name(cell))
        head = ("| " + " | ".join(str(v) for v in cell.values()) + " | "
                + _fmt(_cell_budget(out / "cells" / cell_name(cell))) + " | ")
        if c is None:
            why = "not run"
            if cell["algorithm"] not in _safe_algorithms():
                why = f"not run: no {cell['algorithm']!r} in this version"
            lines.append(head + f"{why} | – | – | – | – | – | – | – |")
            continue
        conv = ("not converged" if c.converged == 0
                else f"{_fmt(c.convergence_mean)} {_fmt(c.convergence_ci)}")
        lines.append(head + f"{c.converged}/{c.seeds} | {conv} | {_fmt(c.success_mean)} "
                     f"({_fmt(c.success_std)}) | {_fmt(c.return_mean)} {_fmt(c.return_mean_ci)} | "
                     f"{_fmt(c.return_std)} {_fmt(c.return_std_ci)} | {_fmt(c.final_success)} | "
                     f"{_fmt(c.final_collision)} | {_fmt(c.final_distance)} |")
    lines += ["", f"## Against `{spec.baseline_reward}`", "",
              "Positive is better: faster convergence, higher mean return, lower std.", ""]
    if comps:
        lines.append("| cell | convergence | mean | std |")
        lines.append("|---|---|---|---|")
        for c in comps:
            pc = lambda v: "–" if v is None else (  # noqa: E731
                f"+∞ ({spec.baseline_reward} never converged)" if v == math.inf else f"{v:+.1f}%")
            lines.append(f"| {cell_name(c['cell'])} | {pc(c['convergence'])} | {pc(c['mean'])} | {pc(c['std'])} |")
    else:
        lines.append("No cell has a baseline to compare with.")
    if "sequence_length" in spec.grid:
        lines += _sweep_section(table)
    lines += ["", "## The paper's claims", ""]
    lines += claim_verdicts(spec, comps, table) or ["This table states no figure to compare."]
    lines += ["", "## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures]
    lines += ["", "Raw per-seed curves: `curves.csv` (and each cell's `metrics.jsonl`)."]
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report


def _sweep_section(table: Sequence[CellStats]) -> list[str]:
    lines = ["", "## Sequence length n", "",
             "Each group best first: most seeds converged, then fewest steps to convergence, "
             "then the highest mean success over all evaluations (the area under the success "
             "curve divided by the budget).", "",
             "| group | rank | n | seeds converged | convergence steps | mean success (all evaluations) |",
             "|---|---|---|---|---|---|"]
    for g, ranked in sweep_ranking(table).items():
        name = ", ".join(f"{k}={v}" for k, v in g)
        for i, c in enumerate(ranked, 1):
            conv = "not converged" if c.converged == 0 else _fmt(c.convergence_mean)
            lines.append(f"| {name} | {i} | {c.cell['sequence_length']} | {c.converged}/{c.seeds} "
                         f"| {conv} | {_fmt(c.success_auc)} |")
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
    if "sequence_length" in spec.grid:
        fig, (ax_c, ax_s) = plt.subplots(1, 2, figsize=(11, 3.8))
        for j, (g, ranked) in enumerate(sweep_ranking(table).items()):
            by_n = sorted(ranked, key=lambda c: c.cell["sequence_length"])
            ns = [c.cell["sequence_length"] for c in by_n]
            label = ", ".join(f"{k}={v}" for k, v in g)
            conv = [c.convergence_mean if c.convergence_mean is not None else np.nan for c in by_n]
            ax_c.plot(ns, conv, "o-", color=f"C{j % 10}", label=label)
            for n, c, y in zip(ns, by_n, conv):
                if c.converged:
                    ax_c.annotate(f"{c.converged}/{c.seeds}", (n, y), fontsize=6,
                                  textcoords="offset points", xytext=(0, 4), ha="center")
            ax_s.plot(ns, [c.success_auc for c in by_n], "o-", color=f"C{j % 10}", label=label)
        ax_c.set_ylabel("steps to convergence (gap: not converged)")
        ax_s.set_ylabel("mean success over all evaluations")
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
