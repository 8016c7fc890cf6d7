"""TD3, its own agent beside DDPG: the twin-critic target against a hand computation, the
delayed actor, learning, bit-identical resume and the CLI, on the toy task."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxreward import cli, runner
from mjxreward.agents import ddpg, td3
from mjxreward.envs import register_scene
from mjxreward.envs.toy import make_toy
from toy_runs import OFF_POLICY, train_learns_and_resumes

pytestmark = pytest.mark.xdist_group("offpolicy")

register_scene("toy", make_toy)

BASE = dict(OFF_POLICY, algorithm="td3")


def _batch(program, key, n=64):
    k = jax.random.split(key, 5)
    obs = jax.random.normal(k[0], (n, program.obs_size))
    from brax.training import types
    return types.Transition(
        observation=obs, action=jax.random.uniform(k[1], (n, program.action_size), minval=-1, maxval=1),
        reward=jax.random.normal(k[2], (n,)), discount=(jax.random.uniform(k[3], (n,)) > 0.2).astype(jnp.float32),
        next_observation=jax.random.normal(k[4], (n, program.obs_size)),
        extras={"state_extras": {"truncation": jnp.zeros(n).at[:5].set(1.0)}, "policy_extras": {}})


def _one_seed(program):
    state = jax.jit(program.init_one)(jax.random.PRNGKey(3))
    return state.params, state.opt_state, state.normalizer


def test_the_critic_regresses_both_twins_on_the_smaller_smoothed_target():
    """With target noise 0 the target is r + gamma d min(Q1', Q2')(s', tanh(mu'(s'))):
    the loss the update reports equals that, computed here from the networks' outputs."""
    cfg = runner.TrainConfig(**BASE, target_noise=0.0, timesteps=128 * 40)
    program = runner.make_program(cfg)
    params, opt, norm = _one_seed(program)
    # Different targets than online nets, so that min() picks between real alternatives.
    params = params.replace(target_q=jax.tree.map(lambda x: 1.5 * x, params.target_q))
    tr = _batch(program, jax.random.PRNGKey(0))
    # Jitted: op by op, the update took 14 s of the suite (2026-12-25).
    _, _, m = jax.jit(program.update)(params, opt, norm, tr, jax.random.PRNGKey(1))
    nets = program.network
    q = np.asarray(nets.q_network.apply(norm, params.q, tr.observation, tr.action))
    next_a = np.tanh(np.asarray(nets.policy_network.apply(norm, params.target_policy,
                                                          tr.next_observation)))
    nq = np.asarray(nets.q_network.apply(norm, params.target_q, tr.next_observation, next_a))
    assert q.shape == (64, 2) and not np.allclose(nq[:, 0], nq[:, 1])
    y = np.asarray(tr.reward) + np.asarray(tr.discount) * cfg.discounting * nq.min(axis=1)
    keep = 1.0 - np.asarray(tr.extras["state_extras"]["truncation"])
    want = 0.5 * sum(np.mean(((q[:, i] - y) * keep) ** 2) for i in range(2))
    np.testing.assert_allclose(float(m["critic_loss"]), want, rtol=1e-5)
    # Target smoothing changes the target (and so the loss), bounded by its clip.
    noisy = runner.make_program(cfg.replace(target_noise=0.2))
    _, _, m2 = jax.jit(noisy.update)(params, opt, norm, tr, jax.random.PRNGKey(1))
    assert float(m2["critic_loss"]) != pytest.approx(want, rel=1e-6)


def test_the_actor_and_the_targets_move_on_every_second_critic_step():
    cfg = runner.TrainConfig(**BASE, timesteps=128 * 40)
    program = runner.make_program(cfg)
    params, opt, norm = _one_seed(program)
    tr = _batch(program, jax.random.PRNGKey(0))
    update = jax.jit(program.update)
    same = lambda a, b: all(np.array_equal(x, y) for x, y in  # noqa: E731
                            zip(jax.tree.leaves(a), jax.tree.leaves(b)))
    for step in range(4):
        new, new_opt, _ = update(params, opt, norm, tr, jax.random.PRNGKey(step))
        assert not same(new.q, params.q), step  # the critics learn at every step
        moved = step % 2 == 0  # Adam's count before this step: 0, 1, 2, 3
        for part in ("policy", "target_policy", "target_q"):
            assert same(getattr(new, part), getattr(params, part)) is not moved, (step, part)
        assert same(new_opt.policy, opt.policy) is not moved, step
        params, opt = new, new_opt
    assert int(td3._critic_steps(opt.q)) == 4


def test_td3_learns_resumes_bit_identically_and_trains_from_the_cli(tmp_path, capsys):
    iters = 40
    cfg = runner.TrainConfig(**BASE, timesteps=128 * iters)
    assert (cfg.policy_delay, cfg.target_noise, cfg.target_noise_clip) == (2, 0.2, 0.5)
    assert cfg.exploration_noise == 0.3  # DDPG's stage-1 lever (1), docs/protocol.md
    train_learns_and_resumes(cfg, tmp_path, iters)
    # Its own settings from the command line; DDPG refuses them.
    out = tmp_path / "cli"
    cli.main(["train", "--scene", "toy", "--reward", "position", "--algorithm", "td3",
              "--seeds", "1", "--num-envs", "16", "--unroll-length", "8", "--timesteps", "256",
              "--episode-length", "30", "--eval-episodes", "4", "--min-replay-size", "64",
              "--batch-size", "32", "--max-replay-size", "1024", "--policy-delay", "3",
              "--quiet", "--out", str(out)])
    conf = json.loads((out / "config.json").read_text())["config"]
    assert conf["algorithm"] == "td3" and conf["policy_delay"] == 3
    with pytest.raises(ValueError, match=r"policy_delay is not a setting of algorithm 'ddpg' "
                                         r"\(it is one of td3\)"):
        runner.TrainConfig(**{**BASE, "algorithm": "ddpg"}, policy_delay=2)
    with pytest.raises(ValueError, match=r"policy_delay must be an integer >= 1, got 0"):
        cfg.replace(policy_delay=0)
    with pytest.raises(ValueError, match=r"target_noise_clip must be a finite number > 0"):
        cfg.replace(target_noise_clip=0.0)


def test_ddpg_keeps_one_critic():
    cfg = runner.TrainConfig(**{**BASE, "algorithm": "ddpg"}, timesteps=128 * 40)
    nets = ddpg.make_networks(cfg, 4, 2)
    q = nets.q_network.init(jax.random.PRNGKey(0))
    from brax.training.acme import running_statistics, specs
    norm = running_statistics.init_state(specs.Array((4,), jnp.dtype("float32")))
    assert nets.q_network.apply(norm, q, jnp.zeros((3, 4)), jnp.zeros((3, 2))).shape == (3, 1)
    assert "policy_delay" not in cfg.fingerprint() and "policy_delay" not in cfg.agent.names()
