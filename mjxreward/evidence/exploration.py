"""How often exploration alone reaches the goal: the only signal the sparse reward gives.

The sparse reward pays nothing until the end effector comes within ``goal_tolerance``
(5 cm) of the target. Before its first success, a learner sees only zeros; what it
collects then is what its untrained policy does. :func:`exploration_probe` plays that
policy in a scene and counts the episodes that reach the goal, collide, or neither, and
how close they came. Two policies:

- ``"ppo-init"``: PPO's own stochastic policy at initialisation (the preset's networks,
  Brax's tanh-Gaussian, a fresh init per probe seed), sampled every control step: what
  PPO's first rollouts collect.
- ``"ddpg-init"``: DDPG's behaviour at initialisation (its preset's networks): the
  deterministic actor ``tanh(mu(s))`` plus ``N(0, 0.1^2)`` (the preset's
  ``exploration_noise``), clipped to [-1, 1]: what DDPG collects once its buffer is
  prefilled and before its first useful gradient step.
- ``"uniform"``: actions drawn uniformly from [-1, 1]^6 every step (normalised torques):
  DDPG's prefill (its first ``min_replay_size`` transitions).

Run ``python -m mjxreward.evidence.exploration`` for the table of ``docs/results.md``.
"""

from __future__ import annotations

import sys
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjxreward.runner.rollout import EPISODE_BATCH, in_batches, masked_episodes

#: The policies :func:`exploration_probe` can play.
POLICIES = ("ppo-init", "ddpg-init", "uniform")
#: Episodes stepped at once (MJX on CPU deadlocked intermittently on larger batches).
BATCH = EPISODE_BATCH


class Exploration(NamedTuple):
    """What ``episodes`` exploration episodes did.

    Attributes:
      scene, policy: what was played.
      episodes: episodes played (each up to the env's ``episode_length`` control steps).
      reached: fraction that came within ``goal_tolerance`` of the target (a sparse reward).
      collided: fraction that ended in a collision first.
      min_distance: (episodes,) each episode's closest approach to the target, m.
      length: (episodes,) control steps each episode lasted.
      start_distance: the target's distance at the start, m.
    """

    scene: str
    policy: str
    episodes: int
    reached: float
    collided: float
    min_distance: np.ndarray
    length: np.ndarray
    start_distance: float


def _policy_sampler(env, policy: str, key: jax.Array):
    """``(obs (E, o), key) -> (E, a)`` actions in [-1, 1]."""
    if policy == "uniform":
        return lambda obs, k: jax.random.uniform(k, (obs.shape[0], env.action_size), minval=-1.0, maxval=1.0)
    from brax.training.acme import running_statistics, specs

    from mjxreward.runner.config import TrainConfig
    from mjxreward.runner.program import get_agent, make_network

    algo = policy.split("-")[0]
    config = TrainConfig(algorithm=algo)  # the preset's networks (and DDPG's noise)
    network = make_network(config, env.observation_size, env.action_size)
    params = (running_statistics.init_state(specs.Array((env.observation_size,), jnp.float32)),
              network.policy_network.init(key))
    extra = {"noise": config.exploration_noise} if algo == "ddpg" else {}
    act = get_agent(algo).make_inference_fn(network)(params, deterministic=False, **extra)
    return lambda obs, k: act(obs, k)[0]


def exploration_probe(scene: str = "A", policy: str = "ppo-init", episodes: int = 256,
                      seed: int = 0, **env_overrides) -> Exploration:
    """Plays ``episodes`` episodes of an untrained ``policy`` in ``scene`` (default layout).

    An episode ends at the goal, at a collision, or after ``episode_length`` control
    steps (150 by default), as in training.

    Args:
      scene: "A" or "B".
      policy: one of :data:`POLICIES`.
      episodes: how many, >= 1.
      seed: the probe's PRNG seed (the network init for "ppo-init" and "ddpg-init", and
        the actions).
      **env_overrides: passed to :func:`mjxreward.make` (e.g. ``goal_tolerance``).

    Returns:
      An :class:`Exploration`.

    Raises:
      ValueError: an unknown policy, or ``episodes`` < 1 (before any tracing).

    >>> exploration_probe("A", policy="greedy")
    Traceback (most recent call last):
    ...
    ValueError: policy must be one of ['ppo-init', 'ddpg-init', 'uniform'], got 'greedy'
    """
    if policy not in POLICIES:
        raise ValueError(f"policy must be one of {list(POLICIES)}, got {policy!r}")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    from mjxreward.envs.arm import make

    env = make(scene, reward="sparse", **env_overrides)
    init_key, reset_key, act_key = jax.random.split(jax.random.PRNGKey(seed), 3)
    sample = _policy_sampler(env, policy, init_key)

    size = min(episodes, BATCH)

    @jax.jit
    def run(reset_key, act_key):
        state = jax.vmap(env.reset)(jax.random.split(reset_key, size))
        start = state.metrics["distance"]
        zeros = jnp.zeros(size, bool)

        def fold(acc, ns, alive, _):
            closest, reached, collided, length = acc
            return (jnp.where(alive, jnp.minimum(closest, ns.metrics["distance"]), closest),
                    reached | (alive & (ns.metrics["success"] > 0)),
                    collided | (alive & (ns.metrics["collision"] > 0)), length + alive)

        _, (closest, reached, collided, length) = masked_episodes(
            jax.vmap(env.step), state, sample, fold, (start, zeros, zeros, jnp.zeros(size, jnp.int32)),
            jax.random.split(act_key, env.episode_length))
        return start, closest, reached, collided, length

    # Batches of at most BATCH episodes, one compiled program; batch i > 0 folds i into the
    # keys, so the first BATCH episodes are the same whatever the total.
    start, closest, reached, collided, length = in_batches(episodes, size, lambda i: jax.device_get(
        run(*(k if i == 0 else jax.random.fold_in(k, i) for k in (reset_key, act_key)))))
    return Exploration(scene=str(scene), policy=policy, episodes=episodes,
                       reached=float(np.mean(reached)), collided=float(np.mean(collided)),
                       min_distance=np.asarray(closest), length=np.asarray(length),
                       start_distance=float(start[0]))


def exploration_report(scenes: Sequence[str] = ("A", "B"), policies: Sequence[str] = POLICIES,
                       episodes: int = 1024, seed: int = 0) -> str:
    """A markdown table of :func:`exploration_probe` per scene and policy."""
    lines = ["| scene | policy | episodes | reached the goal | collided | control steps, median "
             "[10%, 90%] | closest approach, median [10%, 90%] (m) | start distance (m) |",
             "|---|---|---|---|---|---|---|---|"]
    for scene in scenes:
        for policy in policies:
            r = exploration_probe(scene, policy, episodes, seed)
            q10, q50, q90 = np.quantile(r.min_distance, (0.1, 0.5, 0.9))
            n10, n50, n90 = np.quantile(r.length, (0.1, 0.5, 0.9))
            lines.append(f"| {scene} | {policy} | {r.episodes} | {r.reached:.4f} | {r.collided:.3f} "
                         f"| {n50:.0f} [{n10:.0f}, {n90:.0f}] | {q50:.3f} [{q10:.3f}, {q90:.3f}] "
                         f"| {r.start_distance:.3f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Prints :func:`exploration_report` (scenes named as arguments, default A and B) and
    the provenance of the figures."""
    import json

    from mjxreward.runner.rundir import stamp

    args = list(sys.argv[1:] if argv is None else argv) or ["A", "B"]
    print(exploration_report(args))
    print(json.dumps(stamp("python -m mjxreward.evidence.exploration " + " ".join(args))))


if __name__ == "__main__":
    main()
