"""A tiny pure-JAX reaching task for smoke tests and benchmarks of the training loop.

Not a paper scene: a point "end effector" in the plane moves by ``0.1 * action`` per step
towards a random target. It reports the same metric names as the MJX arm scenes
(``success``, ``collision``, ``distance``, ``path_length`` and reward terms), so the
training loop, evaluation and logs are exercised end to end in seconds. Register it with
``mjxreward.envs.register_scene("toy", make_toy)`` (the tests and the training
benchmark do so); it is not registered by default.

>>> import jax
>>> env = ToyReach()
>>> s = env.reset(jax.random.PRNGKey(0))
>>> s.obs.shape, env.action_size
((4,), 2)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State


class ToyReach(Env):
    """Point reaching in ``[-1, 1]^2``; the episode ends when within ``tolerance``.

    Args:
      reward: ``"sparse"`` pays ``goal_bonus`` on success only; any other name gives a
        dense ``-distance`` shaping term plus the bonus (an easy setting).
      tolerance: success radius.
      goal_bonus: reward paid on reaching the target.
      nan_after: if > 0, the reward becomes NaN once an episode has run this many steps
        (used by the tests of non-finite detection).
    """

    def __init__(
        self,
        reward: str = "position",
        tolerance: float = 0.1,
        goal_bonus: float = 1.0,
        nan_after: int = 0,
    ):
        self._sparse = reward == "sparse"
        self._tolerance = tolerance
        self._goal_bonus = goal_bonus
        self._nan_after = nan_after

    def reset(self, rng: jax.Array) -> State:
        k1, k2 = jax.random.split(rng)
        pos = jax.random.uniform(k1, (2,), minval=-1.0, maxval=1.0)
        target = jax.random.uniform(k2, (2,), minval=-1.0, maxval=1.0)
        pipeline_state = {"pos": pos, "target": target, "t": jnp.zeros((), jnp.int32)}
        zero = jnp.zeros(())
        metrics = {
            "success": zero,
            "collision": zero,
            "distance": jnp.linalg.norm(pos - target),
            "path_length": zero,
            "reward_position": zero,
            "reward_goal": zero,
        }
        return State(pipeline_state, self._obs(pos, target), zero, zero, metrics, {})

    def step(self, state: State, action: jax.Array) -> State:
        ps = state.pipeline_state
        delta = 0.1 * jnp.clip(action, -1.0, 1.0)
        pos = jnp.clip(ps["pos"] + delta, -1.5, 1.5)
        dist = jnp.linalg.norm(pos - ps["target"])
        success = (dist < self._tolerance).astype(jnp.float32)
        r_goal = self._goal_bonus * success
        r_pos = jnp.where(self._sparse, 0.0, -dist)
        reward = r_goal + r_pos
        t = ps["t"] + 1
        if self._nan_after > 0:
            reward = jnp.where(t >= self._nan_after, jnp.nan, reward)
        metrics = {
            "success": success,
            "collision": jnp.zeros(()),
            "distance": dist,
            "path_length": state.metrics["path_length"] + jnp.linalg.norm(delta),
            "reward_position": r_pos,
            "reward_goal": r_goal,
        }
        new_ps = {"pos": pos, "target": ps["target"], "t": t}
        return state.replace(
            pipeline_state=new_ps,
            obs=self._obs(pos, ps["target"]),
            reward=reward,
            done=success,
            metrics=metrics,
        )

    @staticmethod
    def _obs(pos, target):
        return jnp.concatenate([pos, target - pos])

    @property
    def observation_size(self) -> int:
        return 4

    @property
    def action_size(self) -> int:
        return 2

    @property
    def backend(self) -> str:
        return "jax"


def make_toy(reward: str = "position", reward_overrides=None, **env_overrides) -> ToyReach:
    """Scene factory with the signature ``register_scene`` expects."""
    del reward_overrides  # the toy task has no RewardParams
    return ToyReach(reward=reward, **env_overrides)
