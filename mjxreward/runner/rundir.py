"""The run directory: ``config.json``, ``metrics.jsonl``, TensorBoard events, the curve.

Layout of a run directory (checkpoints are :mod:`mjxreward.runner.checkpoint`'s):

* ``config.json`` -- the resolved config, sizes, mesh, package versions, git revision;
* ``metrics.jsonl`` -- one line per evaluation per seed (:func:`eval_rows`);
* ``tb/`` -- TensorBoard scalars (``eval_mean/*`` and ``eval_seedN/*``);
* ``checkpoints/`` -- orbax checkpoints;
* ``learning_curve.png`` -- success rate against env steps, per seed.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any, Callable, NamedTuple

import jax
import numpy as np

from mjxreward.runner.config import TrainConfig

_VERSIONED = ("jax", "jaxlib", "brax", "mujoco", "mujoco_mjx", "flax", "optax",
              "orbax.checkpoint", "numpy", "lifelines", "rliable", "ompl")


def versions() -> dict:
    """Python's and the installed versions of the packages a result depends on;
    mjxreward's own is the running code's ``__version__`` (an editable install's metadata
    keeps the version it was installed at)."""
    from importlib import metadata

    from mjxreward._version import __version__

    out = {"python": sys.version.split()[0]}
    for mod in _VERSIONED:
        name = {"orbax.checkpoint": "orbax-checkpoint", "mujoco_mjx": "mujoco-mjx"}.get(mod, mod)
        try:
            out[mod] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[mod] = None
    out["mjxreward"] = __version__
    return out


def machine() -> dict:
    """The machine a result was measured on: ``{"cores", "cpu", ...}``."""
    import platform

    model = None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cores": cores, "cpu": model or platform.processor() or None,
            "platform": platform.platform(), "python": platform.python_version()}


def git_revision(root: str | os.PathLike | None = None) -> dict:
    """``{"revision": HEAD or None, "dirty": tracked files changed, "untracked": files git
    neither tracks nor ignores}`` of the checkout this package runs from (or of ``root``);
    the two flags are None where that is unknown (no git, or not a checkout).

    Ignored files (``runs/``, ``.venv/``: see ``.gitignore``) count as neither, so a run's own
    outputs do not make its tree look changed; a new, uncommitted module does.

    >>> sorted(git_revision())
    ['dirty', 'revision', 'untracked']
    """
    root = Path(__file__).resolve().parents[2] if root is None else Path(root)
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        rev = head.stdout.strip() if head.returncode == 0 else None  # no commit yet: unknown
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain"],
                                capture_output=True, text=True, timeout=10).stdout.splitlines()
    except Exception:  # noqa: BLE001 -- no git, or not a checkout: unknown, not an error
        return {"revision": None, "dirty": None, "untracked": None}
    if not rev:
        return {"revision": None, "dirty": None, "untracked": None}
    return {"revision": rev, "dirty": any(not line.startswith("??") for line in status),
            "untracked": any(line.startswith("??") for line in status)}


def tree_clean(git: dict | None) -> bool | None:
    """Whether a :func:`git_revision` record shows a committed tree: no tracked file changed
    and no untracked, unignored file. A record written before ``"untracked"`` was kept
    judges by ``"dirty"`` alone; None where git was unknown.

    >>> tree_clean({"revision": "ab12", "dirty": False, "untracked": False})
    True
    >>> tree_clean({"revision": "ab12", "dirty": False, "untracked": True})
    False
    >>> tree_clean({"revision": "ab12", "dirty": False}), tree_clean({"revision": None, "dirty": None})
    (True, None)
    """
    git = git or {}
    flags = [git.get("dirty"), git.get("untracked", False)]
    if git.get("revision") is None or any(f is None for f in flags):
        return None
    return not any(flags)


def command_line() -> str:
    """This process's command line, the console script named ``mjxreward``."""
    import shlex

    prog = "mjxreward" if sys.argv[0].endswith("mjxreward") else sys.argv[0]
    return shlex.join([prog, *sys.argv[1:]])


def stamp(command: str | None = None) -> dict:
    """What a published figure names: the command (default: this process's), the UTC date,
    the git revision, the package versions and the machine."""
    import datetime

    return {"command": command or command_line(),
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "git": git_revision(), "versions": versions(), "machine": machine()}


def read_jsonl(path: Path) -> list[dict]:
    """The rows of a JSON-lines file (``[]`` if absent); a line cut by a kill is skipped.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "m.jsonl"
    >>> _ = p.write_text('{"a": 1}\\n{"a": 2}\\n{"a": ')
    >>> read_jsonl(p)
    [{'a': 1}, {'a': 2}]
    """
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if line:
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                pass  # a line cut by a kill
    return rows


def read_config_json(run_dir: Path) -> dict | None:
    """A run directory's ``config.json`` as written, or ``None`` when it is absent or
    cannot be read yet (a torn write is retried by the next read, never raised).

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (d / "config.json").write_text('{"config": {"seeds"')
    >>> read_config_json(d) is None
    True
    """
    try:
        raw = json.loads((Path(run_dir) / "config.json").read_text())
    except (OSError, ValueError):
        return None
    return raw if isinstance(raw, dict) else None


