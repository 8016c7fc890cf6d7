"""The cluster executors (Ray; SLURM through submitit's local executor): on the toy task,
the smoke table gives byte-identical curves and reports on every executor, a killed task
is retried and resumes from its checkpoint, and a stop signal checkpoints the tasks; a
real scene-A cell trains in a SLURM task."""

import csv
import json
import os
import pathlib
import signal
import sys
import threading
import time

import pytest

# Ray and submitit are the optional cluster extra (make test installs it, so CI runs these).
_EXTRA = "the cluster extra (Ray, submitit) is not installed: pip install -e '.[cluster]'"
pytest.importorskip("ray", reason=_EXTRA)
pytest.importorskip("submitit", reason=_EXTRA)
import cloudpickle  # noqa: E402  (submitit's dependency)
import ray.cloudpickle  # noqa: E402

from mjxreward import experiments as ex  # noqa: E402
from mjxreward.envs import register_scene
from mjxreward.envs.toy import make_toy
from mjxreward import cluster
from mjxreward.experiments import celltask
from mjxreward.experiments.executors import LocalExecutor
from mjxreward.runner.rundir import checkpoint_steps
from tiny_scene_a import TINY_SPEC

pytestmark = pytest.mark.xdist_group("cluster")

register_scene("toy", make_toy)
# The tasks run in other processes: this module's functions travel by value.
for _pickler in (cloudpickle, ray.cloudpickle):  # submitit's, and Ray's own copy
    _pickler.register_pickle_by_value(sys.modules[__name__])

SPEC = """
name = "toycluster"
title = "Executors on the toy task"
baseline_reward = "position"
[grid]
scene = ["toy"]
reward = ["position"]
algorithm = ["ppo", "a2c"]
[scales.smoke]
seeds = 2
timesteps = {timesteps}
num_envs = 32
unroll_length = 8
num_minibatches = 2
num_epochs = 2
policy_hidden = [32, 32]
value_hidden = [32, 32]
learning_rate = 3e-3
episode_length = 30
eval_episodes = 16
eval_interval = 5
checkpoint_interval = 5
"""


def toy_cell(cell, settings, run_dir):
    """The runner's own cell trainer, with the toy scene registered where it runs."""
    from mjxreward.envs import register_scene
    from mjxreward.envs.toy import make_toy

    register_scene("toy", make_toy)
    ex.default_train_cell(cell, settings, run_dir)


def _spec(tmp_path, timesteps, algorithms=("ppo",)):
    text = SPEC.format(timesteps=timesteps).replace('["ppo", "a2c"]', json.dumps(list(algorithms)))
    (tmp_path / "toycluster.toml").write_text(text)
    return ex.load_spec("toycluster", spec_dir=tmp_path)


@pytest.fixture(scope="module")
def ray_cluster():
    import ray

    os.environ.setdefault("RAY_worker_niceness", "0")  # as RayExecutor's own local instance
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def _check_cluster_provenance(out, name):
    """Every cell of ``out`` is done, trained once by a task of ``name`` in another process."""
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["parts"][-1]["executor"]["name"] == name
    for cell, info in prov["cells"].items():
        assert info["done"], (name, cell)
        if name != "local":  # the cell's node and clock, from the task that trained it
            (attempt,) = info["attempts"]
            assert attempt["event"] == "done" and attempt["node"] and attempt["finished"]
            assert attempt["pid"] != os.getpid()
            assert not (out / "cells" / cell / celltask.LEASE).exists()
    assert not list(out.glob(".storage-check-*"))


