"""Where an experiment stands, running or stopped: each cell done, part-way or not started,
and the training time left, estimated from the rates its own cells measured: a done cell's
whole clock (compiling included, as a cell still to start will pay it), else a part-way
cell's steady pace between evaluations (so a pause, e.g. SIGSTOP, or a resume's compile
does not inflate the estimate).

Reads only what the runner writes (``DONE``, ``config.json``, ``metrics.jsonl``,
``train.log``, the checkpoint folders) and trains nothing, so it is safe beside a running
experiment.
"""

from __future__ import annotations

import pathlib
import statistics
from typing import Mapping, NamedTuple, Sequence

from mjxreward.experiments.experiment import Experiment
from mjxreward.experiments.spec import DONE, ExperimentSpec, cell_config, cell_name, read_cell_run


class CellProgress(NamedTuple):
    """One cell of an experiment.

    Attributes:
      name: the cell's folder name (:func:`~mjxreward.experiments.cell_name`).
      algorithm: its algorithm.
      state: ``"done"``, ``"part-way"`` (started, possibly running now) or
        ``"not started"``.
      seeds: seeds trained together in the cell.
      budget: env steps per seed the cell trains to.
      resumable: env steps per seed a rerun resumes from (its latest checkpoint; the
        budget when done, 0 before the first checkpoint).
      train_seconds: the cell's own clock at its last evaluation (``None``: none yet).
      remaining_seconds: estimated training seconds still to go on one worker (0 when
        done, ``None`` when no cell of its algorithm has measured a rate yet).
    """

    name: str
    algorithm: str
    state: str
    seeds: int
    budget: int
    resumable: int
    train_seconds: float | None
    remaining_seconds: float | None


def _latest_checkpoint(run_dir: pathlib.Path) -> int:
    from mjxreward.runner.rundir import checkpoint_steps

    return max(checkpoint_steps(run_dir), default=0)


def _pace(run) -> float | None:
    """Seconds per env step per seed at a run's steady pace (``None``: unknown yet)."""
    return None if run is None or run.seconds_per_step is None else run.seconds_per_step / run.seeds


def _measure(cell: Mapping, settings: Mapping, run_dir: pathlib.Path) -> dict:
    """What the folder says: state, seeds, budget, resumable steps, clock, steps timed."""
    seeds, budget = int(settings.get("seeds", 1)), int(settings.get("timesteps", 0))
    try:  # the budget the cell will train to: whole iterations
        cfg = cell_config(cell, settings)
        seeds, budget = cfg.seeds, cfg.iterations * cfg.steps_per_iteration
    except (ValueError, TypeError):
        pass
    want_seeds, want_budget = seeds, budget
    run = read_cell_run(run_dir)
    pace = _pace(run)
    if run is not None:
        seeds, budget = run.seeds, run.budget
    done = (run_dir / DONE).exists()
    if done:
        resumable = budget
    else:
        resumable = _latest_checkpoint(run_dir) * run.steps_per_iteration if run else 0
    if done and run is not None and (want_seeds > seeds or want_budget > budget):
        # A finished cell the scale now asks more of: it trains the new seeds in an
        # extension folder (cells.plan_extension), or resumes for the longer budget.
        if want_seeds > seeds:
            ext = run_dir / f"extend-seeds-{seeds}-{want_seeds}"
            done = (ext / DONE).exists()  # trained; merged when the experiment ends
            part = read_cell_run(ext)
            if done:
                seeds = want_seeds
            else:
                resumable = _latest_checkpoint(ext) * part.steps_per_iteration if part else 0
                seeds = want_seeds - seeds
                pace = _pace(part)
        else:
            done, budget = False, want_budget
    timed = run is not None and run.train_seconds is not None
    # A worker opens train.log as it starts a cell; a serial run makes checkpoints/ first.
    started = timed or resumable or any((run_dir / f).exists() for f in ("train.log", "checkpoints"))
    state = "done" if done else "part-way" if started else "not started"
    return {"state": state, "seeds": seeds, "budget": budget, "resumable": resumable,
            "train_seconds": run.train_seconds if run else None,
            "timed_steps": run.timed_steps if run else 0,
            "pace": pace}


