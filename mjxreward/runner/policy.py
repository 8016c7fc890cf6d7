"""Trained policies: load one from a run directory, evaluate one on its env (any Brax env;
the arm's per-layout evaluation is :mod:`mjxreward.evaluation`)."""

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
from mjxreward.runner.inference import Policy, ProgramCache, as_policy
from mjxreward.runner.program import env_key, make_network, policy_fn, resolve_episode_length, seed_keys
from mjxreward.runner.rollout import episodes_to_play, eval_rollout, summarize_eval
from mjxreward.runner.rundir import read_run_config


def load_policy(run_dir: str | os.PathLike, seed_index: int = 0, step: int | None = None) -> Policy:
    """The deterministic policy (normaliser applied) of seed ``seed_index`` from the
    latest (or ``step``) checkpoint of ``run_dir``, as a :class:`~mjxreward.runner.inference.Policy`.

    Called, it is a jitted ``obs -> action``: ``(..., obs_size)`` observations to
    ``(..., action_size)`` actions in [-1, 1] (the env scales them to torques). Passed to
    a jitted function, its weights are arguments: the evaluation programs compile once for
    every seed and checkpoint of a run.

    Raises:
      ValueError: ``seed_index`` outside the run's seeds, or a run that holds curves only
        (imported or shared, without checkpoints).
      FileNotFoundError: ``run_dir`` is not a training run directory.

    >>> import tempfile, jax.numpy as jnp
    >>> from mjxreward import TrainConfig, train
    >>> from mjxreward.envs import make_toy, register_scene
    >>> register_scene("toy", make_toy)
    >>> run = tempfile.mkdtemp() + "/run"
    >>> cfg = TrainConfig(scene="toy", reward="position", num_envs=16, unroll_length=4,
    ...                   num_minibatches=2, timesteps=128, eval_episodes=4)
    >>> _ = train(cfg, run_dir=run, verbose=False)
    >>> policy = load_policy(run)
    >>> policy(jnp.zeros((3, 4))).shape  # 3 observations of the toy task's 4 numbers
    (3, 2)
    >>> load_policy(run, seed_index=1)
    Traceback (most recent call last):
    ValueError: seed_index must be in [0, 1), got 1
    """
    cfg, _ = read_run_config(Path(run_dir))
    if not 0 <= seed_index < cfg.runs:
        raise ValueError(f"seed_index must be in [0, {cfg.runs}), got {seed_index}")
    cfg, network, normalizer, params = load_policy_params(run_dir, step)
    pick = lambda x: x[seed_index]  # noqa: E731
    return policy_fn(cfg, network, jax.tree.map(pick, normalizer), jax.tree.map(pick, params))


def load_policy_params(run_dir: str | os.PathLike, step: int | None = None):
    """Every run's policy from the latest (or ``step``) checkpoint of ``run_dir``:
    ``(config, networks, normalizer, policy params)``, the last two stacked on a leading
    run axis (for one program over all seeds, e.g. ``vmap`` of a rollout)."""
    run_dir = Path(run_dir)
    cfg, raw = read_run_config(run_dir)
    if "obs_size" not in raw:  # a cell imported or shared as curves alone
        source = raw.get("imported_from") or raw.get("shared_from") or "elsewhere"
        raise ValueError(f"{str(run_dir)!r} holds no trained policy: its config.json records "
                         f"curves copied from {source}, without checkpoints")
    obs_size, action_size = int(raw["obs_size"]), int(raw["action_size"])
    network = make_network(cfg, obs_size, action_size)
    fp = cfg.checkpoint_fingerprint(obs_size, action_size, raw["episode_length"])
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
    checkpointer = ckpt_lib.Checkpointer(run_dir / "checkpoints", fp, cfg.checkpoint_keep,
                                         read_saved=cfg.current_layout)
    try:
        pol, _ = checkpointer.restore_policy(abstract, step)
    finally:
        checkpointer.close()
    return cfg, network, pol["normalizer"], pol["policy"]


def resolve_policy(run_dir_or_policy, config: TrainConfig | None, seed_index: int,
                   caller: str) -> tuple[Callable, TrainConfig]:
    """The policy and env config of a run directory (seed ``seed_index``'s policy at the
    latest checkpoint, the run's config unless ``config`` is given), or a given callable
    ``obs -> action`` with its ``config``.

    Raises:
      ValueError: a callable without ``config`` (``caller`` names the function in the message).

    >>> import jax.numpy as jnp
    >>> resolve_policy(jnp.tanh, TrainConfig(scene="toy"), 0, "evaluate")[1].scene
    'toy'
    >>> resolve_policy(jnp.tanh, None, 0, "evaluate")
    Traceback (most recent call last):
    ValueError: evaluate(policy) needs config= to know the env
    """
    if callable(run_dir_or_policy):
        if config is None:
            raise ValueError(f"{caller}(policy) needs config= to know the env")
        return run_dir_or_policy, config
    run_cfg, _ = read_run_config(Path(run_dir_or_policy))
    return load_policy(run_dir_or_policy, seed_index=seed_index), (run_cfg if config is None else config)


