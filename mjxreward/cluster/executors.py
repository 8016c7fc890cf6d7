"""Experiment grids on a cluster: one Ray task, or one SLURM job (through submitit), per cell.

The optional ``cluster`` extra's room, above :mod:`mjxreward.experiments`: the grids,
cells and this machine's workers are there; here are the executors that send cells to other
nodes (:class:`RayExecutor`, :class:`SlurmExecutor`), and :func:`executor_for`, which names
every executor, this machine's included.

The runner's guarantees hold here as on this machine's workers, because a cell's state
lives in its folder, not in the experiment's process:

* the experiment folder must be on storage every node sees (a network file system); every
  task checks it where it runs before it trains (:func:`check_shared_storage`), and the
  Ray executor sends one task to check it before any cell;
* a task writes its cell's ``DONE`` marker itself, so a finished cell is skipped by any
  later run, even one whose process never heard back from the task;
* a task resumes its cell from the last checkpoint (``config.json`` is there), so a task
  retried after its node died, or a rerun after a stop, loses at most one checkpoint
  interval;
* a stop signal to the experiment's process writes ``out/STOP``: every task watches for it,
  checkpoints its cell and returns, and no queued cell starts;
* each task appends its attempts to ``ATTEMPTS`` in the cell's folder (node, process,
  start, end, outcome, on the node's clock), which the provenance and the report read;
* a ``LEASE`` file in the cell's folder, refreshed while the task trains, keeps two tasks
  from training one cell: a retried task waits until its dead predecessor's lease is stale.

Ray and submitit are optional (``pip install -e ".[cluster]"``); this module imports them
only when an executor starts.
"""

from __future__ import annotations

import os
import pathlib
import signal
import time
from typing import Callable, Mapping, Sequence

from mjxreward.experiments.celltask import STOP, check_shared_storage, run_cell_task, token_path
from mjxreward.experiments.executors import CellInterrupted, Executor, LocalExecutor
from mjxreward.runner.signals import SignalGuard


class _StopFile(SignalGuard):
    """While open, a stop signal to the experiment's process writes ``out/STOP``, which
    every task of the experiment watches."""

    def __init__(self, out: pathlib.Path):
        super().__init__()
        self.out = out

    def _note(self, signum, frame):
        super()._note(signum, frame)
        (self.out / STOP).write_text(signal.Signals(signum).name + "\n")


