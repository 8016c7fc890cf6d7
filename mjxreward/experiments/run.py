"""Running an experiment: every cell of a spec's grid trained (in worker processes when
``workers > 1``), resumable, with provenance; then the report.

Cells whose folder holds a ``DONE`` marker are not trained again; a cell interrupted
mid-way resumes from its last checkpoint. ``provenance.json`` records, per part of a run
that was resumed, the command, the machine, the versions, the git revision, whether the
tree was clean (``tree_clean``: no tracked file changed, no untracked file that git does
not ignore) and the sha256 of the spec's file (``spec_sha256``). :func:`publish` refuses a
run any part of which was made from a tree that was not clean.
"""

from __future__ import annotations

import json
import os
import pathlib
import signal
import time
from typing import Callable, Mapping, Sequence

from mjxreward.experiments.cells import merge_extensions, plan_extension, plan_longer_budget
from mjxreward.experiments.experiment import Experiment, Part
from mjxreward.experiments.populations import group_populations, split_populations
from mjxreward.experiments.report import rebuild_report, write_report
from mjxreward.experiments.spec import (DONE, ExperimentSpec, available_algorithms, cell_config,
                                        cell_dir, cell_name, cells_dir, load_spec, read_cell_run)
from mjxreward.runner.loop import train
from mjxreward.runner.rundir import command_line, git_revision, machine, tree_clean, versions
from mjxreward.runner.signals import defer_stop_signals, stop_requested
from mjxreward.experiments.executors import CellInterrupted, Executor, LocalExecutor, Task
from mjxreward.experiments.heldout_scores import SET_DIRS, score_cell

__all__ = ["CellInterrupted", "PUBLISHED", "check_publishable", "default_train_cell", "publish",
           "rebuild", "run_experiment", "spec_hashes", "unclean_reason", "write_provenance"]


def default_train_cell(cell: Mapping, scale: Mapping, run_dir: pathlib.Path) -> None:
    """Trains one cell with :func:`mjxreward.train` (resuming if interrupted).

    Raises:
      CellInterrupted: a signal stopped the training; the cell is checkpointed but not
        done, so it must not be marked done (a rerun resumes it).
    """
    config = cell_config(cell, scale)
    resume = (run_dir / "config.json").exists()
    result = train(config, run_dir=str(run_dir), resume=resume)
    if result.interrupted:
        name = stop_requested()  # known where stop signals are deferred (always, when run here)
        raise CellInterrupted(f"{run_dir.name} stopped by {name or 'a signal'} at "
                              f"{result.env_steps:,} env steps per seed (checkpointed); rerun the "
                              "experiment to resume it", getattr(signal, name or "SIGINT"))


