"""Recorded episodes of an arm scene: every control step's joint angles, mocap bodies,
obstacle radii, hand position, done flag and metrics, on the host. What a video
(:mod:`mjxreward.video.rendering`) and a failure diagnosis
(:mod:`mjxreward.evidence.anatomy`) draw.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjxreward.runner.inference import Policy, as_policy
from mjxreward.runner.policy import episode_program
from mjxreward.runner.rollout import held


def record_episode(env, policy, key, steps: int) -> dict:
    """Runs ``policy`` (``obs -> action``) in the raw arm env for ``steps`` control steps
    (one episode; the state holds once done) and returns host arrays: what a video and a
    failure diagnosis draw.

    The episode is played by :func:`mjxreward.runner.policy.episode_program`, the program
    :func:`mjxreward.evaluate` plays a fixed layout's episode with, and a
    :class:`~mjxreward.runner.inference.Policy` (what ``load_policy`` returns) enters it as
    an argument: a run's evaluation, its video and its diagnosis (every seed) run one
    compiled program (within a process, or through the persistent compilation cache when
    one is set, as the test suite does).

    Returns:
      dict with ``qpos`` (T+1, nq), ``mocap_pos`` (T+1, nmocap, 3), ``userdata``
        (T+1, nuserdata; the workspace level's obstacle radii), ``ee`` (T+1, 3),
      ``done`` (T+1,) and ``metrics`` {name: (T+1,)}.
    """
    run = episode_program(env, 1, steps)
    _, trace = jax.device_get(run(as_policy(policy), jnp.asarray(key)[None]))
    return jax.tree.map(lambda x: x[:, 0], held(trace))


def record_episodes(env, policy, params, keys, steps: int, batched: bool = True) -> dict:
    """:func:`record_episode` for many policies in one compiled program: episode ``i``
    plays ``policy(obs, params_i)`` from ``reset(keys[i])`` (``params``: a pytree with a
    leading axis, e.g. every seed's normaliser and policy). The arrays of the result gain
    a leading episode axis (none with ``batched=False`` and one key).
    """
    pol = Policy(params=params, apply=lambda p, obs: policy(obs, p))
    run = jax.jit(jax.vmap(_episode(env, steps), in_axes=(None if params is None else 0, 0)))
    traj = jax.device_get(run(pol, keys))
    if not batched:
        traj = jax.tree.map(lambda x: x[0], traj)
    return _host(env, traj)


def _episode(env, steps: int):
    """``(policy, key) -> states`` of one episode from ``reset(key)``: ``steps + 1``
    states, the last one held once the episode has ended."""

    def one(policy, key):
        def body(state, _):
            nxt = env.step(state, policy(state.obs))
            # Hold the final frame once the episode has ended (success or collision).
            nxt = jax.tree.map(lambda a, b: jnp.where(state.done > 0, a, b), state, nxt)
            return nxt, nxt

        s0 = env.reset(key)
        _, traj = jax.lax.scan(body, s0, None, length=steps)
        return jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), s0, traj)

    return one


def _host(env, traj) -> dict:
    """The fields :meth:`~mjxreward.envs.arm.ArmEnv.recorded` keeps, the done flag and the
    metrics of a trajectory of states, as NumPy arrays (the record of record_episode)."""
    return jax.tree.map(np.asarray, {**env.recorded(traj), "done": traj.done, "metrics": traj.metrics})
