"""Where an experiment's cells train: the executors.

An executor takes the cells an experiment still has to train (:class:`Task`) and trains
them, each as one unit of work, returning the cells that failed; a stop signal makes it
raise :class:`CellInterrupted` once the running cells are checkpointed. The runner
(:mod:`mjxreward.experiments.run`) decides what to train, skips finished cells, merges
extensions and writes the provenance and the report, the same for every executor.

* :class:`LocalExecutor`: this process (``workers=1``) or worker processes of its own,
  pinned to this machine's cores (the default);
* :class:`~mjxreward.cluster.RayExecutor` and
  :class:`~mjxreward.cluster.SlurmExecutor` (``mjxreward.cluster``):
  one task per cell on a Ray cluster, or one SLURM job per cell through submitit.
"""

from __future__ import annotations

import abc
import os
import pathlib
import signal
import threading
import time
from typing import Callable, Mapping, NamedTuple, Sequence

from mjxreward.experiments.spec import DONE
from mjxreward.runner.signals import SignalGuard, defer_stop_signals, stop_requested

TrainCell = Callable[[Mapping, Mapping, pathlib.Path], None]
# A cell's record of the tasks that trained it on a cluster (mjxreward.cluster).
ATTEMPTS = "attempts.jsonl"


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


class Task(NamedTuple):
    """One cell to train.

    Attributes:
      tag: how the log names it (``"[2/5] scene-B_reward-sa_algorithm-ppo"``).
      cell: the grid point (``{"scene": "B", "reward": "sa", "algorithm": "ppo"}``).
      settings: the scale's settings for it (seeds, timesteps, ...).
      run_dir: its folder (``out/cells/NAME``).
    """

    tag: str
    cell: Mapping
    settings: Mapping
    run_dir: pathlib.Path


class Executor(abc.ABC):
    """Trains an experiment's cells; the runner's one dependency on where they run.

    Subclasses set ``name`` and implement :meth:`run`. A finished cell gets its ``DONE``
    marker from the executor (a cluster task writes it itself, on the shared storage), so a
    cell the experiment's process did not see finish is still skipped by a rerun.
    """

    name: str = "executor"

    @abc.abstractmethod
    def run(self, tasks: Sequence[Task], train_cell: TrainCell, log: Callable[[str], None],
            out: pathlib.Path, part: str) -> list[str]:
        """Trains ``tasks``; returns the failed cells' descriptions.

        Args:
          tasks: the cells to train, in order.
          train_cell: ``(cell, settings, run_dir) -> None``.
          log: where progress lines go.
          out: the experiment's folder.
          part: this invocation's id (the provenance's part id).

        Raises:
          CellInterrupted: a stop signal arrived; the running cells were checkpointed and
            no further cell started.
        """

    def describe(self) -> dict:
        """What provenance records of the executor: ``{"name": ..., ...}``."""
        return {"name": self.name}

    @property
    def workers(self) -> int:
        """Cells trained at a time, as ``--status`` estimates it (1 unless known)."""
        return 1


class LocalExecutor(Executor):
    """This machine: one cell after another in this process (``workers=1``), or
    ``workers`` spawned processes, each pinned to its share of the cores.

    Args:
      workers: cells trained at a time (>= 1).

    >>> LocalExecutor(workers=2).describe()
    {'name': 'local', 'workers': 2}
    """

    name = "local"

    def __init__(self, workers: int = 1):
        if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        self._workers = workers

    @property
    def workers(self) -> int:
        return self._workers

    def describe(self) -> dict:
        return {"name": self.name, "workers": self._workers}

    def run(self, tasks, train_cell, log, out, part) -> list[str]:
        todo = [tuple(t) for t in tasks]
        if self._workers == 1:
            _run_serial(todo, train_cell, log)
            return []
        return _run_parallel(todo, train_cell, log, self._workers)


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


def train_logged(train_cell, cell, settings, run_dir: pathlib.Path) -> None:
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
            futures[pool.submit(train_logged, train_cell, cell, settings, run_dir)] = (tag, run_dir)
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
