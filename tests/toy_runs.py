"""Helpers the toy-task training tests share: one run, its learning, and a crashed and
resumed copy of it that must end bit-identical."""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

from mjxreward import runner
from mjxreward.runner.rundir import CLOCK_COLUMNS

#: A small off-policy setting on the toy task that learns within 40 iterations.
OFF_POLICY = dict(
    scene="toy", reward="position", seeds=2, num_envs=16, unroll_length=8,
    policy_hidden=(32, 32), value_hidden=(32, 32), episode_length=30, eval_episodes=16,
    eval_interval=5, checkpoint_interval=5, checkpoint_keep=2, batch_size=128,
    max_replay_size=4096, min_replay_size=256, grad_updates_per_step=4,
    learning_rate=1e-3, critic_learning_rate=1e-3,
)


def train_learns_and_resumes(cfg, tmp_path, iters: int, crash_at: int = 12):
    """Trains ``cfg`` (``iters`` iterations) and asserts that the final distance halves;
    then trains it again, crashing at iteration ``crash_at``, resumes, and asserts the
    parameters and the metric rows (clock columns aside) equal the uninterrupted run's.

    Returns:
      ``(full, resumed_run_dir)``.
    """
    full = runner.train(cfg, run_dir=tmp_path / "full", verbose=False)
    first = np.mean([r["final_distance"] for r in full.history if r["iteration"] == 0])
    last = np.mean([r["final_distance"] for r in full.history if r["iteration"] == iters])
    assert last < 0.5 * first, (first, last)

    def crash(it, m):
        if it == crash_at:
            raise RuntimeError("simulated crash")

    d = tmp_path / "crash"
    with pytest.raises(RuntimeError, match="simulated crash"):
        runner.train(cfg, run_dir=d, verbose=False, callback=crash)
    resumed = runner.train(cfg, run_dir=d, resume=True, verbose=False)
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(resumed.params),
                                                    jax.tree.leaves(full.params)))
    strip = lambda r: {k: v for k, v in r.items() if k not in CLOCK_COLUMNS}  # noqa: E731
    rows = [json.loads(x) for x in (d / "metrics.jsonl").read_text().splitlines()]
    assert [strip(r) for r in rows] == [strip(r) for r in full.history]
    return full, d