def checkpoint_steps(run_dir: Path) -> list[int]:
    """The iterations of the checkpoints in ``run_dir/checkpoints``, ascending."""
    return sorted(int(d.name) for d in (Path(run_dir) / "checkpoints").glob("*") if d.name.isdigit())


#: Evaluation intervals a run needs before its steady pace (``RunRecord.seconds_per_step``)
#: is taken from them: with three, one interval holding a compile or a pause is outvoted.
PACE_INTERVALS = 3


class RunRecord(NamedTuple):
    """What a run directory holds, read once by every consumer (reports, status, the
    experiment cells, benchmarks): safe beside a run that is writing it.

    Attributes:
      conf: the raw ``config.json`` (``None`` before it exists or while it is torn).
      rows: the complete ``metrics.jsonl`` rows (a half-written last line is left out).
      checkpoints: the checkpoint iterations, ascending.
      train_seconds: the run's own clock at its last timed evaluation (s), or ``None``.
      timed_steps: env steps per seed at that evaluation (0 before the first).
      train_cpu_seconds: CPU seconds (all threads) at that evaluation, or ``None`` where
        the run did not record them (runs written before ``cpu_time`` existed).
      seconds_per_step: the run's steady pace: the median, over the intervals between its
        timed evaluations, of wall seconds per env step per seed. An interval that holds a
        compile (the start, a resume) or a pause is one of many, so it does not move the
        median. ``None`` with fewer than :data:`PACE_INTERVALS` intervals.
    """

    conf: dict | None
    rows: list
    checkpoints: list
    train_seconds: float | None
    timed_steps: int
    train_cpu_seconds: float | None = None
    seconds_per_step: float | None = None

    @property
    def budget(self) -> int | None:
        """Env steps per seed the run trains to (whole iterations), when known."""
        try:
            return int(self.conf["iterations"]) * int(self.conf["steps_per_iteration"])
        except (TypeError, KeyError, ValueError):
            return None


def read_run(run_dir: Path) -> RunRecord:
    """The :class:`RunRecord` of ``run_dir`` (empty fields where nothing is written yet).

    >>> import tempfile, pathlib
    >>> read_run(pathlib.Path(tempfile.mkdtemp())).rows
    []
    """
    run_dir = Path(run_dir)
    rows = read_jsonl(run_dir / "metrics.jsonl")
    timed = [r for r in rows if "wall_time" in r]
    last = max(timed, key=lambda r: r["env_steps"], default=None)
    clock = {}  # env steps -> wall time of that evaluation (the same for every seed)
    for r in timed:
        clock.setdefault(int(r["env_steps"]), float(r["wall_time"]))
    at = sorted(clock)
    pace = [(clock[b] - clock[a]) / (b - a) for a, b in zip(at, at[1:]) if clock[b] >= clock[a]]
    return RunRecord(conf=read_config_json(run_dir), rows=rows, checkpoints=checkpoint_steps(run_dir),
                     train_seconds=None if last is None else float(last["wall_time"]),
                     timed_steps=0 if last is None else int(last["env_steps"]),
                     train_cpu_seconds=None if last is None or "cpu_time" not in last
                     else float(last["cpu_time"]),
                     seconds_per_step=statistics.median(pace) if len(pace) >= PACE_INTERVALS else None)


def read_run_config(run_dir: Path) -> tuple[TrainConfig, dict]:
    """The :class:`TrainConfig` and the raw ``config.json`` of a run directory.

    Raises:
      FileNotFoundError: ``run_dir`` has no ``config.json``.
    """
    path = Path(run_dir) / "config.json"
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: is {run_dir} a training run directory?")
    raw = json.loads(path.read_text())
    return TrainConfig.from_dict(raw["config"]), raw


#: The columns of an evaluation row that come first, in this order, when present.
LEADING_METRICS = ("success_rate", "collision_rate", "final_distance", "path_length", "return",
                   "episode_length")


#: The columns of an evaluation row that time the run rather than measure the policy: a
#: resumed or rerun run matches an uninterrupted one on every column but these.
CLOCK_COLUMNS = ("wall_time", "cpu_time")