class ClusterExecutor(Executor):
    """What the Ray and SLURM executors share: the storage check, the stop file, the
    bookkeeping of outcomes. Subclasses start the engine and submit and wait on tasks.

    Args:
      max_retries: times a cell whose task died (its node or process lost, not an error
        of the training itself) is started again, resuming from its checkpoint.
      gpus: GPUs per cell (0: one CPU each).
    """

    # Send one task that checks the storage before the cells (cheap on Ray; a SLURM job
    # would wait in the queue like a cell, so there each cell's task checks it first).
    probe_first = True

    def __init__(self, max_retries: int = 2, gpus: float = 0):
        if not isinstance(max_retries, int) or isinstance(max_retries, bool) or max_retries < 0:
            raise ValueError(f"max_retries must be an integer >= 0, got {max_retries!r}")
        if not isinstance(gpus, (int, float)) or isinstance(gpus, bool) or gpus < 0:
            raise ValueError(f"gpus per cell must be a number >= 0, got {gpus!r}")
        self.max_retries = max_retries
        self.gpus = gpus

    def describe(self) -> dict:
        return {"name": self.name, "max_retries": self.max_retries, "gpus_per_cell": self.gpus}

    # -- engine hooks -------------------------------------------------------------------
    def _start(self, out: pathlib.Path) -> None:
        """Connects to (or starts) the engine."""

    def _submit(self, fn: Callable, *args):
        """Submits ``fn(*args)`` as one task; returns a handle."""
        raise NotImplementedError

    def _wait(self, handles: Sequence, timeout: float) -> list:
        """The handles among ``handles`` that have finished (waiting up to ``timeout``)."""
        raise NotImplementedError

    def _result(self, handle):
        """The task's return value; raises its exception, or :class:`_Lost` when the
        task died without one (retried up to ``max_retries``)."""
        raise NotImplementedError

    def _cancel(self, handle) -> None:
        """Cancels a task not yet started (best effort)."""

    # -- the shared run -----------------------------------------------------------------
    def run(self, tasks, train_cell, log, out, part) -> list[str]:
        out = pathlib.Path(out).resolve()
        (out / STOP).unlink(missing_ok=True)  # an earlier stop's, not this part's
        token_path(out, part).write_text(part)
        try:
            self._start(out)
            if self.probe_first:
                log(f"{self.name}: checking that the cluster's nodes see {out}")
                self._result(self._submit(check_shared_storage, str(out), part))
            return self._run(tasks, train_cell, log, out, part)
        finally:
            token_path(out, part).unlink(missing_ok=True)

    def _run(self, tasks, train_cell, log, out, part) -> list[str]:
        failed, stopped = [], []
        tasks = [t._replace(run_dir=pathlib.Path(t.run_dir).resolve()) for t in tasks]
        with _StopFile(out) as stop:
            pending, tries = {}, {}
            for t in tasks:
                log(f"{t.tag}: submitted to {self.name} (log: {t.run_dir / 'train.log'})")
                pending[self._submit(run_cell_task, train_cell, t, str(out), part, self.name)] = t
                tries[t.tag] = 1
            announced = False
            while pending:
                if stop.received is not None and not announced:
                    announced = True
                    log(f"received {stop.name}: the running cells checkpoint and stop, no "
                        "further cell starts; rerun the experiment to resume")
                    for h in pending:
                        self._cancel(h)
                for h in self._wait(list(pending), timeout=1.0):
                    t = pending.pop(h)
                    try:
                        rec = self._result(h)
                    except CellInterrupted as e:
                        stopped.append(t.tag)
                        log(f"{t.tag}: stopped ({e})")
                    except _Lost as e:
                        if stop.received is None and tries[t.tag] <= self.max_retries:
                            tries[t.tag] += 1
                            log(f"{t.tag}: task lost ({e}); retry {tries[t.tag] - 1} of "
                                f"{self.max_retries}, resuming from its checkpoint")
                            pending[self._submit(run_cell_task, train_cell, t, str(out), part,
                                                 self.name)] = t
                        else:
                            failed.append(f"{t.tag}: task lost {tries[t.tag]} time(s): {e}")
                            log(f"{t.tag}: FAILED (task lost: {e})")
                    except Exception as e:  # noqa: BLE001  (reported, the other cells go on)
                        if stop.received is not None:
                            stopped.append(t.tag)
                            log(f"{t.tag}: stopped ({type(e).__name__})")
                            continue
                        failed.append(f"{t.tag}: {type(e).__name__}: {e}")
                        log(f"{t.tag}: FAILED ({type(e).__name__}: {e})")
                    else:
                        log(f"{t.tag}: done on {rec['node']}")
        if stop.received is not None or stopped:
            signum = stop.received or signal.SIGTERM
            raise CellInterrupted(f"stopped by {signal.Signals(signum).name}: {len(stopped)} "
                                  f"cell(s) checkpointed or not started ({len(failed)} failed); "
                                  "rerun the experiment to resume", signum)
        return failed


class _Lost(RuntimeError):
    """A task died without a result (its process or node was lost)."""


def _cause(e: BaseException) -> BaseException:
    """The exception a Ray task raised, unwrapped from Ray's error."""
    return getattr(e, "cause", None) or e


