"""n-step returns of the replay agents (``n_step``): the transition against a reference
written independently, the buffer a real program fills, resume, and one-step runs unchanged.

All on the pure-JAX reaching task of :mod:`mjxreward.envs.toy`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.training import types
from hypothesis import given, settings
from hypothesis import strategies as st

from mjxreward import runner
from mjxreward.agents import replay
from mjxreward.envs import register_scene
from mjxreward.envs.toy import make_toy
from mjxreward.runner import checkpoint as ckpt_lib
from toy_runs import OFF_POLICY, train_learns_and_resumes

pytestmark = pytest.mark.xdist_group("offpolicy")

register_scene("toy", make_toy)

BASE = dict(OFF_POLICY, algorithm="ddpg", n_step=1)


def _reference(rewards, discounts, truncs, next_obs, gamma, n):
    """The n-step targets' parts for the transition at time 0, by the definition: walk
    forward, stop after a terminal step, stop before a truncated one."""
    ret, disc, nxt = rewards[0], discounts[0], next_obs[0]
    if discounts[0] == 0:  # the episode ended at its first step
        return ret, disc, nxt
    for k in range(1, n):
        if truncs[k]:
            break
        ret += gamma ** k * rewards[k]
        disc, nxt = discounts[k] * gamma ** k, next_obs[k]
        if discounts[k] == 0:
            break
    return ret, disc, nxt


def _transitions(rewards, discounts, truncs, next_obs):
    x = jnp.asarray(next_obs, jnp.float32)[:, None, None]
    return types.Transition(
        observation=x - 1.0, action=x, reward=jnp.asarray(rewards, jnp.float32)[:, None],
        discount=jnp.asarray(discounts, jnp.float32)[:, None], next_observation=x,
        extras={"state_extras": {"truncation": jnp.asarray(truncs, jnp.float32)[:, None]},
                "policy_extras": {}})


@settings(max_examples=60, deadline=None)
@given(n=st.integers(2, 5), data=st.data(), gamma=st.sampled_from([0.5, 0.97, 1.0]))
def test_n_step_transition_matches_the_definition(n, data, gamma):
    rewards = data.draw(st.lists(st.sampled_from([-1.0, 0.0, 0.5, 2.0]), min_size=n, max_size=n))
    # a step is: going on (1, 0), terminal (0, 0) or truncated (0, 1), as Brax marks them
    kinds = data.draw(st.lists(st.sampled_from(["go", "end", "cut"]), min_size=n, max_size=n))
    discounts = [1.0 if k == "go" else 0.0 for k in kinds]
    truncs = [1.0 if k == "cut" else 0.0 for k in kinds]
    next_obs = [float(10 + i) for i in range(n)]
    trs = _transitions(rewards, discounts, truncs, next_obs)
    window = jax.tree.map(lambda x: x[:-1], trs)
    newest = jax.tree.map(lambda x: x[-1], trs)
    out = replay.n_step_transition(window, newest, gamma)
    want = _reference(rewards, discounts, truncs, next_obs, gamma, n)
    np.testing.assert_allclose(float(out.reward[0]), want[0], rtol=1e-6)
    np.testing.assert_allclose(float(out.discount[0]), want[1], rtol=1e-6)
    assert float(out.next_observation[0, 0]) == want[2]
    assert float(out.extras["state_extras"]["truncation"][0]) == truncs[0]
    assert float(out.observation[0, 0]) == next_obs[0] - 1.0


def _buffer_rows(program, state, seed):
    buf = jax.tree.map(lambda x: x[seed], state.buffer)
    pos = int(buf.insert_position)
    return program.replay_buffer._unflatten_fn(buf.data[:pos])


def test_the_buffer_of_a_three_step_run_holds_the_n_step_sums_of_a_one_step_run():
    """Before learning starts both runs act uniformly at random with the same keys, so
    they see the same env transitions (to XLA's last bits: the two programs compile
    differently): the three-step buffer must hold, for each env and step, the n-step
    transition built from the one-step buffer's rows."""
    # min_replay_size = the capacity: no gradient step in the 3 iterations stepped here
    # short episodes and a wide goal, so that episodes both end and get cut in 24 steps
    cfg = runner.TrainConfig(**{**BASE, "min_replay_size": 4096, "episode_length": 10},
                             timesteps=128 * 40, env_overrides={"tolerance": 0.5})
    one, three = runner.make_program(cfg), runner.make_program(cfg.replace(n_step=3))
    s1, s3 = one.init(), three.init()
    for _ in range(3):  # 24 actor steps of 16 envs
        s1, _ = one.step(s1)
        s3, _ = three.step(s3)
    for seed in range(2):
        raw = jax.tree.map(lambda x: x.reshape((24, 16) + x.shape[1:]),
                           _buffer_rows(one, s1, seed))
        got = jax.tree.map(lambda x: x.reshape((22, 16) + x.shape[1:]),
                           _buffer_rows(three, s3, seed))
        trunc = np.asarray(raw.extras["state_extras"]["truncation"])
        assert trunc.sum() > 0 and (np.asarray(raw.discount) == 0).sum() > trunc.sum(), \
            "the toy episodes must both end and get cut in these steps"
        for t in range(22):
            for e in range(16):
                want = _reference(np.asarray(raw.reward[t:t + 3, e]),
                                  np.asarray(raw.discount[t:t + 3, e]), trunc[t:t + 3, e],
                                  np.asarray(raw.next_observation[t:t + 3, e]),
                                  cfg.discounting, 3)
                close = dict(rtol=1e-5, atol=1e-6)
                np.testing.assert_allclose(float(got.reward[t, e]), want[0], **close)
                np.testing.assert_allclose(float(got.discount[t, e]), want[1], **close)
                np.testing.assert_allclose(np.asarray(got.next_observation[t, e]), want[2],
                                           **close)
                np.testing.assert_allclose(np.asarray(got.observation[t, e]),
                                           np.asarray(raw.observation[t, e]), **close)
    assert int(s3.window.filled[0]) == 2


