"""One cell's task on a cluster: where it runs, it checks the shared storage, takes the
cell's lease, trains (resuming), writes ``DONE`` and records the attempt. The executors of
:mod:`mjxreward.cluster` submit :func:`run_cell_task`; the runner's provenance
reads :func:`read_attempts`.

Files, all in the experiment folder on storage every node sees: ``out/STOP`` (written when
the experiment is asked to stop; every task watches for it), and per cell ``LEASE`` (the
training task's heartbeat) and ``attempts.jsonl`` (one line per start and per end).
"""

from __future__ import annotations

import datetime
import json
import os
import pathlib
import signal
import socket
import threading
import time
from typing import Mapping

from mjxreward.experiments.executors import ATTEMPTS, CellInterrupted, Task, TrainCell, train_logged
from mjxreward.experiments.spec import DONE
from mjxreward.runner.signals import defer_stop_signals

STOP = "STOP"
LEASE = "LEASE"
# A lease not refreshed for this long belongs to a task that is gone (its node died).
LEASE_TTL = 30.0
_HEARTBEAT = 5.0


class StorageError(RuntimeError):
    """The experiment folder is not visible where a cell would train."""


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def token_path(out: pathlib.Path, part: str) -> pathlib.Path:
    """The file by which part ``part`` of the experiment in ``out`` checks that its
    workers share ``out`` (:func:`check_shared_storage`).

    >>> token_path(pathlib.Path("runs/x"), "p1").as_posix()
    'runs/x/.storage-check-p1'
    """
    return out / f".storage-check-{part}"


def check_shared_storage(out: str | pathlib.Path, part: str) -> str:
    """Raises :class:`StorageError` unless the token the experiment's process wrote for
    ``part`` into ``out`` is readable here; returns this node's host name.

    Args:
      out: the experiment folder, as the experiment's process named it (absolute).
      part: the part id whose token to read.

    >>> import tempfile
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = token_path(d, "p1").write_text("p1")
    >>> check_shared_storage(d, "p1") == socket.gethostname()
    True
    >>> check_shared_storage(d, "p2")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    mjxreward.experiments.celltask.StorageError: the experiment folder ... is not visible on node ...: put --out on storage every node mounts at the same path (a network file system)
    """
    node = socket.gethostname()
    try:
        ok = token_path(pathlib.Path(out), part).read_text() == part
    except OSError:
        ok = False
    if not ok:
        raise StorageError(f"the experiment folder {str(out)!r} is not visible on node {node!r}: "
                           "put --out on storage every node mounts at the same path (a network "
                           "file system)")
    return node


def _append(path: pathlib.Path, row: Mapping) -> None:
    with open(path, "a") as f:  # one short line per write: whole on a network file system
        f.write(json.dumps(dict(row)) + "\n")


def read_lease(run_dir: pathlib.Path) -> dict | None:
    """The lease a worker holds on the cell ``run_dir`` (``node``, ``pid``, ``heartbeat``:
    the time it last renewed it), or ``None`` when there is none or it cannot be read.

    >>> import tempfile
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> read_lease(d) is None
    True
    >>> write_lease(d, "node-1", 42)
    >>> {k: read_lease(d)[k] for k in ("node", "pid")}
    {'node': 'node-1', 'pid': 42}
    """
    try:
        return json.loads((run_dir / LEASE).read_text())
    except (OSError, ValueError):
        return None


def _lease_is_live(lease: Mapping, node: str, ttl: float) -> bool:
    """Whether another task still holds the cell: its heartbeat is fresh, and (on this
    node, where it can be checked) its process is alive."""
    if lease.get("node") == node:
        try:
            os.kill(int(lease["pid"]), 0)
        except (ProcessLookupError, KeyError, ValueError):
            return False
        except PermissionError:
            pass
    return time.time() - float(lease.get("heartbeat", 0.0)) < ttl


def take_lease(run_dir: pathlib.Path, node: str, pid: int, ttl: float = LEASE_TTL,
               poll: float = 1.0) -> None:
    """Makes this task the cell's only trainer, waiting while another live task holds it.

    A task whose node died leaves a lease that goes stale after ``ttl`` seconds; one on
    this node whose process is gone is taken at once.
    """
    while True:
        lease = read_lease(run_dir)
        if lease is None or lease.get("pid") == pid and lease.get("node") == node \
                or not _lease_is_live(lease, node, ttl):
            break
        time.sleep(poll)
    write_lease(run_dir, node, pid)


