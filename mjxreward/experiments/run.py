"""Running an experiment: every cell of a spec's grid trained (in worker processes when
``workers > 1``), resumable, with provenance; then the report.

Cells whose folder holds a ``DONE`` marker are not trained again; a cell interrupted
mid-way resumes from its last checkpoint. ``provenance.json`` records, per part of a run
that was resumed, the command, the machine, the versions and the git revision.
"""

from __future__ import annotations

import json
import os
import pathlib
import signal
import threading
import time
from typing import Callable, Mapping, Sequence

from mjxreward.experiments.cells import merge_extensions, plan_extension, plan_longer_budget
from mjxreward.experiments.populations import group_populations, split_populations
from mjxreward.experiments.report import rebuild_report, write_report
from mjxreward.experiments.spec import (DONE, ExperimentSpec, available_algorithms, cell_config,
                                        cell_name, load_spec, read_cell_run)
from mjxreward.runner.loop import train
from mjxreward.runner.rundir import command_line, git_revision, machine, versions
from mjxreward.runner.signals import SignalGuard, defer_stop_signals, stop_requested


class CellInterrupted(RuntimeError):
    """A cell's training stopped on SIGINT/SIGTERM (checkpointed, not done).

    Attributes:
      signum: the signal's number (``signal.SIGINT`` when not known).
    """

    def __init__(self, message: str, signum: int = signal.SIGINT):
        super().__init__(message)
        self.signum = int(signum)

    def __reduce__(self):  # crosses the process boundary from a cell worker intact
        return type(self), (str(self), self.signum)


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
        settings = spec.cell_settings(scale, cell)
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
        todo.append((tag, cell, settings, run_dir))
    todo = group_populations(spec, todo, out, log)
    failed = []
    started = time.time()

    revision = git_revision()  # the code this part starts with
    trained = [ex[1] for ex in todo]
    # Recorded before training, so a part that is killed still appears (as "killed").
    write_provenance(out, spec, scale, cells, trained, started, None, workers, command, revision)
    try:
        if workers == 1:
            _run_serial(todo, train_cell, log)
        else:
            failed = _run_parallel(todo, train_cell, log, workers)
    except CellInterrupted:
        # A deliberate stop: the part's end is known, unlike a kill's.
        write_provenance(out, spec, scale, cells, trained, started, time.time(),
                         workers, command, revision, status="stopped")
        raise
    for name in split_populations(spec, scale, out):
        log(f"{name}: written from its population's run")
    for cell in cells:
        added = merge_extensions(out / "cells" / cell_name(cell))
        if added:
            log(f"{cell_name(cell)}: {added} new seed(s) merged")
    write_provenance(out, spec, scale, cells, trained, started, time.time(),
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


def rebuild(spec: ExperimentSpec, out: str | pathlib.Path, scale: str | None = None,
            command: str | None = None) -> pathlib.Path:
    """Rebuilds ``report.md`` and the figures of ``out`` (a run's ``--out`` or a published
    folder such as ``results/table5``) from its ``curves.csv`` with today's statistics,
    training nothing, and records the rebuild (date, command, git revision, versions) under
    ``"rebuilds"`` in its ``provenance.json``. The scale is the provenance's, else ``scale``.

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
    report = rebuild_report(spec, scale, out)
    if prov is not None:
        prov.setdefault("rebuilds", []).append({
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "command": command or command_line(), "git": git_revision(), "versions": versions()})
        path.write_text(json.dumps(prov, indent=2) + "\n")
    return report


def _last_write(run_dir: pathlib.Path, since: float) -> float | None:
    """The newest modification time at or after ``since`` of the files in a cell folder."""
    times = [p.stat().st_mtime for p in run_dir.rglob("*") if p.is_file()]
    times = [t for t in times if t >= since]
    return max(times) if times else None


def write_provenance(out: pathlib.Path, spec: ExperimentSpec, scale: str,
                     cells: Sequence[Mapping], trained: Sequence[Mapping], started: float,
                     finished: float | None, workers: int, command: str | None = None,
                     git: dict | None = None, status: str = "finished") -> pathlib.Path:
    """Adds this invocation as a part to ``out/provenance.json``: command, dates, wall time,
    git revision (at the part's start), package versions, machine, and every cell's seeds,
    budget, training seconds and the git revision it was started with (its config.json).
    A table run in parts (killed and resumed, or several sittings) lists each part.

    Called with ``finished=None`` when a part starts (``status`` "running") and again when
    it ends (``status``: "finished", or "stopped" when a signal stopped it). A part still
    "running" when a later one starts was killed: it becomes "killed", its end estimated
    by the last file its cells wrote (``wall_seconds_estimated``), its ``cells_trained``
    the cells it wrote to. A cell's
    ``train_seconds`` is its own clock (the last evaluation's ``wall_time``, carried
    across resumes by the checkpoints), so it counts every part, killed ones too."""
    import datetime

    path = out / "provenance.json"
    try:
        prev = json.loads(path.read_text())
    except (OSError, ValueError):
        prev = {}
    iso = lambda t: datetime.datetime.fromtimestamp(t, datetime.timezone.utc).isoformat(  # noqa: E731
        timespec="seconds")
    part_id = f"{started:.6f}-{os.getpid()}"
    parts = []
    for old in prev.get("parts", []):
        if old.get("status") == "running" and old.get("id") == part_id:
            continue  # this part's own start record, replaced below
        if old.get("status") == "running":
            t0 = datetime.datetime.fromisoformat(old["started"]).timestamp()
            wrote = {c: _last_write(out / "cells" / c, t0) for c in old["cells_trained"]}
            wrote = {c: t for c, t in wrote.items() if t is not None}
            end = max(wrote.values(), default=t0)
            old = {**old, "status": "killed", "finished": iso(end), "wall_seconds": round(end - t0, 1),
                   "wall_seconds_estimated": True, "cells_trained": sorted(wrote)}
        parts.append(old)
    names = [cell_name(c) for c in trained]
    if status == "stopped":  # the cells it reached, not the ones it would have trained
        names = [c for c in names if _last_write(out / "cells" / c, started) is not None]
    part = {"id": part_id, "command": command or command_line(),
            "status": "running" if finished is None else status,
            "started": iso(started), "finished": None if finished is None else iso(finished),
            "wall_seconds": None if finished is None else round(finished - started, 1),
            "workers": workers,
            "cells_trained": names, "git": git or git_revision(),
            "versions": versions(), "machine": machine()}
    parts.append(part)
    budgets = {}
    for c in cells:
        run = read_cell_run(out / "cells" / cell_name(c))
        if run is not None:
            budgets[cell_name(c)] = {
                "seeds": run.seeds, "num_envs": run.num_envs, "env_steps_per_seed": run.budget,
                "train_seconds": run.train_seconds, "done": run.done, "git": run.git,
                **({"source": run.source} if run.source is not None else {}),
                **({"config": run.config} if run.config is not None else {})}
    ended = [p for p in parts if p["wall_seconds"] is not None]
    doc = {"experiment": spec.name, "scale": scale, "parts": parts,
           "wall_seconds_total": round(sum(p["wall_seconds"] for p in ended), 1),
           # Trained in parts: more than one invocation trained cells (a rerun that only
           # rebuilds the report adds a part that trained none).
           "in_parts": sum(1 for p in parts if p["cells_trained"]) > 1, "cells": budgets}
    path.write_text(json.dumps(doc, indent=2) + "\n")
    return path


def _refuse_if_stopping(run_dir: pathlib.Path) -> None:
    """Raises :class:`CellInterrupted` (the cell not started) once this process has been
    asked to stop."""
    asked = stop_requested()
    if asked is not None:
        raise CellInterrupted(f"{run_dir.name} not started: the experiment received {asked}",
                              getattr(signal, asked))


def _run_serial(todo, train_cell, log) -> None:
    """Trains ``todo`` here, one after another. A stop signal is kept while a cell sets up
    or compiles (it stops at its first iteration) and between cells (none starts after).

    Raises:
      CellInterrupted: a stop signal arrived; the running cell was checkpointed.
    """
    undo = defer_stop_signals()
    try:
        for tag, cell, settings, run_dir in todo:
            _refuse_if_stopping(run_dir)
            log(f"{tag}: training")
            train_cell(cell, settings, run_dir)
            (run_dir / DONE).write_text("ok\n")
    finally:
        undo()


# Set while a worker process trains a cell (the parent watchdog waits for it to clear).
_IN_CELL = threading.Event()


def _worker_init(counter, n_workers: int) -> None:
    """Runs first in each worker process: stop signals become a stop request
    (:func:`~mjxreward.runner.signals.defer_stop_signals`), a watchdog stops the worker if
    the experiment's process dies, and each worker is pinned to its own core when there
    is one core per worker."""
    defer_stop_signals()
    parent = os.getppid()

    def watch() -> None:  # an orphaned worker would train on for hours, unseen
        while os.getppid() == parent:
            time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGTERM)  # the running cell checkpoints and returns
        while _IN_CELL.is_set():
            time.sleep(0.2)
        # Nobody is left to hand this worker another cell, but its pool queue would wait.
        os._exit(128 + signal.SIGTERM)

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()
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
    writes to them directly. A worker asked to stop starts no further cell.
    """
    import sys

    _refuse_if_stopping(run_dir)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with open(run_dir / "train.log", "a") as f:
        os.dup2(f.fileno(), 1)
        os.dup2(f.fileno(), 2)
        _IN_CELL.set()
        try:
            train_cell(cell, settings, run_dir)
        finally:
            _IN_CELL.clear()
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


class _ForwardStop(SignalGuard):
    """While open (main thread), SIGINT/SIGTERM to the experiment's process are noted and
    passed on to its worker processes, which checkpoint their cells and stop, instead of
    killing this process and leaving them training, orphaned."""

    def _note(self, signum, frame):
        import multiprocessing as mp

        super()._note(signum, frame)
        for child in mp.active_children():
            try:
                os.kill(child.pid, signum)
            except ProcessLookupError:
                pass


def _run_parallel(todo, train_cell, log, workers: int) -> list[str]:
    """Trains ``todo`` in ``workers`` processes; returns the failed cells' descriptions.

    Raises:
      CellInterrupted: a stop signal arrived; the running cells were checkpointed, the
        others not started.
    """
    import concurrent.futures as cf
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    counter = ctx.Value("i", 0)
    failed, stopped, signums = [], [], []
    with _ForwardStop() as stop, cf.ProcessPoolExecutor(
            max_workers=min(workers, max(len(todo), 1)), mp_context=ctx,
            initializer=_worker_init, initargs=(counter, workers)) as pool:
        futures = {}
        for tag, cell, settings, run_dir in todo:
            log(f"{tag}: queued (log: {run_dir / 'train.log'})")
            futures[pool.submit(_train_logged, train_cell, cell, settings, run_dir)] = (tag, run_dir)
        announced = False
        for fut in cf.as_completed(futures):
            if stop.received is not None and not announced:  # logged here, not in the handler
                announced = True
                log(f"received {signal.Signals(stop.received).name}: the running cells checkpoint "
                    "and stop, no further cell starts; rerun the experiment to resume")
                for other in futures:
                    other.cancel()  # not yet handed to a worker: never starts
            tag, run_dir = futures[fut]
            try:
                fut.result()
            except (CellInterrupted, cf.CancelledError) as e:
                stopped.append(tag)
                signums.append(getattr(e, "signum", stop.received))
                log(f"{tag}: stopped ({str(e) or 'not started'})")
                continue
            except Exception as e:  # noqa: BLE001  (reported, the other cells go on)
                failed.append(f"{tag}: {type(e).__name__}: {e}")
                log(f"{tag}: FAILED ({type(e).__name__}: {e})")
                continue
            (run_dir / DONE).write_text("ok\n")
            log(f"{tag}: done")
    if stop.received is not None or stopped:  # a signal to the parent, or to a worker alone
        signum = next(s for s in (stop.received, *signums, signal.SIGINT) if s is not None)
        raise CellInterrupted(f"stopped by {signal.Signals(signum).name}: {len(stopped)} cell(s) "
                              f"checkpointed or not started ({len(failed)} failed); rerun the "
                              "experiment to resume", signum)
    return failed