class RayExecutor(ClusterExecutor):
    """One Ray task per cell (``num_cpus=1``, or ``num_gpus=gpus``).

    Ray retries a task whose worker process or node died (``max_retries``), and the retry
    resumes the cell from its checkpoint; an error in the training is not retried.

    Args:
      address: the cluster to join (``"auto"``: the one ``ray start`` set up here;
        ``"ray://head:10001"``); ``None`` starts a local one (or uses the one this process
        already started with ``ray.init``).
      cpus: CPUs per cell.
      max_retries, gpus: see :class:`ClusterExecutor`.

    >>> RayExecutor(address="auto").describe()["name"]
    'ray'
    """

    name = "ray"

    def __init__(self, address: str | None = None, cpus: float = 1, max_retries: int = 2,
                 gpus: float = 0):
        super().__init__(max_retries, gpus)
        if not isinstance(cpus, (int, float)) or isinstance(cpus, bool) or cpus <= 0:
            raise ValueError(f"cpus per cell must be a number > 0, got {cpus!r}")
        self.address, self.cpus = address, cpus
        self._remote = None

    def describe(self) -> dict:
        return {**super().describe(), "address": self.address, "cpus_per_cell": self.cpus}

    def _start(self, out):
        try:
            import ray
        except ImportError as e:
            raise RuntimeError("the ray executor needs Ray: pip install -e '.[cluster]'") from e
        if not ray.is_initialized():
            if self.address is None:
                # Ray runs its workers at nice 15; on a machine of one's own the cells are
                # the work, so the instance started here runs them at normal priority.
                os.environ.setdefault("RAY_worker_niceness", "0")
            ray.init(address=self.address, include_dashboard=False, log_to_driver=False)
        self._ray = ray
        # A task that died is resubmitted here (not by Ray), so every retry is counted
        # and logged the same way on every executor.
        self._remote = ray.remote(num_cpus=self.cpus, num_gpus=self.gpus, max_retries=0)(_call)

    def _submit(self, fn, *args):
        return self._remote.remote(fn, *args)

    def _wait(self, handles, timeout):
        ready, _ = self._ray.wait(list(handles), num_returns=1, timeout=timeout)
        return ready

    def _result(self, handle):
        from ray.exceptions import (NodeDiedError, ObjectLostError, OwnerDiedError,
                                    RayTaskError, TaskCancelledError, WorkerCrashedError)
        try:
            return self._ray.get(handle)
        except RayTaskError as e:
            raise _cause(e) from None
        except TaskCancelledError as e:
            raise CellInterrupted("not started: cancelled", signal.SIGTERM) from e
        except (WorkerCrashedError, NodeDiedError, ObjectLostError, OwnerDiedError) as e:
            raise _Lost(f"{type(e).__name__}") from e

    def _cancel(self, handle):
        # Running tasks stop through out/STOP (they checkpoint); cancelling them here
        # would kill them mid-write. Queued ones Ray drops; a started one is unaffected.
        pass


def _call(fn, *args):
    return fn(*args)


