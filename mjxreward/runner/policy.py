"""Trained policies: load one from a run directory, evaluate one on a scene."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.wrappers import training as brax_wrappers
from brax.training.acme import running_statistics, specs

from mjxreward.envs.registry import make_env
from mjxreward.runner import checkpoint as ckpt_lib
from mjxreward.runner.config import TrainConfig
from mjxreward.runner.program import make_network, policy_fn, resolve_episode_length, seed_keys
from mjxreward.runner.rollout import eval_rollout, summarize_eval
from mjxreward.runner.rundir import read_run_config


def load_policy(run_dir: str | os.PathLike, seed_index: int = 0, step: int | None = None):
    """Jitted deterministic ``obs -> action`` (normaliser applied) of seed ``seed_index``
    from the latest (or ``step``) checkpoint of ``run_dir``."""
    run_dir = Path(run_dir)
    cfg, raw = read_run_config(run_dir)
    if not 0 <= seed_index < cfg.seeds:
        raise ValueError(f"seed_index must be in [0, {cfg.seeds}), got {seed_index}")
    obs_size, action_size = int(raw["obs_size"]), int(raw["action_size"])
    network = make_network(cfg, obs_size, action_size)
    fp = {**cfg.fingerprint(), "obs_size": obs_size, "action_size": action_size,
          "episode_length": int(raw["episode_length"])}
    dev = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])

    def abstract_policy():
        def one(key):
            return {
                "normalizer": running_statistics.init_state(
                    specs.Array((obs_size,), jnp.dtype("float32"))),
                "policy": network.policy_network.init(key),
            }

        return jax.vmap(one)(seed_keys(cfg))

    abstract = jax.tree.map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=dev),
                            jax.eval_shape(abstract_policy))
    checkpointer = ckpt_lib.Checkpointer(run_dir / "checkpoints", fp, cfg.checkpoint_keep)
    try:
        pol, _ = checkpointer.restore_policy(abstract, step)
    finally:
        checkpointer.close()
    pick = lambda x: x[seed_index]  # noqa: E731
    return policy_fn(cfg, network, jax.tree.map(pick, pol["normalizer"]),
                     jax.tree.map(pick, pol["policy"]))


def evaluate(
    run_dir_or_policy: str | os.PathLike | Callable,
    config: TrainConfig | None = None,
    *,
    episodes: int = 100,
    seed: int = 12345,
    seed_index: int = 0,
    per_episode: bool = False,
) -> dict:
    """Deterministic evaluation of a policy: success/collision rates, final distance,
    path length, return and every reward term, averaged over ``episodes``.

    Args:
      run_dir_or_policy: a run directory (its config and latest checkpoint) or a
        callable ``obs -> action`` (then ``config`` names the scene/reward/episode length).
      config: the env to evaluate on (default: the run's).
      episodes: number of episodes (fresh random starts from ``seed``).
      seed_index: which seed's policy, for a run directory.
      per_episode: also return the per-episode arrays under ``"per_episode"``.
    """
    if callable(run_dir_or_policy):
        policy = run_dir_or_policy
        if config is None:
            raise ValueError("evaluate(policy) needs config= to know the env")
    else:
        run_cfg, _ = read_run_config(Path(run_dir_or_policy))
        config = run_cfg if config is None else config
        policy = load_policy(run_dir_or_policy, seed_index=seed_index)
    env = make_env(config)
    n = resolve_episode_length(config, env)
    eval_env = brax_wrappers.EpisodeWrapper(brax_wrappers.VmapWrapper(env), n, 1)

    @jax.jit
    def run(key):
        return eval_rollout(eval_env, policy, key, episodes, n)

    per_ep = jax.device_get(run(jax.random.PRNGKey(seed)))
    out = {k: float(v) for k, v in summarize_eval(per_ep).items()}
    out["episodes"] = episodes
    if per_episode:
        out["per_episode"] = {k: np.asarray(v) for k, v in per_ep.items()}
    return out
