"""The exploration probe: its counts on a case worked out by hand, and its PPO policy is
the stochastic one PPO starts from."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxreward.envs.arm import make
from mjxreward.evidence import exploration


def test_every_episode_reaches_a_10_m_goal_at_its_first_step(monkeypatch):
    # A 10 m tolerance holds everywhere in reach: each episode ends after one control
    # step, a success and no collision, its closest approach that step's distance.
    # Batches of 3: 4 episodes run as two batches, the second trimmed to one episode.
    monkeypatch.setattr(exploration, "BATCH", 3)
    r = exploration.exploration_probe("A", "uniform", episodes=4, seed=3, episode_length=3,
                                      goal_tolerance=10.0)
    assert (r.reached, r.collided, r.episodes) == (1.0, 0.0, 4)
    assert r.length.tolist() == [1, 1, 1, 1] and r.min_distance.shape == (4,)
    assert r.start_distance == pytest.approx(0.3594, abs=1e-3)
    # The closest approach counts the start: one 40 ms step of full-range torques from
    # rest moves the end effector by a few centimetres at most, either way.
    assert np.all(r.min_distance <= r.start_distance + 1e-6)
    assert np.all(r.start_distance - r.min_distance < 0.05)
    # The first batch does not depend on how many follow it.
    first = exploration.exploration_probe("A", "uniform", episodes=3, seed=3, episode_length=3,
                                          goal_tolerance=10.0)
    np.testing.assert_array_equal(first.min_distance, r.min_distance[:3])


def test_ppo_init_samples_the_untrained_tanh_gaussian():
    env = make("A", reward="sparse")
    sample = exploration._policy_sampler(env, "ppo-init", jax.random.PRNGKey(0))
    obs = jnp.zeros((4096, env.observation_size))
    a = np.asarray(sample(obs, jax.random.PRNGKey(1)))
    assert a.shape == (4096, env.action_size) and np.all(np.abs(a) < 1)
    np.testing.assert_array_equal(a, sample(obs, jax.random.PRNGKey(1)))  # keyed, not stateful
    # Same observation in every row: the spread is the policy's own noise. Brax's scale,
    # softplus(raw) + 0.001 with raw near 0 at init, is about 0.69 before the tanh.
    pre = np.arctanh(np.clip(a, -0.999999, 0.999999))
    assert np.all((0.5 < pre.std(0)) & (pre.std(0) < 0.9))
    u = np.asarray(exploration._policy_sampler(env, "uniform", None)(obs, jax.random.PRNGKey(1)))
    assert u.min() >= -1 and u.max() <= 1 and u.std() == pytest.approx(1 / np.sqrt(3), abs=0.01)


def test_bad_arguments_are_refused_before_tracing():
    with pytest.raises(ValueError, match="episodes must be an integer >= 1, got 0"):
        exploration.exploration_probe("A", episodes=0)


def test_ddpg_init_is_the_untrained_actor_plus_its_preset_noise():
    # DDPG's behaviour before learning: tanh(mu(s)) + N(0, sigma^2), clipped to [-1, 1],
    # sigma the preset's exploration_noise (0.3).
    from mjxreward.runner import TrainConfig

    sigma = TrainConfig(algorithm="ddpg").exploration_noise
    assert sigma == 0.3
    env = make("A", reward="sparse")
    sample = exploration._policy_sampler(env, "ddpg-init", jax.random.PRNGKey(0))
    obs = jnp.zeros((4096, env.observation_size))
    a = np.asarray(sample(obs, jax.random.PRNGKey(1)))
    assert a.shape == (4096, env.action_size) and np.all(np.abs(a) <= 1)
    # Same observation in every row: one deterministic mean, spread by the noise alone.
    np.testing.assert_allclose(a.std(axis=0), sigma, rtol=0.1)
    assert np.all(np.abs(a.mean(axis=0)) < 0.9)