class SlurmExecutor(ClusterExecutor):
    """One SLURM job per cell, through submitit (``cluster="local"`` runs them as
    processes of this machine, the same code path without a cluster: the tests use it).

    A job that ends without a result (its node failed, it was killed, it hit the time
    limit) is resubmitted up to ``max_retries`` times and resumes from its checkpoint.

    Args:
      folder: where submitit keeps each job's pickles and logs (default
        ``out/submitit``), on the shared storage.
      cluster: ``"slurm"``, or ``"local"``.
      partition: the SLURM partition (``None``: the cluster's default).
      time_min: each job's time limit in minutes (a job that hits it is resubmitted and
        resumes).
      cpus: CPUs per cell.
      slurm_options: further ``submitit`` parameters (e.g. ``{"slurm_account": "x"}``).
      max_retries, gpus: see :class:`ClusterExecutor`.

    >>> SlurmExecutor(partition="cpu").describe()["partition"]
    'cpu'
    """

    name = "slurm"
    probe_first = False

    def __init__(self, folder: str | pathlib.Path | None = None, cluster: str = "slurm",
                 partition: str | None = None, time_min: int = 24 * 60, cpus: int = 1,
                 max_retries: int = 2, gpus: int = 0, slurm_options: Mapping | None = None):
        super().__init__(max_retries, gpus)
        if cluster not in ("slurm", "local"):
            raise ValueError(f"cluster must be 'slurm' or 'local', got {cluster!r}")
        if not isinstance(time_min, int) or isinstance(time_min, bool) or time_min < 1:
            raise ValueError(f"time_min must be an integer >= 1 (minutes), got {time_min!r}")
        if not isinstance(cpus, int) or isinstance(cpus, bool) or cpus < 1:
            raise ValueError(f"cpus per cell must be an integer >= 1, got {cpus!r}")
        self.folder, self.cluster, self.partition = folder, cluster, partition
        self.time_min, self.cpus = time_min, cpus
        self.options = dict(slurm_options or {})

    def describe(self) -> dict:
        return {**super().describe(), "cluster": self.cluster, "partition": self.partition,
                "time_min": self.time_min, "cpus_per_cell": self.cpus, **self.options}

    def _start(self, out):
        try:
            import submitit
        except ImportError as e:
            raise RuntimeError("the slurm executor needs submitit: pip install -e '.[cluster]'") from e
        self._submitit = submitit
        self._ex = submitit.AutoExecutor(folder=str(self.folder or out / "submitit"),
                                         cluster=self.cluster)
        params = {"timeout_min": self.time_min, "cpus_per_task": self.cpus,
                  "name": out.name, **self.options}
        if self.gpus:
            params["gpus_per_node"] = int(self.gpus)
        if self.partition is not None and self.cluster == "slurm":
            params["slurm_partition"] = self.partition
        self._ex.update_parameters(**params)

    def _submit(self, fn, *args):
        job = self._ex.submit(fn, *args)
        if self.cluster == "local":
            # submitit waits up to 15 s for a lost job's result to appear on a slow network
            # file system; a local job's is written before its process exits.
            job._results_timeout_s = 0
        return job

    def _wait(self, handles, timeout):
        end = time.time() + timeout
        while True:
            ready = [h for h in handles if h.done()]
            if ready or time.time() >= end:
                return ready
            time.sleep(0.2)

    def _result(self, handle):
        from submitit.core.utils import FailedJobError, UncompletedJobError
        try:
            return handle.result()
        except UncompletedJobError as e:
            raise _Lost(str(e).splitlines()[0] if str(e) else "no result") from e
        except FailedJobError as e:
            err = handle.exception()
            # submitit re-raises the job's own exception when it can unpickle it
            if isinstance(err, BaseException) and not isinstance(err, FailedJobError):
                raise err from None
            text = str(e)
            if "CellInterrupted" in text:
                raise CellInterrupted(text.strip().splitlines()[-1], signal.SIGTERM) from None
            raise

    def _cancel(self, handle):
        if handle.state in ("PENDING", "QUEUED"):
            handle.cancel(check=False)


def executor_for(name: str, **options) -> Executor:
    """An executor by name: ``local``, ``ray`` or ``slurm``, with its options.

    >>> executor_for("local", workers=2).describe()
    {'name': 'local', 'workers': 2}
    >>> executor_for("mpi")
    Traceback (most recent call last):
    ...
    ValueError: unknown executor 'mpi'; have ['local', 'ray', 'slurm']
    """
    kinds = {"local": LocalExecutor, "ray": RayExecutor, "slurm": SlurmExecutor}
    if name not in kinds:
        raise ValueError(f"unknown executor {name!r}; have {sorted(kinds)}")
    return kinds[name](**options)


def executor_from_options(name: str, workers: int = 1, address: str | None = None,
                          max_retries: int = 2, gpus: float = 0, partition: str | None = None,
                          time_min: int = 24 * 60, cluster: str = "slurm") -> Executor:
    """The executor the command line's options name: each engine takes its own options.

    Raises:
      ValueError: a bad option, or ``workers`` other than 1 for a cluster executor.

    >>> executor_from_options("ray", workers=2)
    Traceback (most recent call last):
    ...
    ValueError: --workers 2 is for --executor local; ray runs one task per cell (size the cluster instead)
    """
    if name != "local" and workers != 1:
        raise ValueError(f"--workers {workers} is for --executor local; {name} runs one task "
                         "per cell (size the cluster instead)")
    options = {"local": dict(workers=workers),
               "ray": dict(address=address, max_retries=max_retries, gpus=gpus),
               "slurm": dict(cluster=cluster, partition=partition, time_min=time_min,
                             max_retries=max_retries, gpus=gpus)}
    if name not in options:
        return executor_for(name)  # the refusal names the executors there are
    return executor_for(name, **options[name])


__all__ = ["ClusterExecutor", "RayExecutor", "SlurmExecutor", "executor_for", "executor_from_options"]