def test_a_three_step_ddpg_learns_and_resumes_bit_identically(tmp_path):
    iters = 40
    cfg = runner.TrainConfig(**{**BASE, "n_step": 3}, timesteps=128 * iters)
    _, d = train_learns_and_resumes(cfg, tmp_path, iters)
    # the window is in the checkpoint: the restored state carries it
    program = runner.make_program(cfg)
    fp = cfg.checkpoint_fingerprint(4, 2, 30)
    c = ckpt_lib.Checkpointer(d / "checkpoints", fp, 2)
    state, _ = c.restore(program.abstract_state)
    c.close()
    assert state.window.transitions.reward.shape == (2, 2, 16)


def test_one_step_is_the_old_state_and_fingerprint_and_bad_n_is_refused():
    cfg = runner.TrainConfig(**BASE, timesteps=128 * 3)
    assert cfg.n_step == 1 and "n_step" not in cfg.fingerprint()
    assert runner.TrainConfig(scene="toy", algorithm="ddpg").n_step == 3  # the preset's
    assert cfg.replace(n_step=3).fingerprint()["n_step"] == 3
    # no window: the checkpointed state has exactly the leaves it had before n-step
    state = jax.eval_shape(runner.make_program(cfg).init_one, jax.random.PRNGKey(0))
    assert state.window is None
    assert not any("window" in jax.tree_util.keystr(p)
                   for p, _ in jax.tree_util.tree_flatten_with_path(state)[0])
    with pytest.raises(ValueError, match=r"n_step must be an integer >= 1, got 0"):
        cfg.replace(n_step=0)
    with pytest.raises(ValueError, match=r"n_step is not a setting of algorithm 'ppo'"):
        runner.TrainConfig(scene="toy", algorithm="ppo", n_step=3)