def test_the_smoke_table_is_byte_identical_on_local_ray_and_slurm(tmp_path, request):
    """The toy task's two-cell table (PPO and A2C): the same curves and report, byte for
    byte, in this process, on Ray and through SLURM's executor. The executors carry cells,
    not scenes: the scene-A test below shows a real MJX cell trained by a task."""
    spec = _spec(tmp_path, timesteps=256 * 20, algorithms=("ppo", "a2c"))
    outs = {}
    executors = {"local": LocalExecutor,
                 "ray": cluster.RayExecutor,
                 "slurm": lambda: cluster.SlurmExecutor(cluster="local", time_min=10)}
    for name, executor in executors.items():
        if name == "ray":  # Ray starts after the local run: its start-up would share the core
            request.getfixturevalue("ray_cluster")
        out = outs[name] = tmp_path / name
        ex.run_experiment(spec, "smoke", out, train_cell=toy_cell, log=lambda _: None,
                          executor=executor())
        _check_cluster_provenance(out, name)
    local = {f: (outs["local"] / f).read_bytes() for f in ("curves.csv", "report.md")}
    assert b"| toy | position | ppo |" in local["report.md"]
    assert b"| toy | position | a2c |" in local["report.md"]
    for name in ("ray", "slurm"):
        for f, want in local.items():
            assert (outs[name] / f).read_bytes() == want, (name, f)
    # A rerun skips the finished cells on the cluster too (their DONE, written by the task).
    logs = []
    ex.run_experiment(spec, "smoke", outs["ray"], train_cell=toy_cell, log=logs.append,
                      executor=cluster.RayExecutor())
    assert sum("done earlier, skipped" in line for line in logs) == 2


# In the CLI tests' group, after them on the same xdist worker: the task then finds the tiny
# run's programs in the persistent compilation cache (32 s against 52 s with a cold cache,
# 2026-12-24). Table 5's smoke scale here had trained 16 k env steps: 45 s of the suite.
@pytest.mark.xdist_group("cli")
def test_a_scene_a_cell_trains_in_a_slurm_task(tmp_path):
    """The tiny scene-A cell (tests/tiny_scene_a.py: the real MJX scene and the runner's own
    cell trainer, in a process of submitit's), with its curves for both seeds to the budget
    and its row in the report. What the task must show is the scene trained there, not a
    budget."""
    (tmp_path / "tiny_stop.toml").write_text(TINY_SPEC)
    spec = ex.load_spec("tiny_stop", spec_dir=tmp_path)
    out = tmp_path / "slurm"
    ex.run_experiment(spec, "smoke", out, log=lambda _: None,
                      executor=cluster.SlurmExecutor(cluster="local", time_min=10))
    _check_cluster_provenance(out, "slurm")
    assert "| A | sa | ppo | 5 |" in (out / "report.md").read_text()
    last: dict[str, float] = {}
    with (out / "curves.csv").open() as f:
        for row in csv.DictReader(f):
            last[row["seed"]] = max(last.get(row["seed"], 0.0), float(row["env_steps"]))
    budget = spec.scale("smoke")["timesteps"]
    assert sorted(last) == ["0", "1"] and all(v >= budget for v in last.values()), last


def _kill_after_first_checkpoint(run_dir: pathlib.Path, signum: int, target=None):
    """Waits (in a thread) until the cell has a checkpoint and a lease, then sends
    ``signum`` to the lease holder (``target=None``) or to ``target``."""
    def go():
        deadline = time.time() + 240
        while time.time() < deadline:
            lease = celltask.read_lease(run_dir)
            if lease and checkpoint_steps(run_dir):  # a whole checkpoint, not one being written
                os.kill(target if target is not None else lease["pid"], signum)
                return
            time.sleep(0.05)

    t = threading.Thread(target=go, daemon=True)
    t.start()
    return t


@pytest.mark.parametrize("kind", ["ray", "slurm"])
def test_a_killed_task_is_retried_and_resumes_from_its_checkpoint(tmp_path, kind, ray_cluster):
    spec = _spec(tmp_path, timesteps=256 * 60)
    out = tmp_path / kind
    run_dir = out / "cells" / "scene-toy_reward-position_algorithm-ppo"
    executor = (cluster.RayExecutor(max_retries=1) if kind == "ray"
                else cluster.SlurmExecutor(cluster="local", time_min=10, max_retries=1))
    killer = _kill_after_first_checkpoint(run_dir, signal.SIGKILL)
    logs = []
    ex.run_experiment(spec, "smoke", out, train_cell=toy_cell, log=logs.append, executor=executor)
    killer.join()
    assert any("task lost" in line and "retry 1 of 1" in line for line in logs), logs
    assert (run_dir / ex.DONE).exists()
    attempts = celltask.read_attempts(run_dir)
    assert [a["event"] for a in attempts] == ["lost", "done"]
    assert "resumed" in (run_dir / "train.log").read_text()
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    steps = sorted({r["env_steps"] for r in rows if r["seed"] == 0})
    assert steps[-1] == 256 * 60 and len(steps) == len([r for r in rows if r["seed"] == 0])
    report = (out / "report.md").read_text()
    assert "## Retried cells" in report and "| 2 | 1 |" in report
    prov = json.loads((out / "provenance.json").read_text())
    assert [a["event"] for a in prov["cells"][run_dir.name]["attempts"]] == ["lost", "done"]


