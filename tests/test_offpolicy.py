"""Off-policy training (DDPG, SAC): learning on the toy task, run dir, resume, configs, CLI.

Everything runs on the pure-JAX reaching task of :mod:`mjxreward.envs.toy`; programs are
cached per process by config fingerprint, so the runs of one config below compile once.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np
import pytest

from mjxreward.runner import checkpoint as ckpt_lib
from mjxreward.runner.rundir import CLOCK_COLUMNS
from mjxreward import runner
from mjxreward.agents import replay
from mjxreward.envs import register_scene
from mjxreward._xla import with_host_devices
from mjxreward.envs.toy import make_toy

pytestmark = pytest.mark.xdist_group("offpolicy")

register_scene("toy", make_toy)

ITERS = 40
BASE = dict(
    scene="toy", reward="position", seeds=2, num_envs=16, unroll_length=8,
    policy_hidden=(32, 32), value_hidden=(32, 32), episode_length=30, eval_episodes=16,
    eval_interval=5, checkpoint_interval=5, checkpoint_keep=2, batch_size=128,
    max_replay_size=4096, min_replay_size=256, grad_updates_per_step=4,
    learning_rate=1e-3, critic_learning_rate=1e-3, timesteps=128 * ITERS,
)
DDPG = runner.TrainConfig(**BASE, algorithm="ddpg")
# SAC starts with temperature 1; scaling the toy's small rewards lets 40 iterations show it.
SAC = runner.TrainConfig(**BASE, algorithm="sac", reward_scaling=10.0)


def _leaves_equal(a, b) -> bool:
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    return len(la) == len(lb) and all(np.array_equal(x, y) for x, y in zip(la, lb))


def _improved(history, iters=ITERS):
    first = [r for r in history if r["iteration"] == 0]
    last = [r for r in history if r["iteration"] == iters]
    assert len(first) == len(last) == 2
    mean = lambda rows, k: float(np.mean([r[k] for r in rows]))  # noqa: E731
    return {k: (mean(first, k), mean(last, k)) for k in ("return", "success_rate",
                                                         "final_distance")}


@pytest.fixture(scope="module")
def ddpg_run(tmp_path_factory):
    return runner.train(DDPG, run_dir=tmp_path_factory.mktemp("ddpg") / "run", verbose=False)


# ----------------------------------------------------------------------------- configs


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(batch_size=8192), r"batch_size \(8192\) must be <= max_replay_size \(4096\)"),
        (dict(tau=0.0), r"tau must be a finite number > 0 and <= 1.0, got 0.0"),
        (dict(tau=1.5), r"tau must be a finite number > 0 and <= 1.0, got 1.5"),
        (dict(num_envs=8192), r"num_envs \(8192\) must be <= max_replay_size \(4096\)"),
        (dict(min_replay_size=5000), r"min_replay_size \(5000\) must be <= max_replay_size"),
        (dict(min_replay_size=-1), r"min_replay_size must be an integer >= 0, got -1"),
        (dict(grad_updates_per_step=0), r"grad_updates_per_step must be an integer >= 1"),
        (dict(exploration_noise=-0.1), r"exploration_noise must be a finite number >= 0"),
        (dict(critic_learning_rate=float("nan")), r"critic_learning_rate must be a finite"),
        (dict(batch_size=2.5), r"batch_size must be an integer >= 1, got 2.5"),
    ],
)
def test_bad_config_raises_before_compiling(kwargs, match):
    with pytest.raises(ValueError, match=match):
        runner.TrainConfig(**{**BASE, "algorithm": "ddpg", **kwargs})


def test_presets_and_on_policy_fingerprints_unchanged():
    ddpg = runner.TrainConfig(scene="toy", algorithm="ddpg")
    sac = runner.TrainConfig(scene="toy", algorithm="sac")
    for c in (ddpg, sac):
        for k in runner.get_agent(c.algorithm).fields:  # its own settings: all set
            assert getattr(c.agent, k) is not None, (c.algorithm, k)
        assert "num_minibatches" not in c.to_dict()  # no on-policy settings at all
        with pytest.raises(AttributeError, match="no attribute 'num_minibatches'"):
            c.num_minibatches  # noqa: B018
    assert (ddpg.tau, ddpg.exploration_noise, ddpg.batch_size, ddpg.n_step) == (0.005, 0.3, 256, 3)
    assert runner.TrainConfig(scene="toy", algorithm="ddpg", tau=0.1).agent.tau == 0.1
    # PPO/A2C: no off-policy setting in the fingerprint, so checkpoints written before
    # the off-policy agents existed still match.
    for algo in ("ppo", "a2c"):
        fp = runner.TrainConfig(scene="toy", algorithm=algo).fingerprint()
        assert not set(runner.get_agent("td3").fields) - {"learning_rate"} & set(fp)
    assert set(runner.OFF_POLICY) == {n for n, a in runner.agents().items() if a.replay} == {"ddpg", "sac", "td3"}
    # A setting another agent has is refused, naming those agents.
    with pytest.raises(ValueError, match=r"batch_size is not a setting of algorithm 'ppo' \(it is one of ddpg, sac, td3\)"):
        runner.TrainConfig(scene="toy", algorithm="ppo", batch_size=64)
    # Another agent's settings are refused, given flat settings beside them or not.
    for flat in ({}, {"learning_rate": 1e-3}):
        with pytest.raises(ValueError, match=r"agent settings DDPGSettings are not those of "
                                             r"algorithm 'ppo' \(PPOSettings\)"):
            runner.TrainConfig(scene="toy", agent=ddpg.agent, **flat)


# ----------------------------------------------------------------------------- ddpg


def test_ddpg_improves_and_writes_run_dir(ddpg_run):
    run = ddpg_run
    assert run.iterations == ITERS and run.env_steps == ITERS * 128
    got = _improved(run.history)
    assert got["return"][1] > got["return"][0] + 10, got
    assert got["final_distance"][1] < 0.5 * got["final_distance"][0], got
    assert got["success_rate"][1] > got["success_rate"][0], got
    d = Path(run.run_dir)
    rows = [json.loads(x) for x in (d / "metrics.jsonl").read_text().splitlines()]
    assert rows == run.history
    for k in ("seed", "iteration", "env_steps", "success_rate", "collision_rate",
              "final_distance", "path_length", "return"):
        assert k in rows[-1], k
    assert {r["seed"] for r in rows} == {0, 1}
    conf = json.loads((d / "config.json").read_text())["config"]
    assert conf["algorithm"] == "ddpg" and conf["tau"] == 0.005 and conf["batch_size"] == 128
    assert (d / "learning_curve.png").stat().st_size > 0
    assert list((d / "tb").glob("events.out.tfevents.*"))
    assert ckpt_lib.Checkpointer(d / "checkpoints", {}, 2).all_steps() == [35, 40]
    # the two seeds are independent initialisations, trained in one vmapped program
    p = jax.tree.leaves(run.params.policy)[0]
    assert p.shape[0] == 2 and not np.array_equal(p[0], p[1])
    assert isinstance(run.params, replay.OffPolicyParams)


def test_ddpg_policy_load_and_evaluate(ddpg_run):
    obs = np.zeros((3, 4), np.float32)
    loaded = runner.load_policy(ddpg_run.run_dir, seed_index=1)
    a = np.asarray(loaded(obs))
    assert a.shape == (3, 2) and np.all(np.abs(a) <= 1.0)
    assert np.array_equal(a, np.asarray(ddpg_run.policy_for(1)(obs)))
    m = runner.evaluate(ddpg_run.run_dir, episodes=16, seed_index=1)
    assert 0.0 <= m["success_rate"] <= 1.0 and "final_distance" in m and "return" in m


def test_ddpg_resume_after_interruption_equals_uninterrupted(ddpg_run, tmp_path):
    """A run that crashes at iteration 12 (last checkpoint: 10) and is resumed ends
    bit-identical to the uninterrupted one -- replay buffer included."""
    d = tmp_path / "crash"

    def crash(it, m):
        if it == 12:
            raise RuntimeError("simulated crash")

    with pytest.raises(RuntimeError, match="simulated crash"):
        runner.train(DDPG, run_dir=d, verbose=False, callback=crash)
    assert ckpt_lib.Checkpointer(d / "checkpoints", {}, 2).latest_step() == 10
    resumed = runner.train(DDPG, run_dir=d, resume=True, verbose=False)
    assert resumed.iterations == ITERS
    assert _leaves_equal(resumed.params, ddpg_run.params)
    assert _leaves_equal(resumed.normalizer, ddpg_run.normalizer)
    strip = lambda r: {k: v for k, v in r.items() if k not in CLOCK_COLUMNS}  # noqa: E731
    rows = [json.loads(x) for x in (d / "metrics.jsonl").read_text().splitlines()]
    assert [strip(r) for r in rows] == [strip(r) for r in ddpg_run.history]
    # the checkpoints hold the whole state, replay buffers and target networks included
    program = runner.make_program(DDPG)
    states = []
    for run_dir in (d, Path(ddpg_run.run_dir)):
        fp = {**DDPG.fingerprint(), "obs_size": 4, "action_size": 2, "episode_length": 30}
        c = ckpt_lib.Checkpointer(Path(run_dir) / "checkpoints", fp, 2)
        states.append(c.restore(program.abstract_state)[0])
        c.close()
    a, b = states
    assert int(np.asarray(a.buffer.insert_position)[0]) == 4096  # full
    assert _leaves_equal(a.buffer, b.buffer)
    assert _leaves_equal(a.params.target_policy, b.params.target_policy)
    assert not _leaves_equal(a.params.target_policy, a.params.policy)


def test_ddpg_non_finite_env_stops_with_message(tmp_path):
    cfg = DDPG.replace(env_overrides={"nan_after": 5}, min_replay_size=0, seeds=1,
                       timesteps=128 * 3)
    with pytest.raises(runner.NonFiniteError, match=r"non-finite loss at iteration 1 "):
        runner.train(cfg, run_dir=tmp_path / "nan", verbose=False)


def test_cli_train_ddpg(tmp_path, capsys):
    from mjxreward import cli

    out = tmp_path / "cli"
    args = ["train", "--scene", "toy", "--reward", "position", "--algorithm", "ddpg", "--seeds", "2",
            "--num-envs", "16", "--unroll-length", "8", "--policy-hidden", "32", "32",
            "--value-hidden", "32", "32", "--episode-length", "30", "--eval-episodes", "16",
            "--eval-interval", "5", "--checkpoint-interval", "5", "--checkpoint-keep", "2",
            "--batch-size", "128", "--max-replay-size", "4096", "--min-replay-size", "256",
            "--grad-updates-per-step", "4", "--learning-rate", "1e-3",
            "--critic-learning-rate", "1e-3", "--timesteps", str(128 * 5),
            "--out", str(out), "--quiet"]
    cli.main(args)
    conf = json.loads((out / "config.json").read_text())["config"]
    assert runner.TrainConfig.from_dict(conf) == DDPG.replace(timesteps=128 * 5)
    assert ckpt_lib.Checkpointer(out / "checkpoints", {}, 2).all_steps() == [5]
    cli.main(["train", "--resume", str(out), "--quiet"])  # finished: a no-op resume


# ----------------------------------------------------------------------------- sac


def test_sac_improves_and_evaluates(tmp_path):
    run = runner.train(SAC, run_dir=tmp_path / "sac", verbose=False)
    got = _improved(run.history)
    assert got["return"][1] > got["return"][0] + 10, got
    assert got["final_distance"][1] < 0.5 * got["final_distance"][0], got
    assert got["success_rate"][1] > got["success_rate"][0], got
    rows = [json.loads(x) for x in (tmp_path / "sac" / "metrics.jsonl").read_text().splitlines()]
    assert {"seed", "iteration", "env_steps", "success_rate", "collision_rate",
            "final_distance", "path_length", "return"} <= set(rows[-1])
    assert (tmp_path / "sac" / "learning_curve.png").exists()
    assert float(np.min(run.params.log_alpha)) < 0.0  # the temperature was tuned down
    m = runner.evaluate(tmp_path / "sac", episodes=16)
    assert 0.0 <= m["success_rate"] <= 1.0


# ----------------------------------------------------------------------------- devices


def test_two_devices_give_the_per_seed_results_of_one(tmp_path):
    """One seed, its env batch sharded over 2 CPU devices (mesh seed 1 x env 2): the
    env-sharded transitions go into the seed's (replicated) replay buffer, and the result
    equals one device's up to float rounding. (The seed-sharded layout keeps each seed's
    buffer on its own device; test_training.py's device test covers that mesh.)

    One-step targets and 3-step ones (the n-step window beside the sharded env batch),
    both at noise 0.1. The layouts round differently in the last bit; at the preset's
    noise 0.3 with n = 3 that flips one toy episode's end in iteration 3 (measured
    2026-12-23: a 6.8e-5 difference, against 6e-8 at noise 0.5 or n = 5), a discrete
    branch of the task, not of the layout, so the noise is pinned here."""
    import os
    import subprocess
    import sys
    import textwrap

    repo = Path(__file__).resolve().parent.parent
    code = textwrap.dedent(f"""
        import json, os
        import mjxreward, jax, numpy as np
        jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
        from mjxreward import runner
        from mjxreward.envs import register_scene
        from mjxreward.envs.toy import make_toy
        register_scene("toy", make_toy)
        assert len(jax.devices()) == 2, jax.devices()
        out = []
        for n in (1, 3):
            seeds = 1
            cfg = runner.TrainConfig(**{{**{BASE!r}, "algorithm": "ddpg", "seeds": seeds,
                                          "timesteps": 128 * 3, "exploration_noise": 0.1,
                                          "n_step": n}})
            one = runner.train(cfg, verbose=False, devices=jax.devices()[:1])
            two = runner.train(cfg, verbose=False)
            diff = max(float(np.max(np.abs(a - b)))
                       for a, b in zip(jax.tree.leaves(one.params), jax.tree.leaves(two.params)))
            out.append([dict(runner.make_mesh(seeds, cfg.num_envs).shape), diff])
        print("RESULT", json.dumps(out), flush=True)
    """)
    script = tmp_path / "child.py"
    script.write_text(code)
    env = with_host_devices(2, dict(os.environ, JAX_PLATFORMS="cpu"))
    env.setdefault("JAX_COMPILATION_CACHE_DIR", str(repo / ".jax_cache"))
    env["PYTHONPATH"] = str(repo) + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.run([sys.executable, str(script)], env=env, capture_output=True, text=True,
                          timeout=240, cwd=tmp_path)
    line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT")]
    assert line, proc.stdout + proc.stderr[-3000:]
    for mesh, diff in json.loads(line[0].split(" ", 1)[1]):
        assert mesh == {"seed": 1, "env": 2}
        assert diff < 1e-5, diff


#: What a DDPG checkpoint's fingerprint held beyond today's while ``TrainConfig`` listed
#: every agent's fields flat (until 2026-12-24): the on-policy fields, ``None``, and PPO's
#: entropy bonus at its default (read off a scene-A DDPG checkpoint that layout wrote).
FLAT_LAYOUT_EXTRA = {"num_minibatches": None, "num_epochs": None, "gae_lambda": None,
                     "clipping_epsilon": None, "normalize_advantage": None,
                     "entropy_cost": 0.001}


def _stamp(run_dir: Path, **extra) -> None:
    for meta in (run_dir / "checkpoints").glob("*/meta/metadata"):
        m = json.loads(meta.read_text())
        m["fingerprint"] = {**m["fingerprint"], **extra}
        meta.write_text(json.dumps(m))


def test_a_checkpoint_of_the_flat_config_layout_restores_and_trains_on(ddpg_run, tmp_path):
    """A run written by the flat layout (config.json and checkpoint fingerprints listing
    every agent's fields) loads, resumes and trains on; one of DDPG's own settings changed
    in that fingerprint is still refused, naming it."""
    import shutil

    old = tmp_path / "old"
    shutil.copytree(ddpg_run.run_dir, old)
    _stamp(old, **FLAT_LAYOUT_EXTRA)
    conf = json.loads((old / "config.json").read_text())
    conf["config"].update(FLAT_LAYOUT_EXTRA, population=None, policy_delay=None,
                          target_noise=None, target_noise_clip=None)
    (old / "config.json").write_text(json.dumps(conf))
    assert runner.rundir.read_run_config(old)[0] == DDPG
    runner.load_policy(old)  # the fingerprint check of evaluation
    longer = runner.train(DDPG.replace(timesteps=128 * (ITERS + 5)), run_dir=old, resume=True,
                          verbose=False)
    assert longer.iterations == ITERS + 5
    assert [r["iteration"] for r in longer.history if r["seed"] == 0][-2:] == [ITERS, ITERS + 5]
    changed = tmp_path / "changed"
    shutil.copytree(ddpg_run.run_dir, changed)
    _stamp(changed, **FLAT_LAYOUT_EXTRA, tau=0.01)
    with pytest.raises(runner.CheckpointMismatchError, match="tau: checkpoint has 0.01, this run has 0.005"):
        runner.load_policy(changed)
