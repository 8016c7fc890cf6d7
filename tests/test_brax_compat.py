"""The env trains under Brax's own PPO (this also proves the jax 0.9.2 / Brax 0.14.2 pin)."""

import functools

import numpy as np
import pytest

from mjxreward.envs.arm import make


@pytest.mark.xdist_group("brax")
def test_brax_ppo_trains_on_the_env():
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo

    env = make("A", "sa")
    progress = []
    make_policy, params, metrics = ppo.train(
        environment=env,
        num_timesteps=2048,
        episode_length=20,
        num_envs=8,
        batch_size=8,
        num_minibatches=2,
        unroll_length=8,
        num_updates_per_batch=1,
        num_evals=1,  # one evaluation, after training: with two, Brax compiled its eval unroll twice
        num_eval_envs=8,
        learning_rate=3e-4,
        seed=0,
        network_factory=functools.partial(
            ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=(16,), value_hidden_layer_sizes=(16,)
        ),
        progress_fn=lambda step, m: progress.append((step, dict(m))),
    )
    assert len(progress) == 1 and progress[-1][0] >= 2048
    for key in ("eval/episode_reward", "eval/episode_success", "eval/episode_collision",
                "eval/episode_distance", "eval/episode_reward_azimuth"):
        assert key in metrics, sorted(metrics)
    for _, m in progress:
        for key, value in m.items():
            assert np.all(np.isfinite(np.asarray(value))), key
    assert make_policy is not None and params is not None