def test_a_stop_signal_checkpoints_the_ray_tasks_and_a_rerun_resumes(tmp_path, ray_cluster):
    spec = _spec(tmp_path, timesteps=256 * 200)
    out = tmp_path / "stop"
    run_dir = out / "cells" / "scene-toy_reward-position_algorithm-ppo"
    killer = _kill_after_first_checkpoint(run_dir, signal.SIGTERM, target=os.getpid())
    with pytest.raises(ex.CellInterrupted, match="stopped by SIGTERM"):
        ex.run_experiment(spec, "smoke", out, train_cell=toy_cell, log=lambda _: None,
                          executor=cluster.RayExecutor())
    killer.join()
    assert (out / celltask.STOP).exists() and not (run_dir / ex.DONE).exists()
    assert [a["event"] for a in celltask.read_attempts(run_dir)] == ["stopped"]
    assert json.loads((out / "provenance.json").read_text())["parts"][-1]["status"] == "stopped"
    steps = max(json.loads(line)["env_steps"] for line in (run_dir / "metrics.jsonl").open())
    assert steps < 256 * 200  # stopped part-way
    (row,) = ex.experiment_progress(spec, "smoke", out)  # --status reads the shared folder
    assert row.state == "part-way" and 0 < row.resumable < row.budget == 256 * 200
    ex.run_experiment(spec, "smoke", out, train_cell=toy_cell, log=lambda _: None,
                      executor=cluster.RayExecutor())
    assert (run_dir / ex.DONE).exists() and not (out / celltask.STOP).exists()
    assert [a["event"] for a in celltask.read_attempts(run_dir)] == ["stopped", "done"]
    assert "resumed" in (run_dir / "train.log").read_text()


def test_a_lease_is_waited_for_while_live_and_taken_when_stale_or_dead(tmp_path):
    node = celltask.socket.gethostname()
    celltask.write_lease(tmp_path, node, os.getppid())  # a live process on this node
    t0 = time.time()
    celltask.take_lease(tmp_path, node, os.getpid(), ttl=0.6, poll=0.05)
    assert 0.5 <= time.time() - t0 < 5  # waited until its heartbeat was stale
    assert celltask.read_lease(tmp_path)["pid"] == os.getpid()
    import subprocess

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    celltask.write_lease(tmp_path, node, dead.pid)  # fresh, but its process is gone
    t0 = time.time()
    celltask.take_lease(tmp_path, node, os.getpid(), ttl=60, poll=0.05)
    assert time.time() - t0 < 1
    # Another node's fresh lease cannot be checked for life: it is waited for.
    (tmp_path / celltask.LEASE).write_text(json.dumps({"node": "elsewhere", "pid": 1,
                                                     "heartbeat": time.time()}))
    assert celltask._lease_is_live(celltask.read_lease(tmp_path), node, ttl=60)


def test_executor_options_are_refused_with_the_bad_value():
    with pytest.raises(ValueError, match="max_retries must be an integer >= 0, got -1"):
        cluster.RayExecutor(max_retries=-1)
    with pytest.raises(ValueError, match="cpus per cell must be a number > 0, got 0"):
        cluster.RayExecutor(cpus=0)
    with pytest.raises(ValueError, match="time_min must be an integer >= 1 \\(minutes\\), got 0"):
        cluster.SlurmExecutor(time_min=0)
    with pytest.raises(ValueError, match="cluster must be 'slurm' or 'local', got 'pbs'"):
        cluster.SlurmExecutor(cluster="pbs")
    with pytest.raises(ValueError, match="workers must be an integer >= 1, got 0"):
        LocalExecutor(workers=0)
    assert celltask.read_attempts(pathlib.Path("/nonexistent")) == []