_EPISODE_PROGRAMS = ProgramCache()


def episode_program(env, episodes: int, steps: int):
    """The jitted ``(policy, starts) -> per-episode arrays`` of :func:`evaluate`: the
    deterministic episodes of ``policy`` from ``env.reset(starts[i])`` (``starts``:
    ``(episodes, 2)`` keys), ``steps`` control steps each
    (:func:`~mjxreward.runner.rollout.eval_rollout`).

    An env with a ``recorded`` method (the arm scenes) also returns each episode's trace
    (``(per-episode arrays, trace)``): a recorded episode
    (:func:`mjxreward.evaluation.record_episode`) is then this program too, and a run's
    evaluation, video and diagnosis compile one program where their episodes agree (one
    episode, on a fixed layout), in one process or through the persistent compilation
    cache.

    The program is kept per env object, episode count and length (the last few in a
    process; :func:`evaluation_env` gives one env object per configuration): the policy is
    an argument, so every seed and checkpoint of a configuration runs in the same compiled
    program.
    """
    def build():
        eval_env = brax_wrappers.EpisodeWrapper(brax_wrappers.VmapWrapper(env), steps, 1)
        record = getattr(env, "recorded", None)
        return jax.jit(lambda policy, starts: eval_rollout(eval_env, policy, starts, episodes, steps,
                                                           starts=starts, record=record))

    return _EPISODE_PROGRAMS.get((env, episodes, steps), build)


_ENVS = ProgramCache()  # holds any value; here envs


def evaluation_env(config: TrainConfig):
    """``(env, episode length)`` of a configuration for evaluating it, one env object per
    env fingerprint (:func:`~mjxreward.runner.program.env_key`; the last few in a
    process): the programs of :func:`episode_program` are kept per env object, so
    :func:`evaluate`, a video and a diagnosis of a run share them.

    >>> env, steps = evaluation_env(TrainConfig(scene="A", episode_length=40))
    >>> steps, evaluation_env(TrainConfig(scene="A", episode_length=40))[0] is env
    (40, True)
    """
    def build():
        env = make_env(config)
        return env, resolve_episode_length(config, env)

    return _ENVS.get(env_key(config), build)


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
        callable ``obs -> action``, called on a batch of episodes: ``(batch, obs_size)``
        to ``(batch, action_size)`` (then ``config`` names the scene/reward/episode length).
      config: the env to evaluate on (default: the run's).
      episodes: number of episodes (fresh random starts from ``seed``). On a fixed layout
        with no start noise every episode of a deterministic policy is the same one:
        one is played, and it gives every mean
        (:func:`~mjxreward.runner.rollout.episodes_to_play`).
      seed_index: which seed's policy, for a run directory.
      per_episode: also return the per-episode arrays under ``"per_episode"``.

    Any policy is scored the same way as a trained one; here a hand-written controller on
    the toy task (a point in the plane whose observation ends with the offset to its
    target), which heads straight for the target:

    >>> import jax.numpy as jnp
    >>> from mjxreward.envs import make_toy, register_scene
    >>> register_scene("toy", make_toy)
    >>> toward = lambda obs: jnp.clip(10 * obs[..., 2:], -1, 1)  # (batch, 2) actions
    >>> cfg = TrainConfig(scene="toy", reward="position")
    >>> figures = evaluate(toward, config=cfg, episodes=4)
    >>> figures["success_rate"], figures["collision_rate"]
    (1.0, 0.0)
    """
    policy, config = resolve_policy(run_dir_or_policy, config, seed_index, "evaluate")
    env, steps = evaluation_env(config)
    play = episodes_to_play(env, episodes)  # 1 on a fixed layout with no start noise
    run = episode_program(env, play, steps)
    starts = jax.random.split(jax.random.PRNGKey(seed), episodes)[:play]
    per_ep = jax.device_get(run(as_policy(policy), starts))
    if isinstance(per_ep, tuple):
        per_ep = per_ep[0]  # the trace: what a recorded episode draws
    out = {k: float(v) for k, v in summarize_eval(per_ep).items()}
    out["episodes"] = episodes
    if per_episode:  # every episode, the played one repeated where all are the same
        out["per_episode"] = {k: np.repeat(np.asarray(v), episodes // play) for k, v in per_ep.items()}
    return out