def run_experiment(
    spec: ExperimentSpec | str,
    scale: str = "smoke",
    out: str | pathlib.Path = "runs/experiment",
    train_cell: Callable[[Mapping, Mapping, pathlib.Path], None] = default_train_cell,
    log: Callable[[str], None] = print,
    workers: int = 1,
    command: str | None = None,
    executor: Executor | None = None,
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
      executor: where the cells train (default: :class:`LocalExecutor` with
        ``workers``); e.g. :class:`~mjxreward.cluster.RayExecutor` or
        :class:`~mjxreward.cluster.SlurmExecutor`. Skipping, resuming, the
        provenance and the report are the same on every executor.

    Returns:
      The path of ``report.md``.

    Raises:
      ValueError: ``workers < 1`` or an unknown scale.
      RuntimeError: a cell failed; the others still ran and were marked done, and the
        message names the failed cells (rerun to retry just those).
    """
    executor = executor if executor is not None else LocalExecutor(workers)
    exp = Experiment.of(spec, scale, out)  # an unknown scale fails before anything runs
    spec, out = exp.spec, exp.out
    spec.heldout_sets(scale)  # so does a held-out set the spec may not score on
    cells_dir(out).mkdir(parents=True, exist_ok=True)
    cells = spec.cells()
    algos = available_algorithms() if train_cell is default_train_cell else None
    todo = []
    for i, cell in enumerate(cells):
        run_dir = exp.cell_dir(cell)
        tag = f"[{i + 1}/{len(cells)}] {cell_name(cell)}"
        if algos is not None and cell["algorithm"] not in algos:
            log(f"{tag}: not run, algorithm {cell['algorithm']!r} is not available "
                f"(have {sorted(algos)})")
            continue
        settings = exp.cell_settings(cell)
        if (run_dir / DONE).exists() and plan_longer_budget(cell, settings, run_dir):
            (run_dir / DONE).unlink()  # resumes from its checkpoint to the new budget
            log(f"{tag}: resumes to a longer budget")
        if (run_dir / DONE).exists():
            plan = plan_extension(cell, settings, run_dir)
            if plan is None:
                log(f"{tag}: done earlier, skipped")
                continue
            # A finished cell the scale now gives more seeds: train only the new ones.
            settings, run_dir = plan
            tag = f"{tag} (new seeds: {run_dir.name})"
            if (run_dir / DONE).exists():
                continue  # trained, merged below
        if train_cell is default_train_cell:
            cell_config(cell, settings)  # a bad cell fails now, not hours in
        run_dir.mkdir(parents=True, exist_ok=True)
        todo.append(Task(tag, cell, settings, run_dir))
    todo = group_populations(exp, todo, log)
    failed = []
    # The code and the spec's file as they were when this part started.
    part = Part(started=time.time(), trained=[t[1] for t in todo], workers=executor.workers,
                command=command, git=git_revision(), executor=executor.describe(),
                spec_record=spec_hashes(spec))
    # Recorded before training, so a part that is killed still appears (as "killed").
    write_provenance(exp, cells, part)
    try:
        failed = executor.run([Task(*t) for t in todo], train_cell, log, out,
                              _part_id(part.started))
    except CellInterrupted:
        # A deliberate stop: the part's end is known, unlike a kill's.
        write_provenance(exp, cells, part, time.time(), status="stopped")
        raise
    for name in split_populations(exp):
        log(f"{name}: written from its population's run")
    for cell in cells:
        added = merge_extensions(exp.cell_dir(cell))
        if added:
            log(f"{cell_name(cell)}: {added} new seed(s) merged")
    n_heldout = spec.heldout_layouts(scale)
    if n_heldout is not None:
        try:
            _score_heldout(cells, out, n_heldout, log, spec.heldout_sets(scale))
        except CellInterrupted:
            write_provenance(exp, cells, part, time.time(), status="stopped")
            raise
    write_provenance(exp, cells, part, time.time())
    report = write_report(exp, cells)
    if failed:
        raise RuntimeError(f"{len(failed)} cell(s) failed (see their train.log; rerun to retry "
                           f"them): " + "; ".join(failed))
    return report


def _score_heldout(cells, out: pathlib.Path, n: int, log, sets: Sequence[str] = ("heldout",)) -> None:
    """Each finished cell's seeds on ``n`` layouts of each held-out set of ``sets``
    (``OUT/heldout/<cell>/``, ``OUT/heldout_fresh/<cell>/``); a cell that holds curves
    without checkpoints (imported or shared) is said and skipped.

    A stop signal (SIGINT/SIGTERM) lets the seed being scored finish (its JSON is then
    written), scores no other, and raises :class:`CellInterrupted`; a rerun scores the rest.
    """
    undo = defer_stop_signals()
    try:
        for cell in cells:
            name = cell_name(cell)
            run = read_cell_run(cell_dir(out, name))
            if run is None or not run.done:
                continue  # not trained to the end (failed or stopped): scored once it is
            if run.source is not None:
                log(f"{name}: no held-out score (curves from {run.source}, no trained policy here)")
                continue
            for layouts in sets:
                score_cell(cell_dir(out, name), out / SET_DIRS[layouts] / name, n, log,
                           stop=stop_requested, layouts=layouts)
                asked = stop_requested()
                if asked is not None:
                    raise CellInterrupted(f"held-out scoring stopped by {asked} (the seeds scored "
                                          "so far are kept); rerun the experiment to score the "
                                          "rest", getattr(signal, asked))
    finally:
        undo()


PUBLISHED = ("report.md", "curves.csv", "provenance.json")


def publish(out: str | pathlib.Path, dest: str | pathlib.Path) -> list[pathlib.Path]:
    """Copies what a reader needs of an experiment (``report.md``, ``curves.csv``,
    ``provenance.json``, the figures and the held-out scores of ``heldout/`` and
    ``heldout_fresh/``, not the cells' checkpoints) from ``out`` to ``dest`` (e.g.
    ``results/table5``), replacing what was there.

    Raises:
      FileNotFoundError: ``out`` holds no report yet.
      ValueError: a part of the run was made from a tree that was not clean
        (:func:`check_publishable`).
    """
    import shutil

    out, dest = pathlib.Path(out), pathlib.Path(dest)
    if not (out / "report.md").exists():
        raise FileNotFoundError(f"{out} holds no report.md to publish; run the experiment first")
    try:
        prov = json.loads((out / "provenance.json").read_text())
    except (OSError, ValueError):
        prov = {}
    check_publishable(prov, out)
    dest.mkdir(parents=True, exist_ok=True)
    for old in dest.glob("*.png"):
        old.unlink()
    files = [out / n for n in PUBLISHED if (out / n).exists()] + sorted(out.glob("*.png"))
    copied = [pathlib.Path(shutil.copy2(f, dest / f.name)) for f in files]
    for folder in SET_DIRS.values():
        for cell in sorted(p for p in (out / folder).glob("*") if p.is_dir()):
            to = dest / folder / cell.name
            shutil.rmtree(to, ignore_errors=True)
            to.mkdir(parents=True)
            copied += [pathlib.Path(shutil.copy2(f, to / f.name)) for f in sorted(cell.iterdir())
                       if f.suffix in (".json", ".png")]
    return copied


def check_publishable(prov: Mapping, where: str | os.PathLike = "the run") -> None:
    """Refuses to publish a run made, in any part, from a tree that was not clean (a tracked
    file changed, or an untracked file git does not ignore; :func:`~mjxreward.runner.rundir.tree_clean`),
    or whose cleanliness is unknown: what is published must be traceable to commits. Parts
    imported from a published folder (``imported_from``, by ``--import-from``) were judged
    when that folder was published and are not judged again.

    Raises:
      ValueError: such a part (the first is named), or a provenance without parts.

    >>> part = {"started": "2026-12-18T07:08:00+00:00", "git": {"revision": "9397a93", "dirty": True}}
    >>> check_publishable({"parts": [part]}, "runs/t5")
    Traceback (most recent call last):
    ValueError: cannot publish runs/t5: its part started 2026-12-18T07:08:00+00:00 ran from a tree that was not clean (git 9397a93, tracked files changed); commit first and run the experiment again into a fresh --out
    """
    parts = prov.get("parts") or []
    if not parts:
        raise ValueError(f"cannot publish {where}: its provenance.json records no part (was it "
                         "run with mjxreward experiment?)")
    for p in parts:
        if p.get("imported_from") is not None:
            continue
        git = p.get("git") or {}
        if p.get("tree_clean", tree_clean(git)) is not True:
            raise ValueError(f"cannot publish {where}: its part started {p.get('started')} ran "
                             f"from a tree that was not clean ({unclean_reason(git)}); commit "
                             "first and run the experiment again into a fresh --out")


def unclean_reason(git: Mapping | None) -> str:
    """What a :func:`~mjxreward.runner.rundir.git_revision` record says is not committed.

    >>> unclean_reason({"revision": "0123456789ab", "dirty": False, "untracked": True})
    'git 0123456, untracked files'
    >>> unclean_reason({"revision": None, "dirty": None})
    'git state unknown: not a git checkout'
    """
    git = git or {}
    if git.get("revision") is None or git.get("dirty") is None:
        return "git state unknown: not a git checkout"
    what = [w for w, flag in (("tracked files changed", git.get("dirty")),
                              ("untracked files", git.get("untracked"))) if flag]
    return f"git {git['revision'][:7]}, " + " and ".join(what or ["clean"])


def rebuild(spec: ExperimentSpec, out: str | pathlib.Path, scale: str | None = None,
            command: str | None = None, figures: bool = True) -> pathlib.Path:
    """Rebuilds ``report.md`` and the figures of ``out`` (a run's ``--out`` or a published
    folder such as ``results/table5``) from its ``curves.csv`` with today's statistics,
    training nothing, and records the rebuild (date, command, git revision, versions) under
    ``"rebuilds"`` in its ``provenance.json``. The scale is the provenance's, else ``scale``;
    the cells are the provenance's grid where it records one (a slice run with ``--only``).
    ``figures=False`` rewrites ``report.md`` alone, drawing nothing (it names the figures a
    full rebuild draws; those already in ``out`` stay as they are).

    Raises:
      FileNotFoundError: ``out`` has no ``curves.csv``.
    """
    import datetime

    out = pathlib.Path(out)
    if not (out / "curves.csv").exists():
        raise FileNotFoundError(f"{str(out)!r} holds no curves.csv to rebuild a report from")
    path = out / "provenance.json"
    try:
        prov = json.loads(path.read_text())
    except (OSError, ValueError):
        prov = None
    scale = (prov or {}).get("scale") or scale or "default"
    git = git_revision()  # before the rebuild writes its own figures into a tracked folder
    report = rebuild_report(Experiment(published_slice(spec, prov), scale, out), figures=figures)
    if prov is not None:
        prov.setdefault("rebuilds", []).append({
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "command": command or command_line(), "git": git, "versions": versions()})
        path.write_text(json.dumps(prov, indent=2) + "\n")
    return report


def published_slice(spec: ExperimentSpec, prov: Mapping | None) -> ExperimentSpec:
    """``spec`` over the grid that a folder's provenance records (a slice run with
    ``--only`` holds fewer cells than the spec's file); ``spec`` itself when the
    provenance records none (folders published before the grid was recorded).

    Raises:
      ValueError: the recorded grid names a key or value the spec's file no longer has.

    >>> spec = load_spec("table5")
    >>> [c["reward"] for c in published_slice(spec, {"grid": {"scene": ["A"], "reward": ["sa"]}}).cells()]
    ['sa']
    """
    grid = (prov or {}).get("grid")
    return spec.restrict(**grid) if grid else spec


def _attempts(run_dir: pathlib.Path) -> dict:
    """``{"attempts": [...]}``: the cluster tasks that trained the cell (none: ``{}``)."""
    from mjxreward.experiments.celltask import read_attempts
    from mjxreward.experiments.executors import ATTEMPTS

    return {"attempts": read_attempts(run_dir)} if (run_dir / ATTEMPTS).exists() else {}


def spec_hashes(spec: ExperimentSpec) -> dict:
    """The part's record of the spec it ran: ``spec_file`` (its path), ``spec_sha256`` (the
    sha256 of that file's bytes) and, for a spec that ``extends`` others,
    ``spec_extends_sha256`` (each base file's name and sha256, nearest first); ``{}`` for a
    spec built in memory.

    >>> import hashlib
    >>> rec = spec_hashes(load_spec("table5"))
    >>> rec["spec_sha256"] == hashlib.sha256(open(rec["spec_file"], "rb").read()).hexdigest()
    True
    >>> list(spec_hashes(load_spec("tuning_workspace_ramp_60m"))["spec_extends_sha256"])
    ['tuning_workspace_ramp.toml']
    """
    import hashlib

    if not spec.files:
        return {}
    sha = [hashlib.sha256(f.read_bytes()).hexdigest() for f in spec.files]
    rec = {"spec_file": str(spec.files[0]), "spec_sha256": sha[0]}
    if len(spec.files) > 1:
        rec["spec_extends_sha256"] = {f.name: h for f, h in zip(spec.files[1:], sha[1:])}
    return rec


def _part_id(started: float) -> str:
    """The id of the part this process started at ``started`` (provenance, stop files)."""
    return f"{started:.6f}-{os.getpid()}"


def _last_write(run_dir: pathlib.Path, since: float) -> float | None:
    """The newest modification time at or after ``since`` of the files in a cell folder."""
    times = [p.stat().st_mtime for p in run_dir.rglob("*") if p.is_file()]
    times = [t for t in times if t >= since]
    return max(times) if times else None


def write_provenance(exp: Experiment, cells: Sequence[Mapping], part: Part,
                     finished: float | None = None, status: str = "finished") -> pathlib.Path:
    """Adds the invocation ``part`` to ``exp.out / "provenance.json"``: command, dates, wall
    time, git revision and whether the tree was clean (``tree_clean``; both at the part's
    start), the spec's file and its sha256 (``part.spec_record``, taken at the part's start
    by :func:`spec_hashes`; hashed now when not given), package versions, machine, and every cell's seeds,
    budget, training seconds and the git revision it was started with (its config.json).
    A table run in parts (killed and resumed, or several sittings) lists each part.

    Called with ``finished=None`` when a part starts (``status`` "running") and again when
    it ends (``status``: "finished", or "stopped" when a signal stopped it). A part still
    "running" when a later one starts was killed: it becomes "killed", its end estimated
    by the last file its cells wrote (``wall_seconds_estimated``), its ``cells_trained``
    the cells it wrote to. A cell's
    ``train_seconds`` is its own clock (the last evaluation's ``wall_time``, carried
    across resumes by the checkpoints), so it counts every part, killed ones too; its
    ``train_cpu_seconds`` (the ``cpu_time``) is the same clock in CPU seconds of all
    threads, which leaves out time a part was stopped (SIGSTOP) or idle."""
    import datetime

    spec, scale, out = exp.spec, exp.scale, exp.out
    started, workers = part.started, part.workers
    path = out / "provenance.json"
    try:
        prev = json.loads(path.read_text())
    except (OSError, ValueError):
        prev = {}
    iso = lambda t: datetime.datetime.fromtimestamp(t, datetime.timezone.utc).isoformat(  # noqa: E731
        timespec="seconds")
    part_id = _part_id(started)
    parts = []
    for old in prev.get("parts", []):
        if old.get("status") == "running" and old.get("id") == part_id:
            continue  # this part's own start record, replaced below
        if old.get("status") == "running":
            t0 = datetime.datetime.fromisoformat(old["started"]).timestamp()
            wrote = {c: _last_write(cell_dir(out, c), t0) for c in old["cells_trained"]}
            wrote = {c: t for c, t in wrote.items() if t is not None}
            end = max(wrote.values(), default=t0)
            old = {**old, "status": "killed", "finished": iso(end), "wall_seconds": round(end - t0, 1),
                   "wall_seconds_estimated": True, "cells_trained": sorted(wrote)}
        parts.append(old)
    git = part.git or git_revision()
    names = [cell_name(c) for c in part.trained]
    if status == "stopped":  # the cells it reached, not the ones it would have trained
        names = [c for c in names if _last_write(cell_dir(out, c), started) is not None]
    record = {"id": part_id, "command": part.command or command_line(),
            "status": "running" if finished is None else status,
            "started": iso(started), "finished": None if finished is None else iso(finished),
            "wall_seconds": None if finished is None else round(finished - started, 1),
            "workers": workers, "executor": dict(part.executor or {"name": "local", "workers": workers}),
            "cells_trained": names, "git": git, "tree_clean": tree_clean(git),
            **dict(spec_hashes(spec) if part.spec_record is None else part.spec_record),
            "versions": versions(), "machine": machine()}
    parts.append(record)
    budgets = {}
    for c in cells:
        run = read_cell_run(exp.cell_dir(c))
        if run is not None:
            budgets[cell_name(c)] = {
                "seeds": run.seeds, "num_envs": run.num_envs, "env_steps_per_seed": run.budget,
                "train_seconds": run.train_seconds,
                **({"train_cpu_seconds": run.train_cpu_seconds}
                   if run.train_cpu_seconds is not None else {}),
                "done": run.done, "git": run.git,
                **({"source": run.source} if run.source is not None else {}),
                **({"extensions": run.extensions} if run.extensions else {}),
                **({"config": run.config} if run.config is not None else {}),
                **_attempts(exp.cell_dir(c))}
    ended = [p for p in parts if p["wall_seconds"] is not None]
    # The grid it ran (a slice, with --only, covers fewer cells than the spec's file), so
    # a rebuild of a published slice reports the same cells.
    doc = {"experiment": spec.name, "tuning": spec.tuning, "scale": scale,
           "grid": {k: list(v) for k, v in spec.grid.items()},
           "parts": parts,
           "wall_seconds_total": round(sum(p["wall_seconds"] for p in ended), 1),
           # Trained in parts: more than one invocation trained cells (a rerun that only
           # rebuilds the report adds a part that trained none).
           "in_parts": sum(1 for p in parts if p["cells_trained"]) > 1, "cells": budgets}
    path.write_text(json.dumps(doc, indent=2) + "\n")
    return path


def check_publish_tree(out: pathlib.Path, dest: pathlib.Path) -> None:
    """``--publish DEST`` refused up front, not after hours of training: from this tree
    when it is not clean, and for an ``out`` that a part from such a tree already wrote to.

    Raises:
      ValueError: naming what is not committed, or the unclean part (:func:`check_publishable`).
    """
    git = git_revision()
    if tree_clean(git) is not True:
        raise ValueError(f"--publish {str(dest)!r} is refused: this tree is not clean "
                         f"({unclean_reason(git)}); commit first (runs/ is ignored), or "
                         "run without --publish")
    try:
        prov = json.loads((out / "provenance.json").read_text())
    except (OSError, ValueError):
        return  # a new --out: this part is the first
    check_publishable(prov, out)
