"""What a cell's run directory records about its training: :class:`CellRun`, read by
:func:`read_cell_run` from its ``config.json`` and its last evaluation row. Re-exported by
:mod:`mjxreward.experiments.spec`.
"""

from __future__ import annotations

import pathlib
from typing import Any, NamedTuple

#: The marker file of a finished cell.
DONE = "DONE"


class CellRun(NamedTuple):
    """What a cell's run directory records about its training (its ``config.json`` and
    the clock of its last evaluation row).

    Attributes:
      seeds: seeds trained side by side.
      num_envs: environments per seed.
      steps_per_iteration: env steps per seed per training iteration.
      budget: env steps per seed the cell trains to (whole iterations).
      train_seconds: the cell's own clock at its last evaluation (s; carried across
        resumes), ``None`` before its first.
      timed_steps: env steps per seed at that evaluation (0 before the first).
      done: whether the cell is marked finished (:data:`DONE`).
      git: the git revision the cell was started with (``None`` when unknown).
      source: where a cell not trained in this folder came from (``config.json``'s
        ``shared_from`` or ``imported_from``), else ``None``.
      config: the cell's ``TrainConfig`` as a dict (``None`` when not recorded).
      train_cpu_seconds: CPU seconds (all threads) at the last evaluation, carried across
        resumes like ``train_seconds`` but not counting time stopped or waiting; ``None``
        where the run did not record them.
      seconds_per_step: its steady pace, wall seconds per env step per seed, compiling and
        pauses left out (:attr:`mjxreward.runner.rundir.RunRecord.seconds_per_step`).
      extensions: for a cell extended by new seeds, each merged extension folder's name
        and the git revision it was started with (``git`` is the first part's only).
    """

    seeds: int
    num_envs: int
    steps_per_iteration: int
    budget: int
    train_seconds: float | None
    timed_steps: int
    done: bool
    git: dict | None
    source: Any = None
    config: dict | None = None
    train_cpu_seconds: float | None = None
    seconds_per_step: float | None = None
    extensions: dict | None = None


def read_cell_run(run_dir: pathlib.Path) -> CellRun | None:
    """The :class:`CellRun` of ``run_dir``, or ``None`` before its ``config.json`` exists
    (or when that file cannot be read).

    >>> import pathlib, tempfile
    >>> read_cell_run(pathlib.Path(tempfile.mkdtemp())) is None
    True
    """
    from mjxreward.runner.rundir import read_run

    run = read_run(run_dir)
    conf = run.conf
    try:
        seeds, num_envs = int(conf["config"]["seeds"]), int(conf["config"]["num_envs"])
        per_iteration = int(conf["steps_per_iteration"])
        budget = int(conf["iterations"]) * per_iteration
    except (ValueError, KeyError, TypeError):
        return None
    return CellRun(seeds=seeds, num_envs=num_envs, steps_per_iteration=per_iteration,
                   budget=budget, train_seconds=run.train_seconds, timed_steps=run.timed_steps,
                   done=(run_dir / DONE).exists(), git=conf.get("git"),
                   source=conf.get("shared_from") or conf.get("imported_from"),
                   config=conf["config"] if isinstance(conf["config"], dict) else None,
                   train_cpu_seconds=run.train_cpu_seconds, seconds_per_step=run.seconds_per_step,
                   extensions=conf.get("extension_git"))