def eval_rows(cfg: TrainConfig, ev: dict, iteration: int, wall: float,
              cpu: float | None = None) -> list[dict]:
    """One ``metrics.jsonl`` row per seed of one evaluation.

    Args:
      cfg: the run's config.
      ev: metric name -> ``(seeds,)`` values.
      iteration: completed iterations.
      wall: seconds since the run started (summed over resumed parts).
      cpu: CPU seconds the run's processes have used, all threads (summed over resumed
        parts; time a process spends stopped or waiting does not count), or ``None``.

    >>> cfg = TrainConfig(seeds=2, num_envs=4, unroll_length=5, num_minibatches=2)
    >>> rows = eval_rows(cfg, {"success_rate": np.array([0.5, 1.0])}, 3, 1.23456, 2.46912)
    >>> rows[1]
    {'seed': 1, 'seed_index': 1, 'iteration': 3, 'env_steps': 60, 'success_rate': 1.0, 'wall_time': 1.235, 'cpu_time': 2.469}
    """
    rows = []
    members = cfg.members()
    for i in range(cfg.runs):
        row = {
            "seed": cfg.seed + i % cfg.seeds,
            "seed_index": i,
            "iteration": int(iteration),
            "env_steps": int(iteration) * cfg.steps_per_iteration,
        }
        if getattr(cfg.agent, "population", None):  # which member, and its settings
            row["member"] = i // cfg.seeds
            row.update({f"hp/{k}": float(v) for k, v in members[i // cfg.seeds].items()})
        for k in LEADING_METRICS:
            if k in ev:
                row[k] = float(ev[k][i])
        for k in sorted(ev):
            if k not in row:
                row[k] = float(ev[k][i])
        row["wall_time"] = round(wall, 3)
        if cpu is not None:
            row["cpu_time"] = round(cpu, 3)
        rows.append(row)
    return rows


class RunDir:
    """Writes a run's files; every method is a no-op without a directory or off process 0.

    Args:
      path: the run directory (``None``: write nothing).
      enabled: this process writes (process 0 of a multi-process run).

    >>> import tempfile, pathlib
    >>> d = RunDir(pathlib.Path(tempfile.mkdtemp()))
    >>> d.open_metrics(iteration=0, steps_per_iteration=10, resumed=False)
    []
    >>> d.append([{"seed": 0, "iteration": 0, "env_steps": 0, "success_rate": 0.5}])
    >>> d.close()
    >>> read_jsonl(d.path / "metrics.jsonl")
    [{'seed': 0, 'iteration': 0, 'env_steps': 0, 'success_rate': 0.5}]
    """

    def __init__(self, path: Path | None, enabled: bool = True):
        self.path = Path(path) if path is not None else None
        self.enabled = enabled and self.path is not None
        self.writer = None
        self.metrics_path = self.path / "metrics.jsonl" if self.enabled else None

    def write_config(self, cfg: TrainConfig, program: Any) -> None:
        """``config.json``: the resolved config, the program's sizes and mesh, versions."""
        if not self.enabled:
            return
        (self.path / "config.json").write_text(json.dumps({
            "config": cfg.to_dict(),
            "obs_size": program.obs_size,
            "action_size": program.action_size,
            "episode_length": program.episode_length,
            "iterations": cfg.iterations,
            "steps_per_iteration": cfg.steps_per_iteration,
            "devices": [str(d) for d in program.mesh.devices.flat],
            "mesh": dict(program.mesh.shape),
            "process_count": jax.process_count(),
            "versions": versions(),
            "git": git_revision(),
        }, indent=2, default=str))

    def open_metrics(self, iteration: int, steps_per_iteration: int, resumed: bool) -> list[dict]:
        """Cuts ``metrics.jsonl`` back to the rows up to ``iteration`` (a resumed run drops
        what it will redo), opens TensorBoard (purging later events), returns the rows kept."""
        if not self.enabled:
            return []
        history = [r for r in read_jsonl(self.metrics_path) if r.get("iteration", 0) <= iteration]
        self.metrics_path.write_text("".join(json.dumps(r) + "\n" for r in history))
        try:
            from tensorboardX import SummaryWriter

            self.writer = SummaryWriter(str(self.path / "tb"),
                                        purge_step=iteration * steps_per_iteration if resumed else None)
        except Exception as e:  # noqa: BLE001 -- TensorBoard is optional output
            print(f"TensorBoard disabled: {e}", file=sys.stderr)
        return history

    def append(self, rows: list[dict]) -> None:
        """One evaluation's rows: to ``metrics.jsonl`` and TensorBoard."""
        if not self.enabled:
            return
        with self.metrics_path.open("a") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")
        if self.writer is not None:
            step = rows[0]["env_steps"]
            numeric = [k for k, v in rows[0].items() if isinstance(v, float) and k not in CLOCK_COLUMNS]
            for k in numeric:
                self.writer.add_scalar(f"eval_mean/{k}", float(np.mean([r[k] for r in rows])), step)
                for r in rows:
                    self.writer.add_scalar(f"eval_seed{r['seed']}/{k}", r[k], step)
            self.writer.flush()

    def write_curve(self, history: list[dict], title: str, log: Callable[[str], None]) -> None:
        """``learning_curve.png``; a failure is logged, never raised (a plot never fails a run)."""
        if not self.enabled:
            return
        try:
            from mjxreward.viz.plots import learning_curve_png

            learning_curve_png(history, self.path / "learning_curve.png", title=title)
        except Exception as e:  # noqa: BLE001
            log(f"learning curve not written: {type(e).__name__}: {e}")

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None