def _rates(measured: Sequence[tuple[str, dict]]) -> dict[str, float]:
    """Seconds per env step per seed, per algorithm: the median over its done cells (their
    clocks include compiling), else over its part-way cells: each one's steady pace where it
    has timed enough evaluations (``CellRun.seconds_per_step``), else its clock so far."""
    rates = {}
    for want in ("done", "part-way"):
        found: dict[str, list[float]] = {}
        for algo, m in measured:
            if m["state"] != want:
                continue
            if want == "part-way" and m["pace"] is not None:
                found.setdefault(algo, []).append(m["pace"])
            elif m["train_seconds"] and m["timed_steps"]:
                found.setdefault(algo, []).append(m["train_seconds"] / (m["seeds"] * m["timed_steps"]))
        for algo, values in found.items():
            rates.setdefault(algo, statistics.median(values))
    return rates


def experiment_progress(spec: ExperimentSpec, scale: str, out: str | pathlib.Path) -> list[CellProgress]:
    """Every cell of ``spec`` at ``scale`` in the experiment folder ``out``, in grid order.

    Args:
      spec: the experiment's spec (:func:`~mjxreward.experiments.load_spec`).
      scale: the scale it runs at (its budgets and seeds, for cells not started yet).
      out: the folder given to ``run_experiment`` / ``mjxreward experiment --out``.

    Returns:
      One :class:`CellProgress` per cell.

    Raises:
      ValueError: an unknown scale.

    >>> import pathlib, tempfile
    >>> from mjxreward.experiments import load_spec
    >>> rows = experiment_progress(load_spec("table5"), "smoke", tempfile.mkdtemp())
    >>> len(rows), rows[0].state, rows[0].remaining_seconds
    (8, 'not started', None)
    """
    exp = Experiment.of(spec, scale, out)
    cells = spec.cells()
    measured = [(c["algorithm"], _measure(c, exp.cell_settings(c), exp.cell_dir(c))) for c in cells]
    rates = _rates(measured)
    result = []
    for cell, (algo, m) in zip(cells, measured):
        rate = rates.get(algo)
        left = 0.0 if m["state"] == "done" else (
            None if rate is None else rate * m["seeds"] * max(m["budget"] - m["resumable"], 0))
        result.append(CellProgress(cell_name(cell), algo, m["state"], m["seeds"], m["budget"],
                                   m["resumable"], m["train_seconds"], left))
    return result


def _hours(seconds: float) -> str:
    minutes = round(seconds / 60)
    return f"{minutes // 60} h {minutes % 60:02d} min" if minutes >= 60 else f"{minutes} min"


def format_progress(rows: Sequence[CellProgress], workers: int = 1) -> str:
    """A plain-text table of :func:`experiment_progress`, with the totals and the wall
    time left at ``workers`` cells at a time (one core each), an estimate.

    >>> row = CellProgress("c", "ppo", "part-way", 2, 1000, 400, 30.0, 45.0)
    >>> print(format_progress([row]).splitlines()[-1])
    0/1 done, 1 part-way, 0 not started; left: about 1 min of training, 1 min of wall time with 1 worker(s)
    """
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    lines = ["| cell | algorithm | state | seeds | resumes from / budget (env steps per seed) "
             "| clock | left (est.) |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        clock = "–" if r.train_seconds is None else _hours(r.train_seconds)
        left = "unknown" if r.remaining_seconds is None else _hours(r.remaining_seconds)
        lines.append(f"| {r.name} | {r.algorithm} | {r.state} | {r.seeds} | {r.resumable:,} / "
                     f"{r.budget:,} | {clock} | {left} |")
    count = {s: sum(r.state == s for r in rows) for s in ("done", "part-way", "not started")}
    known = [r.remaining_seconds for r in rows if r.remaining_seconds is not None]
    unknown = len(rows) - len(known)
    total = sum(known)
    # Cells are whole jobs: with fewer cells left than workers, the longest one bounds it.
    wall = max(total / max(min(workers, len(rows) - count["done"]), 1), max(known, default=0.0))
    tail = (f"{count['done']}/{len(rows)} done, {count['part-way']} part-way, "
            f"{count['not started']} not started; left: about {_hours(total)} of training, "
            f"{_hours(wall)} of wall time with {workers} worker(s)")
    if unknown:
        tail += f" (plus {unknown} cell(s) of an algorithm not yet timed)"
    return "\n".join(lines + ["", tail])