def write_lease(run_dir: pathlib.Path, node: str, pid: int) -> None:
    """Takes or renews the lease on the cell ``run_dir`` for process ``pid`` on ``node``,
    stamped now (atomically: a reader sees the old lease or the new one; :func:`read_lease`
    shows its use)."""
    tmp = run_dir / f".{LEASE}.{node}.{pid}"
    tmp.write_text(json.dumps({"node": node, "pid": pid, "heartbeat": time.time()}))
    os.replace(tmp, run_dir / LEASE)


def run_cell_task(train_cell: TrainCell, task: Task, out: str, part: str, executor: str,
                  ttl: float = LEASE_TTL) -> dict:
    """The body of one cluster task: checks the storage, takes the cell's lease, trains the
    cell (resuming it), writes ``DONE``; records the attempt in the cell's ``ATTEMPTS``.

    Returns:
      The attempt's record (node, pid, start and end on the node's clock, outcome).

    Raises:
      StorageError: the experiment folder is not visible here.
      CellInterrupted: ``out/STOP`` appeared (or a stop signal came): checkpointed.
    """
    out = pathlib.Path(out)
    run_dir = pathlib.Path(task.run_dir)
    node = check_shared_storage(out, part)
    pid = os.getpid()
    if (out / STOP).exists():
        raise CellInterrupted(f"{run_dir.name} not started: the experiment was asked to stop",
                              signal.SIGTERM)
    undo = defer_stop_signals()  # a SIGTERM (ours, SLURM's scancel) checkpoints the cell
    take_lease(run_dir, node, pid, ttl)
    record = {"part": part, "executor": executor, "node": node, "pid": pid, "started": _now()}
    _append(run_dir / ATTEMPTS, {**record, "event": "start"})
    done = threading.Event()

    def watch() -> None:
        beat = time.time()
        while not done.wait(1.0):
            if time.time() - beat >= _HEARTBEAT:
                write_lease(run_dir, node, pid)
                beat = time.time()
            if (out / STOP).exists():
                os.kill(pid, signal.SIGTERM)  # noted by the deferred handler: checkpoint, return
                return

    watcher = threading.Thread(target=watch, name="stop-file-watch", daemon=True)
    watcher.start()
    outcome = "failed"
    try:
        train_logged(train_cell, task.cell, task.settings, run_dir)
        (run_dir / DONE).write_text("ok\n")
        outcome = "done"
    except CellInterrupted:
        outcome = "stopped"
        raise
    except BaseException as e:
        record["error"] = f"{type(e).__name__}: {e}"
        raise
    finally:
        done.set()
        watcher.join()
        undo()
        record.update(finished=_now(), event=outcome)
        _append(run_dir / ATTEMPTS, record)
        try:
            if read_lease(run_dir).get("pid") == pid:
                (run_dir / LEASE).unlink()
        except (AttributeError, OSError):
            pass
    return record


def read_attempts(run_dir: pathlib.Path) -> list[dict]:
    """The attempts a cell's cluster tasks recorded, one per start, each with its end
    (``event``: ``done``, ``stopped``, ``failed``, or ``lost`` when the task died without
    recording one, e.g. its node went down).

    >>> import tempfile
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _append(d / ATTEMPTS, {"node": "n1", "pid": 7, "started": "t0", "event": "start"})
    >>> _append(d / ATTEMPTS, {"node": "n2", "pid": 9, "started": "t1", "event": "start"})
    >>> _append(d / ATTEMPTS, {"node": "n2", "pid": 9, "started": "t1", "event": "done"})
    >>> [(a["node"], a["event"]) for a in read_attempts(d)]
    [('n1', 'lost'), ('n2', 'done')]
    """
    from mjxreward.runner.rundir import read_jsonl

    attempts: dict = {}
    for row in read_jsonl(run_dir / ATTEMPTS):
        key = (row.get("node"), row.get("pid"), row.get("started"))
        if row.get("event") == "start":
            attempts[key] = {**row, "event": "lost"}
        elif key in attempts:
            attempts[key] = row
    return list(attempts.values())


__all__ = ["LEASE", "LEASE_TTL", "STOP", "StorageError", "check_shared_storage", "read_attempts",
           "run_cell_task", "take_lease"]
