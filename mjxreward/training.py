"""Brax PPO / A2C training as one jitted program, vmapped over seeds, resumable.

The paper trains every configuration from 30 random initialisations. Here all seeds of a
configuration train in **one** XLA program: :func:`make_program` composes Brax's own parts
(``ppo_networks.make_ppo_networks``/``make_inference_fn``, ``ppo_losses.compute_ppo_loss``
with its GAE, ``acting.generate_unroll``, ``running_statistics`` and optax) into a pure
``train_iteration(state) -> (state, metrics)`` for one seed, ``jax.vmap``-s it over a
leading seed axis and compiles it once (ahead of time, so the compile is timed and never
repeated). A second compiled program runs the periodic deterministic evaluation of every
seed. The seed axis -- and, when the seeds do not fill the devices, the env axis -- is
sharded over a ``jax.sharding.Mesh`` of all devices (``('seed', 'env')``); jit's SPMD
partitioner spreads the work. Multi-process runs call ``jax.distributed.initialize`` first
(:func:`initialize_distributed`); the same code then spans every process's devices.

Algorithms (``TrainConfig.algorithm``) -- the paper's on-policy rows:

* ``"ppo"`` serves the paper's **DPPO** row (distributed PPO): many parallel envs feed one
  learner, clipped surrogate objective, several epochs of minibatch SGD per batch.
  DPPO's "distributed" part is exactly what the env batch (and devices) give here.
* ``"a2c"`` serves the paper's **A3C** row. A3C's asynchronous workers are replaced by the
  synchronous advantage actor-critic (A2C), which the A3C literature found to match it: one
  gradient step per batch (1 epoch, 1 minibatch), no clipping (epsilon 1e9, so the ratio
  is never clipped; with one on-policy step the surrogate's gradient is the policy
  gradient), n-step returns bootstrapped by the critic (GAE lambda = 1), no advantage
  normalisation, and a larger learning rate.

Off-policy rows: ``"ddpg"`` (the paper's **DDPG** row) and ``"sac"`` (Brax's SAC) are built
by :mod:`mjxreward.offpolicy` (replay buffer per seed, target networks) into a program
with the same interface, so everything below applies to them too; their checkpoints also
hold the replay buffers.

Nothing is lost: with a ``run_dir`` the full state (params, optimiser state, normaliser,
RNG keys, iteration, env batch) is checkpointed with orbax every ``checkpoint_interval``
iterations (atomically, keeping ``checkpoint_keep``), ``resume=True`` continues
bit-identically, SIGINT/SIGTERM save and return, non-finite losses or parameters stop
training naming the iteration (:class:`NonFiniteError`), and checkpoints of another
configuration or corrupted ones are refused (:mod:`mjxreward.checkpoint`).

Run directory: ``config.json`` (resolved config, package versions, git revision),
``metrics.jsonl`` (one line per evaluation per seed), ``tb/`` (TensorBoard),
``checkpoints/``, ``learning_curve.png``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import optax
from brax import envs as brax_envs
from brax.envs.wrappers import training as brax_wrappers
from brax.training import acting
from brax.training.acme import running_statistics, specs
from brax.training.agents.ppo import losses as ppo_losses
from brax.training.agents.ppo import networks as ppo_networks
from flax import struct
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from mjxreward import checkpoint as ckpt_lib
from mjxreward.rewards import REWARDS, RewardParams

__all__ = [
    "ALGORITHMS",
    "NonFiniteError",
    "OFF_POLICY",
    "TrainConfig",
    "TrainResult",
    "TrainState",
    "evaluate",
    "initialize_distributed",
    "load_policy",
    "make_program",
    "register_scene",
    "scenes",
    "train",
]

# ----------------------------------------------------------------------------- presets

#: Per-algorithm values of the ``TrainConfig`` fields left as ``None``.
ALGORITHMS: dict[str, dict[str, Any]] = {
    # Paper row "DPPO": clipped surrogate, several epochs of minibatches per batch. Four
    # minibatches, not eight: the same passes over the data in half the SGD steps (on CPU,
    # 20% instead of 33% training overhead at 512 envs; both seeds of `make train` converged).
    "ppo": dict(
        num_minibatches=4,
        num_epochs=4,
        clipping_epsilon=0.2,
        gae_lambda=0.95,
        normalize_advantage=True,
        learning_rate=3e-4,
    ),
    # Paper row "A3C", as synchronous A2C: one step per batch, no clipping, n-step returns.
    "a2c": dict(
        num_minibatches=1,
        num_epochs=1,
        clipping_epsilon=1e9,
        gae_lambda=1.0,
        normalize_advantage=False,
        learning_rate=1e-3,
    ),
    # Paper row "DDPG" (mjxreward.offpolicy): replay buffer, Polyak targets, Gaussian noise.
    # learning_rate is the actor's Adam step, critic_learning_rate the critic's.
    "ddpg": dict(
        learning_rate=1e-4,
        critic_learning_rate=1e-3,
        batch_size=256,
        max_replay_size=2**18,
        min_replay_size=8192,
        tau=0.005,
        exploration_noise=0.1,
        grad_updates_per_step=32,
    ),
    # Brax's SAC (mjxreward.offpolicy): not a paper row, the stochastic modern variant.
    "sac": dict(
        learning_rate=3e-4,
        critic_learning_rate=3e-4,
        batch_size=256,
        max_replay_size=2**18,
        min_replay_size=8192,
        tau=0.005,
        grad_updates_per_step=32,
    ),
}

#: Algorithms trained by :mod:`mjxreward.offpolicy` (replay buffer, target networks).
OFF_POLICY = ("ddpg", "sac")

#: ``TrainConfig`` fields only the off-policy algorithms use; ``None`` (their default, kept
#: by the on-policy presets) leaves them out of ``fingerprint()``, so on-policy checkpoints
#: written before these fields existed still match.
OFF_POLICY_FIELDS = ("critic_learning_rate", "batch_size", "max_replay_size",
                     "min_replay_size", "tau", "exploration_noise", "grad_updates_per_step")

# ----------------------------------------------------------------------------- scenes

SceneFactory = Callable[..., brax_envs.Env]


def _make_paper_scene(scene: str):
    def factory(reward: str, reward_overrides: Mapping[str, Any] | None = None, **env_overrides):
        from mjxreward import env as env_lib  # lazy: MJX import is slow

        # RewardParams fields go in as keyword overrides, so the scene's own defaults
        # (e.g. its sequence_length) stay for the fields not overridden.
        return env_lib.make(scene, reward, **dict(reward_overrides or {}), **env_overrides)

    return factory


_SCENES: dict[str, SceneFactory] = {"A": _make_paper_scene("A"), "B": _make_paper_scene("B")}


def register_scene(name: str, factory: SceneFactory) -> None:
    """Makes ``TrainConfig(scene=name)`` build its env with
    ``factory(reward, reward_overrides=dict, **env_overrides)`` (tests, new scenes)."""
    _SCENES[name] = factory


def scenes() -> tuple[str, ...]:
    """The scene names ``TrainConfig.scene`` accepts."""
    return tuple(_SCENES)


# ----------------------------------------------------------------------------- config


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training run (frozen; validated on construction).

    Fields left None take the value of the algorithm's preset (ALGORITHMS);
    the resolved value is what config.json records. Counts of steps are per seed.

    Attributes:
      scene: "A" or "B" (the paper's scenes), or a name given to
        register_scene.
      reward: a reward variant of mjxreward.REWARDS ("sparse",
        "position", "orientation", "azimuth", "subtask", "sa").
      algorithm: "ppo" (paper's DPPO row), "a2c" (paper's A3C row), "ddpg"
        (paper's DDPG row) or "sac" (Brax's SAC); the last two are off-policy
        (mjxreward.offpolicy).
      seeds: number of independent initialisations, trained together (paper: 30).
      seed: the first seed; seed i of the run uses PRNGKey(seed + i).
      timesteps: environment steps per seed (rounded up to whole iterations).
      num_envs: parallel environments per seed (keep <= 2048 on CPU).
      unroll_length: steps per env per iteration; a batch is num_envs * unroll_length
        (off-policy: actor steps per iteration, each followed by gradient steps).
      num_minibatches: minibatches per epoch; must divide num_envs (on-policy only).
      num_epochs: passes over each batch (on-policy only).
      policy_hidden: hidden layer sizes of the policy MLP.
      value_hidden: hidden layer sizes of the value MLP (off-policy: the Q MLP).
      learning_rate: Adam step size (off-policy: the actor's).
      entropy_cost: weight of the entropy bonus (on-policy only; SAC tunes its own).
      discounting: gamma.
      gae_lambda: GAE lambda (1 gives n-step returns; on-policy only).
      clipping_epsilon: PPO ratio clip (1e9: no clipping; on-policy only).
      normalize_advantage: standardise advantages per minibatch (on-policy only).
      max_grad_norm: global gradient-norm clip (None: no clipping).
      reward_scaling: multiplier of rewards inside the loss.
      normalize_observations: Brax's running mean/std observation normaliser.
      episode_length: step limit of an episode (Brax EpisodeWrapper; truncation is
        bootstrapped by GAE); None: the env's own episode_length (150 control steps
        in the paper scenes), else 200.
      eval_interval: iterations between deterministic evaluations (also at 0 and at end).
      eval_episodes: evaluation episodes per seed.
      checkpoint_interval: iterations between checkpoints (also at the end).
      checkpoint_keep: how many checkpoints to keep.
      reward_overrides: RewardParams fields to change, e.g. {"sequence_length": 7}.
      env_overrides: keyword arguments for the scene's env constructor.
      critic_learning_rate: off-policy: the critic's Adam step size.
      batch_size: off-policy: transitions per gradient step (<= max_replay_size).
      max_replay_size: off-policy: replay buffer capacity per seed (transitions; kept in
        the checkpoints).
      min_replay_size: off-policy: transitions stored (collected with uniform random
        actions) before the first gradient step.
      tau: off-policy: Polyak rate of the target networks, in (0, 1].
      exploration_noise: DDPG: std of the Gaussian added to the action (then clipped).
      grad_updates_per_step: off-policy: gradient steps per actor step of num_envs.
    """

    scene: str = "A"
    reward: str = "sa"
    algorithm: str = "ppo"
    seeds: int = 1
    seed: int = 0
    timesteps: int = 2_000_000
    num_envs: int = 512
    unroll_length: int = 10
    num_minibatches: int | None = None
    num_epochs: int | None = None
    policy_hidden: tuple[int, ...] = (64, 64)
    value_hidden: tuple[int, ...] = (128, 128)
    learning_rate: float | None = None
    entropy_cost: float = 1e-3
    discounting: float = 0.97
    gae_lambda: float | None = None
    clipping_epsilon: float | None = None
    normalize_advantage: bool | None = None
    max_grad_norm: float | None = 1.0
    reward_scaling: float = 1.0
    normalize_observations: bool = True
    episode_length: int | None = None
    eval_interval: int = 20
    eval_episodes: int = 64
    checkpoint_interval: int = 50
    checkpoint_keep: int = 3
    reward_overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    env_overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    # -- off-policy (ddpg, sac) only; None for ppo/a2c (see OFF_POLICY_FIELDS)
    critic_learning_rate: float | None = None
    batch_size: int | None = None
    max_replay_size: int | None = None
    min_replay_size: int | None = None
    tau: float | None = None
    exploration_noise: float | None = None
    grad_updates_per_step: int | None = None

    def __post_init__(self):
        set_ = functools.partial(object.__setattr__, self)
        if self.algorithm not in ALGORITHMS:
            raise ValueError(
                f"unknown algorithm {self.algorithm!r}; choose one of {sorted(ALGORITHMS)}"
            )
        for k, v in ALGORITHMS[self.algorithm].items():
            if getattr(self, k) is None:
                set_(k, v)
        set_("policy_hidden", tuple(self.policy_hidden))
        set_("value_hidden", tuple(self.value_hidden))
        set_("reward_overrides", dict(self.reward_overrides or {}))
        set_("env_overrides", dict(self.env_overrides or {}))
        if isinstance(self.reward, str):
            set_("reward", self.reward.lower())
        self.validate()

    def validate(self) -> None:
        """Raises ``ValueError`` naming the bad value and what is allowed (no compiling)."""

        def need(ok: bool, msg: str):
            if not ok:
                raise ValueError(msg)

        def is_int(x):
            return isinstance(x, (int, np.integer)) and not isinstance(x, bool)

        need(self.scene in _SCENES, f"unknown scene {self.scene!r}; choose one of {sorted(_SCENES)}")
        need(self.reward in REWARDS, f"unknown reward {self.reward!r}; choose one of {sorted(REWARDS)}")
        off = self.algorithm in OFF_POLICY
        ints = [("seeds", 1), ("timesteps", 1), ("num_envs", 1), ("unroll_length", 1)]
        ints += ([("batch_size", 1), ("max_replay_size", 1), ("min_replay_size", 0),
                  ("grad_updates_per_step", 1)] if off else
                 [("num_minibatches", 1), ("num_epochs", 1)])
        ints += [("eval_interval", 1), ("eval_episodes", 1), ("checkpoint_interval", 1),
                 ("checkpoint_keep", 1)]
        for name, lo in ints:
            v = getattr(self, name)
            need(is_int(v) and v >= lo, f"{name} must be an integer >= {lo}, got {v!r}")
        need(self.episode_length is None or (is_int(self.episode_length) and self.episode_length >= 1),
             f"episode_length must be None or an integer >= 1, got {self.episode_length!r}")
        need(is_int(self.seed) and self.seed >= 0, f"seed must be an integer >= 0, got {self.seed!r}")
        if off:
            if self.min_replay_size >= self.timesteps:
                import warnings

                warnings.warn(
                    f"min_replay_size ({self.min_replay_size}) >= timesteps ({self.timesteps}):"
                    f" this {self.algorithm} run only fills its replay buffer and never learns",
                    stacklevel=3,
                )
            need(self.batch_size <= self.max_replay_size,
                 f"batch_size ({self.batch_size}) must be <= max_replay_size "
                 f"({self.max_replay_size})")
            need(self.num_envs <= self.max_replay_size,
                 f"num_envs ({self.num_envs}) must be <= max_replay_size "
                 f"({self.max_replay_size}): one actor step inserts num_envs transitions")
            need(self.min_replay_size <= self.max_replay_size,
                 f"min_replay_size ({self.min_replay_size}) must be <= max_replay_size "
                 f"({self.max_replay_size})")
        else:
            need(
                self.num_envs % self.num_minibatches == 0,
                f"num_envs ({self.num_envs}) must be divisible by num_minibatches "
                f"({self.num_minibatches})",
            )
        for name in ("policy_hidden", "value_hidden"):
            v = getattr(self, name)
            need(
                len(v) >= 1 and all(is_int(h) and h >= 1 for h in v),
                f"{name} must be a non-empty tuple of positive integers, got {v!r}",
            )

        def pos(name, allow_zero=False, upper=None):
            v = getattr(self, name)
            ok = isinstance(v, (int, float, np.number)) and not isinstance(v, bool) and math.isfinite(v)
            ok = ok and (v >= 0 if allow_zero else v > 0) and (upper is None or v <= upper)
            rng = f"{'>= 0' if allow_zero else '> 0'}" + (f" and <= {upper}" if upper else "")
            need(ok, f"{name} must be a finite number {rng}, got {v!r}")

        pos("learning_rate")
        pos("entropy_cost", allow_zero=True)
        pos("discounting", upper=1.0)
        pos("reward_scaling")
        if self.max_grad_norm is not None:
            pos("max_grad_norm")
        if off:
            pos("critic_learning_rate")
            pos("tau", upper=1.0)
            if self.algorithm == "ddpg":
                pos("exploration_noise", allow_zero=True)
        else:
            pos("gae_lambda", allow_zero=True, upper=1.0)
            pos("clipping_epsilon")
            need(
                isinstance(self.normalize_advantage, bool),
                f"normalize_advantage must be a bool, got {self.normalize_advantage!r}",
            )
        need(
            isinstance(self.normalize_observations, bool),
            f"normalize_observations must be a bool, got {self.normalize_observations!r}",
        )
        fields = {f.name for f in dataclasses.fields(RewardParams)}
        unknown = sorted(set(self.reward_overrides) - fields)
        need(
            not unknown,
            f"unknown reward_overrides {unknown}; RewardParams fields are {sorted(fields)}",
        )
        if self.reward_overrides:
            checked = dict(self.reward_overrides)
            need(checked.get("length_scale", 1.0) == "scene"
                 or not isinstance(checked.get("length_scale", 1.0), str),
                 f"length_scale must be a number > 0 (m) or 'scene', got "
                 f"{checked.get('length_scale')!r}")
            if checked.get("length_scale") == "scene":  # the scene's own l, set by make()
                checked.pop("length_scale")
            try:
                RewardParams(**checked)
            except (TypeError, ValueError) as e:
                raise ValueError(f"invalid reward_overrides {self.reward_overrides!r}: {e}") from e

    # -- derived
    @property
    def steps_per_iteration(self) -> int:
        """Env steps per seed per iteration."""
        return self.num_envs * self.unroll_length

    @property
    def iterations(self) -> int:
        """Training iterations (``ceil(timesteps / steps_per_iteration)``)."""
        return -(-self.timesteps // self.steps_per_iteration)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["policy_hidden"] = list(self.policy_hidden)
        d["value_hidden"] = list(self.value_hidden)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "TrainConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})

    def fingerprint(self) -> dict:
        """The fields a checkpoint must agree on (all but run length, logging cadence)."""
        d = self.to_dict()
        for k in ("timesteps", "eval_interval", "eval_episodes", "checkpoint_interval",
                  "checkpoint_keep"):
            d.pop(k)
        for k in OFF_POLICY_FIELDS:  # unset (on-policy): as before these fields existed
            if d[k] is None:
                d.pop(k)
        return d

    def replace(self, **kw) -> "TrainConfig":
        return dataclasses.replace(self, **kw)


def make_env(config: TrainConfig) -> brax_envs.Env:
    """The raw (unwrapped, unbatched) env of ``config``."""
    factory = _SCENES[config.scene]
    try:
        return factory(
            config.reward, reward_overrides=dict(config.reward_overrides), **config.env_overrides
        )
    except TypeError as e:
        raise ValueError(
            f"scene {config.scene!r} rejected env_overrides {config.env_overrides!r}: {e}"
        ) from e


# ----------------------------------------------------------------------------- the program


@struct.dataclass
class TrainState:
    """The complete training state of one seed (leading seed axis when vmapped)."""

    params: ppo_losses.PPONetworkParams
    opt_state: Any
    normalizer: running_statistics.RunningStatisticsState
    env_state: brax_envs.State
    key: jax.Array
    eval_key: jax.Array
    iteration: jax.Array  # completed iterations (int32)


class NonFiniteError(FloatingPointError):
    """Training produced a non-finite loss or parameter (message names the iteration)."""


#: Env metrics evaluated as "did it ever happen in the episode" (rate over episodes).
FLAG_METRICS = ("success", "collision")


def _is_final_metric(name: str) -> bool:
    """Metrics whose value at the end of the episode is reported (not the sum)."""
    return "distance" in name or "path_length" in name or name.startswith("d_")


def _aggregate_names(metric_names: Sequence[str]) -> dict[str, str]:
    return {
        n: ("flag" if n in FLAG_METRICS else "final" if _is_final_metric(n) else "sum")
        for n in metric_names
    }


def _target_distance_key(metric_names: Sequence[str]) -> str | None:
    for cand in ("distance_to_target", "target_distance", "distance", "d_et", "dist_target"):
        if cand in metric_names:
            return cand
    cands = [n for n in metric_names if "distance" in n and "target" in n]
    return cands[0] if cands else None


def eval_rollout(eval_env, policy_fn, key, episodes: int, episode_length: int):
    """Runs ``episodes`` deterministic episodes; returns per-episode arrays (traceable).

    ``eval_env`` is the raw env wrapped with Brax's ``VmapWrapper`` and ``EpisodeWrapper``
    (no auto-reset: each env plays exactly one episode; steps after ``done`` are masked).
    Keys of the result: ``return``, ``episode_length`` and every env metric, aggregated
    as: flags (``success``, ``collision``) -- 1 if it occurred; distances and path
    lengths -- the value on the episode's last step; everything else (reward terms) --
    the sum over the episode.
    """
    state = eval_env.reset(jax.random.split(key, episodes))
    kinds = _aggregate_names(sorted(state.metrics))
    acc = {
        "return": jnp.zeros(episodes),
        "episode_length": jnp.zeros(episodes),
        **{n: (state.metrics[n] if k == "final" else jnp.zeros(episodes)) for n, k in kinds.items()},
    }
    active = jnp.ones(episodes)

    def body(carry, _):
        s, active, acc = carry
        action = policy_fn(s.obs)
        ns = eval_env.step(s, action)
        on = active > 0
        new = dict(acc)
        new["return"] = acc["return"] + jnp.where(on, ns.reward, 0.0)
        new["episode_length"] = acc["episode_length"] + on
        for n, k in kinds.items():
            v = ns.metrics[n].astype(jnp.float32)
            if k == "flag":
                new[n] = jnp.where(on, jnp.maximum(acc[n], (v > 0).astype(jnp.float32)), acc[n])
            elif k == "final":
                new[n] = jnp.where(on, v, acc[n])
            else:
                new[n] = acc[n] + jnp.where(on, v, 0.0)
        active = active * (1.0 - ns.done)
        return (ns, active, new), None

    (_, _, acc), _ = jax.lax.scan(body, (state, active, acc), None, length=episode_length)
    return acc


def summarize_eval(per_episode: Mapping[str, Any], axis: int = -1) -> dict[str, Any]:
    """Means over episodes with the canonical names ``success_rate``, ``collision_rate``,
    ``final_distance``, ``path_length``, ``return`` (others keep their env names)."""
    out = {k: jnp.mean(v, axis=axis) for k, v in per_episode.items()}
    names = list(per_episode)
    if "success" in out:
        out["success_rate"] = out.pop("success")
    if "collision" in out:
        out["collision_rate"] = out.pop("collision")
    dk = _target_distance_key(names)
    if dk is not None:
        out["final_distance"] = out[dk]
    return out


class CompiledProgram:
    """Compiles a program's per-seed ``init_one``/``train_iteration``/``eval_one``: vmapped
    over seeds, sharded on ``state_sharding``, jitted ahead of time, once.

    Subclasses set ``config``, ``abstract_state``, ``state_sharding``, ``seed_sharding``
    and ``_step = None`` before the first call (see :class:`Program`,
    :class:`mjxreward.offpolicy.OffPolicyProgram`).
    """

    def _set_env(self, config: TrainConfig, env: brax_envs.Env) -> TrainConfig:
        """Wraps ``env`` for training (Brax's episode/auto-reset wrappers) and for evaluation,
        and records its sizes; returns ``config``."""
        self.config = config
        self.raw_env = env
        self.episode_length = resolve_episode_length(config, env)
        self.env = brax_wrappers.wrap(env, episode_length=self.episode_length, action_repeat=1)
        self.eval_env = brax_wrappers.EpisodeWrapper(
            brax_wrappers.VmapWrapper(env), self.episode_length, 1
        )
        obs_size = env.observation_size
        if not isinstance(obs_size, int):
            raise ValueError(f"only flat array observations are supported, got {obs_size!r}")
        self.obs_size, self.action_size = int(obs_size), int(env.action_size)
        return config

    def compile(self) -> "CompiledProgram":
        if self._step is not None:
            return self
        t0 = time.perf_counter()
        keys = _seed_keys(self.config)
        self._init = jax.jit(
            lambda: jax.vmap(self.init_one)(keys), out_shardings=self.state_sharding
        )
        self._step = (
            jax.jit(
                jax.vmap(self.train_iteration),
                in_shardings=(self.state_sharding,),
                out_shardings=(self.state_sharding, self.seed_sharding),
                donate_argnums=0,
            )
            .lower(self.abstract_state)
            .compile()
        )
        self._eval = (
            jax.jit(
                jax.vmap(self.eval_one),
                in_shardings=(self.state_sharding,),
                out_shardings=self.seed_sharding,
            )
            .lower(self.abstract_state)
            .compile()
        )
        self.compile_seconds = time.perf_counter() - t0
        return self

    def init(self) -> Any:
        self.compile()
        return self._init()

    def step(self, state):
        self.compile()
        return self._step(state)

    def evaluate(self, state):
        self.compile()
        return self._eval(state)


class Program(CompiledProgram):
    """The compiled pieces of a run: per-seed functions, then vmapped, sharded and jitted.

    Attributes:
      init: ``() -> TrainState`` with a leading seed axis (compiled).
      step: ``TrainState -> (TrainState, metrics)``, one iteration of every seed.
      evaluate: ``TrainState -> metrics``, deterministic evaluation of every seed.
      train_iteration, eval_one, init_one: the per-seed pure functions.
      mesh, state_sharding: the device layout.
      compile_seconds: time spent compiling ``step`` (and ``evaluate``).
    """

    def __init__(self, config: TrainConfig, env: brax_envs.Env, devices=None):
        c = self._set_env(config, env)
        self.network = make_network(c, self.obs_size, self.action_size)
        self.make_policy = ppo_networks.make_inference_fn(self.network)
        tx = [optax.adam(c.learning_rate)]
        if c.max_grad_norm is not None:
            tx.insert(0, optax.clip_by_global_norm(c.max_grad_norm))
        self.optimizer = optax.chain(*tx)
        self.loss_fn = functools.partial(
            ppo_losses.compute_ppo_loss,
            ppo_network=self.network,
            entropy_cost=c.entropy_cost,
            discounting=c.discounting,
            reward_scaling=c.reward_scaling,
            gae_lambda=c.gae_lambda,
            clipping_epsilon=c.clipping_epsilon,
            normalize_advantage=c.normalize_advantage,
        )
        self.mesh = make_mesh(c.seeds, c.num_envs, devices)
        self._abstract = jax.eval_shape(jax.vmap(self.init_one), _seed_keys(c))
        self.state_sharding = state_shardings(self.mesh, self._abstract, c.num_envs)
        self.seed_sharding = NamedSharding(self.mesh, P("seed"))
        self.abstract_state = jax.tree.map(
            lambda a, s: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=s),
            self._abstract,
            self.state_sharding,
        )
        self.compile_seconds = 0.0
        self._step = None
        self._eval = None
        self._init = None

    # -- per-seed pure functions
    def init_one(self, key: jax.Array) -> TrainState:
        c = self.config
        k_pol, k_val, k_env, k_eval, k_train = jax.random.split(key, 5)
        params = ppo_losses.PPONetworkParams(
            policy=self.network.policy_network.init(k_pol),
            value=self.network.value_network.init(k_val),
        )
        normalizer = running_statistics.init_state(
            specs.Array((self.obs_size,), jnp.dtype("float32"))
        )
        env_state = self.env.reset(jax.random.split(k_env, c.num_envs))
        return TrainState(
            params=params,
            opt_state=self.optimizer.init(params),
            normalizer=normalizer,
            env_state=env_state,
            key=k_train,
            eval_key=k_eval,
            iteration=jnp.zeros((), jnp.int32),
        )

    def train_iteration(self, state: TrainState) -> tuple[TrainState, dict]:
        """One PPO/A2C iteration of one seed: unroll, update normaliser, epochs of SGD."""
        c = self.config
        key, k_unroll, k_sgd = jax.random.split(state.key, 3)
        policy = self.make_policy((state.normalizer, state.params.policy))
        env_state, data = acting.generate_unroll(
            self.env,
            state.env_state,
            policy,
            k_unroll,
            c.unroll_length,
            extra_fields=("truncation", "episode_metrics", "episode_done"),
        )
        # [T, E, ...] -> [E, T, ...] as compute_ppo_loss expects.
        data = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), data)
        ep_done = data.extras["state_extras"].pop("episode_done")
        ep_metrics = data.extras["state_extras"].pop("episode_metrics")
        n_done = jnp.sum(ep_done)
        denom = jnp.maximum(n_done, 1.0)
        metrics = {
            "train/episodes": n_done,
            "train/episode_return": jnp.sum(ep_metrics["sum_reward"] * ep_done) / denom,
        }
        if "success" in ep_metrics:
            metrics["train/success_rate"] = (
                jnp.sum(jnp.minimum(ep_metrics["success"], 1.0) * ep_done) / denom
            )
        normalizer = state.normalizer
        if c.normalize_observations:
            normalizer = running_statistics.update(normalizer, data.observation)

        def minibatch_step(carry, mb):
            opt_state, params, key = carry
            key, k_loss = jax.random.split(key)
            (_, m), grads = jax.value_and_grad(self.loss_fn, has_aux=True)(
                params, normalizer, mb, k_loss
            )
            updates, opt_state = self.optimizer.update(grads, opt_state, params)
            params = optax.apply_updates(params, updates)
            m["grad_norm"] = optax.tree.norm(grads)
            return (opt_state, params, key), m

        def epoch(carry, _):
            opt_state, params, key = carry
            key, k_perm, k_grad = jax.random.split(key, 3)
            shuffled = jax.tree.map(
                lambda x: jnp.reshape(
                    jax.random.permutation(k_perm, x), (c.num_minibatches, -1) + x.shape[1:]
                ),
                data,
            )
            (opt_state, params, _), m = jax.lax.scan(
                minibatch_step, (opt_state, params, k_grad), shuffled
            )
            return (opt_state, params, key), m

        (opt_state, params, _), m = jax.lax.scan(
            epoch, (state.opt_state, state.params, k_sgd), None, length=c.num_epochs
        )
        loss_finite = jnp.all(jnp.isfinite(m["total_loss"]))
        params_finite = jnp.all(
            jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(params)])
        )
        metrics.update({f"loss/{k}": jnp.mean(v) for k, v in m.items()})
        metrics["finite/loss"] = loss_finite
        metrics["finite/params"] = params_finite
        new_state = TrainState(
            params=params,
            opt_state=opt_state,
            normalizer=normalizer,
            env_state=env_state,
            key=key,
            eval_key=state.eval_key,
            iteration=state.iteration + 1,
        )
        return new_state, metrics

    def eval_one(self, state: TrainState) -> dict:
        """Deterministic evaluation of one seed (fresh episodes per iteration)."""
        c = self.config
        key = jax.random.fold_in(state.eval_key, state.iteration)
        policy = self.make_policy((state.normalizer, state.params.policy), deterministic=True)
        per_ep = eval_rollout(
            self.eval_env, lambda o: policy(o, key)[0], key, c.eval_episodes, self.episode_length
        )
        return summarize_eval(per_ep)

    # -- compiled, vmapped, sharded programs
def resolve_episode_length(config: TrainConfig, env) -> int:
    if config.episode_length is not None:
        return int(config.episode_length)
    return int(getattr(env, "episode_length", 200))


def make_network(config: TrainConfig, obs_size: int, action_size: int):
    """The networks of ``config``: Brax's ``PPONetworks`` (on-policy) or those of
    :func:`mjxreward.offpolicy.make_networks`; each has a ``policy_network``."""
    if config.algorithm in OFF_POLICY:
        from mjxreward import offpolicy

        return offpolicy.make_networks(config, obs_size, action_size)
    normalize = (
        running_statistics.normalize if config.normalize_observations else (lambda x, y: x)
    )
    return ppo_networks.make_ppo_networks(
        obs_size,
        action_size,
        preprocess_observations_fn=normalize,
        policy_hidden_layer_sizes=config.policy_hidden,
        value_hidden_layer_sizes=config.value_hidden,
    )


def _seed_keys(config: TrainConfig) -> jax.Array:
    return jnp.stack([jax.random.PRNGKey(config.seed + i) for i in range(config.seeds)])


def make_mesh(seeds: int, num_envs: int, devices=None) -> Mesh:
    """A ``('seed', 'env')`` mesh: seeds over as many devices as divide them, the rest of
    the devices (when they divide ``num_envs``) over the env axis."""
    devices = list(jax.devices() if devices is None else devices)
    d_seed, d_env = mesh_shape(seeds, num_envs, len(devices))
    used = devices[: d_seed * d_env]
    return Mesh(np.array(used, dtype=object).reshape(d_seed, d_env), ("seed", "env"))


def mesh_shape(seeds: int, num_envs: int, num_devices: int) -> tuple[int, int]:
    """``(seed, env)`` mesh extents: ``gcd(seeds, n)`` devices over seeds, then as many of
    the remaining factor as divide ``num_envs`` over envs (devices beyond stay idle)."""
    d_seed = math.gcd(seeds, num_devices)
    return d_seed, math.gcd(num_envs, num_devices // d_seed)


def state_shardings(mesh: Mesh, abstract: TrainState, num_envs: int):
    """Seed axis over ``'seed'``; env-batch leaves additionally over ``'env'``."""
    seed = NamedSharding(mesh, P("seed"))
    env_spec = NamedSharding(mesh, P("seed", "env"))

    def env_leaf(x):
        return env_spec if (x.ndim >= 2 and x.shape[1] == num_envs) else seed

    return TrainState(
        params=jax.tree.map(lambda _: seed, abstract.params),
        opt_state=jax.tree.map(lambda _: seed, abstract.opt_state),
        normalizer=jax.tree.map(lambda _: seed, abstract.normalizer),
        env_state=jax.tree.map(env_leaf, abstract.env_state),
        key=seed,
        eval_key=seed,
        iteration=seed,
    )


_PROGRAM_CACHE: dict[Any, Program] = {}


def make_program(config: TrainConfig, env: brax_envs.Env | None = None, devices=None,
                 cache: bool = True) -> Program:
    """Builds (does not yet compile) the program of ``config``.

    Programs are cached per process by everything that shapes them (the config's
    fingerprint, ``eval_episodes``, the scene factory and the devices), so repeated runs
    of one configuration in a process (a resumed run, an experiment grid) compile once.
    An explicit ``env`` bypasses the cache.
    """
    cls = Program
    if config.algorithm in OFF_POLICY:
        from mjxreward.offpolicy import OffPolicyProgram as cls  # noqa: N813
    if env is not None or not cache:
        return cls(config, make_env(config) if env is None else env, devices)
    devs = tuple(jax.devices() if devices is None else devices)
    # The factory itself, not its id(): the key holds a reference, so a replaced factory's
    # id can never be reused by a new one and hit a stale program.
    key = (json.dumps(ckpt_lib.stable_json(config.fingerprint()), sort_keys=True),
           config.eval_episodes, _SCENES[config.scene], tuple((d.process_index, d.id) for d in devs))
    if key not in _PROGRAM_CACHE:
        _PROGRAM_CACHE[key] = cls(config, make_env(config), list(devs))
    return _PROGRAM_CACHE[key]


def initialize_distributed(coordinator: str, num_processes: int, process_id: int,
                           cpu_collectives: str | None = "gloo") -> None:
    """Multi-process runs: JAX's own ``jax.distributed.initialize`` (call before anything
    touches a device). On CPU, cross-process collectives need an implementation
    (``gloo``)."""
    if cpu_collectives:
        jax.config.update("jax_cpu_collectives_implementation", cpu_collectives)
    jax.distributed.initialize(coordinator, num_processes, process_id)


def _to_host(tree):
    leaves = jax.tree.leaves(tree)
    if any(isinstance(x, jax.Array) and not x.is_fully_addressable for x in leaves):
        from jax.experimental import multihost_utils

        return jax.tree.map(np.asarray, multihost_utils.process_allgather(tree, tiled=True))
    return jax.tree.map(np.asarray, jax.device_get(tree))


# ----------------------------------------------------------------------------- run dir


def _versions() -> dict:
    out = {"python": sys.version.split()[0]}
    for mod in ("jax", "jaxlib", "brax", "mujoco", "mujoco_mjx", "flax", "optax",
                "orbax.checkpoint", "numpy", "lifelines", "rliable", "mjxreward"):
        try:
            from importlib import metadata

            name = {"orbax.checkpoint": "orbax-checkpoint", "mujoco_mjx": "mujoco-mjx"}.get(mod, mod)
            out[mod] = metadata.version(name)
        except Exception:  # noqa: BLE001
            out[mod] = None
    return out


def _git_revision() -> dict:
    root = Path(__file__).resolve().parent.parent
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=10).stdout.strip() or None
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip() != ""
    except Exception:  # noqa: BLE001
        return {"revision": None, "dirty": None}
    return {"revision": rev, "dirty": dirty if rev else None}


def _read_jsonl(path: Path) -> list[dict]:
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if line:
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                pass  # a line cut by a kill
    return rows


class _Progress:
    """Rich progress bar on a terminal; plain lines (one per evaluation) otherwise."""

    def __init__(self, total_steps: int, start_steps: int, enabled: bool = True):
        self.total, self.start = total_steps, start_steps
        self.t0 = time.perf_counter()
        self.enabled = enabled
        self._bar = None
        if enabled and sys.stdout.isatty():
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                       TimeElapsedColumn, TimeRemainingColumn)

            self._bar = Progress(
                TextColumn("[bold]train"), BarColumn(), MofNCompleteColumn(),
                TextColumn("steps  success {task.fields[success]}"),
                TextColumn("{task.fields[sps]} steps/s"), TimeElapsedColumn(),
                TextColumn("ETA"), TimeRemainingColumn(),
            )
            self._bar.start()
            self._task = self._bar.add_task("train", total=total_steps, completed=start_steps,
                                            success="-", sps="-")

    def _sps(self, steps):
        dt = time.perf_counter() - self.t0
        return (steps - self.start) / dt if dt > 0 else 0.0

    def update(self, steps: int, success: float | None = None, line: str | None = None):
        if not self.enabled:
            return
        sps = self._sps(steps)
        if self._bar is not None:
            kw = {"sps": f"{sps:,.0f}"}
            if success is not None:
                kw["success"] = f"{success:.2f}"
            self._bar.update(self._task, completed=steps, **kw)
            if line:
                self._bar.console.log(line)
        elif line:
            left = (self.total - steps) / sps if sps > 0 else float("nan")
            eta = f"{left:.0f}s" if math.isfinite(left) else "-"
            print(f"{line}  {sps:,.0f} steps/s  ETA {eta}", flush=True)

    def log(self, line: str):
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.console.log(line)
        else:
            print(line, flush=True)

    def close(self):
        if self._bar is not None:
            self._bar.stop()


# ----------------------------------------------------------------------------- result


@dataclasses.dataclass
class TrainResult:
    """What :func:`train` returns.

    Attributes:
      config: the resolved config.
      run_dir: the run directory (``None`` without one).
      iterations: completed iterations; ``env_steps`` the env steps per seed.
      metrics: the last evaluation of each seed (list, one dict per seed).
      history: every evaluation row (as in ``metrics.jsonl``).
      params: host copy of the stacked (leading seed axis) ``PPONetworkParams``
        (off-policy: ``mjxreward.offpolicy.OffPolicyParams``).
      normalizer: host copy of the stacked normaliser state.
      interrupted: stopped by SIGINT/SIGTERM (a checkpoint was saved).
      compile_seconds, wall_seconds: timings of this call.
    """

    config: TrainConfig
    run_dir: str | None
    iterations: int
    env_steps: int
    metrics: list[dict]
    history: list[dict]
    params: Any
    normalizer: Any
    interrupted: bool
    compile_seconds: float
    wall_seconds: float
    obs_size: int
    action_size: int

    def policy_for(self, seed_index: int = 0) -> Callable[[jax.Array], jax.Array]:
        """Jitted deterministic ``obs -> action`` of seed ``seed_index`` (normaliser applied)."""
        network = make_network(self.config, self.obs_size, self.action_size)
        pick = lambda x: jnp.asarray(x[seed_index])  # noqa: E731
        return _policy_fn(network, jax.tree.map(pick, self.normalizer),
                          jax.tree.map(pick, self.params.policy))

    @property
    def policy(self) -> Callable[[jax.Array], jax.Array]:
        """The policy of the first seed (use :meth:`policy_for` for another)."""
        return self.policy_for(0)


def _policy_fn(network, normalizer, policy_params):
    if isinstance(network, ppo_networks.PPONetworks):
        make = ppo_networks.make_inference_fn(network)
    else:
        from mjxreward import offpolicy

        make = offpolicy.make_inference_fn(network)
    pol = make((normalizer, policy_params), deterministic=True)
    key = jax.random.PRNGKey(0)
    return jax.jit(lambda obs: pol(obs, key)[0])


# ----------------------------------------------------------------------------- train


def _eval_rows(cfg: TrainConfig, ev: dict, iteration: int, wall: float) -> list[dict]:
    rows = []
    for i in range(cfg.seeds):
        row = {
            "seed": cfg.seed + i,
            "seed_index": i,
            "iteration": int(iteration),
            "env_steps": int(iteration) * cfg.steps_per_iteration,
        }
        for k in ("success_rate", "collision_rate", "final_distance", "path_length", "return",
                  "episode_length"):
            if k in ev:
                row[k] = float(ev[k][i])
        for k in sorted(ev):
            if k not in row:
                row[k] = float(ev[k][i])
        row["wall_time"] = round(wall, 3)
        rows.append(row)
    return rows


def train(
    config: TrainConfig | None = None,
    run_dir: str | os.PathLike | None = None,
    resume: bool = False,
    *,
    verbose: bool = True,
    devices: Sequence[Any] | None = None,
    handle_signals: bool = True,
    callback: Callable[[int, dict], None] | None = None,
) -> TrainResult:
    """Trains ``config.seeds`` seeds of ``config`` together; see the module docstring.

    Args:
      config: the run (default ``TrainConfig()``: scene A, SA reward, PPO).
      run_dir: where config, metrics, TensorBoard events, checkpoints and the learning
        curve go (``None``: nothing written, no checkpoints).
      resume: continue from the latest checkpoint in ``run_dir`` (starts afresh when it
        has none). Without it, a ``run_dir`` that already holds checkpoints is refused.
      verbose: progress output (rich bar on a terminal, lines otherwise).
      devices: devices to lay the mesh over (default: all, across processes).
      handle_signals: turn SIGINT/SIGTERM into "checkpoint, then return" while training.
      callback: called as ``callback(iteration, metrics)`` after every iteration (and
        its evaluation/checkpoint) with the host copy of the per-seed training metrics.

    Raises:
      ValueError: bad config, or a run dir / checkpoint that does not fit (mismatched or
        corrupted checkpoints raise :class:`mjxreward.checkpoint.CheckpointError`).
      NonFiniteError: a loss or parameter became non-finite (the run stops; the last
        good checkpoint is kept).
    """
    cfg = TrainConfig() if config is None else config
    cfg.validate()
    t_start = time.perf_counter()
    is_main = jax.process_index() == 0
    out = Path(run_dir) if run_dir is not None else None
    checkpointer = None
    program = make_program(cfg, None, devices)
    fingerprint = {**cfg.fingerprint(), "obs_size": program.obs_size,
                   "action_size": program.action_size, "episode_length": program.episode_length}
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        checkpointer = ckpt_lib.Checkpointer(out / "checkpoints", fingerprint, cfg.checkpoint_keep)
        if not resume and checkpointer.latest_step() is not None:
            raise ValueError(
                f"run_dir {str(out)!r} already holds checkpoints (latest iteration "
                f"{checkpointer.latest_step()}); pass resume=True to continue it or choose "
                "another run_dir"
            )
    progress_total = cfg.iterations * cfg.steps_per_iteration

    # -- state: restored or fresh
    state, wall_offset, restored_at = None, 0.0, None
    if checkpointer is not None and resume and checkpointer.latest_step() is not None:
        checkpointer.read_meta()  # refuse a mismatch before compiling anything
        program.compile()
        state, meta = checkpointer.restore(program.abstract_state)
        restored_at = int(meta["step"])
        wall_offset = float(meta.get("wall_time", 0.0))
    else:
        program.compile()
        state = program.init()
    iteration = int(_to_host(state.iteration)[0])

    # -- run dir outputs
    writer, metrics_path = None, None
    history: list[dict] = []
    if out is not None and is_main:
        (out / "config.json").write_text(json.dumps({
            "config": cfg.to_dict(),
            "obs_size": program.obs_size,
            "action_size": program.action_size,
            "episode_length": program.episode_length,
            "iterations": cfg.iterations,
            "steps_per_iteration": cfg.steps_per_iteration,
            "devices": [str(d) for d in program.mesh.devices.flat],
            "mesh": dict(program.mesh.shape),
            "process_count": jax.process_count(),
            "versions": _versions(),
            "git": _git_revision(),
        }, indent=2, default=str))
        metrics_path = out / "metrics.jsonl"
        history = [r for r in _read_jsonl(metrics_path) if r.get("iteration", 0) <= iteration]
        metrics_path.write_text("".join(json.dumps(r) + "\n" for r in history))
        try:
            from tensorboardX import SummaryWriter

            writer = SummaryWriter(str(out / "tb"), purge_step=(iteration * cfg.steps_per_iteration
                                                               if restored_at else None))
        except Exception as e:  # noqa: BLE001
            print(f"TensorBoard disabled: {e}", file=sys.stderr)

    progress = _Progress(progress_total, iteration * cfg.steps_per_iteration, verbose and is_main)
    if restored_at is not None:
        progress.log(f"resumed {out} from the checkpoint of iteration {restored_at}")
    progress.log(
        f"{cfg.scene}/{cfg.reward}/{cfg.algorithm}: {cfg.seeds} seed(s) x {cfg.num_envs} envs, "
        f"{cfg.iterations} iterations of {cfg.steps_per_iteration} steps; compiled in "
        f"{program.compile_seconds:.1f}s on mesh {dict(program.mesh.shape)}"
    )

    last_eval: list[dict] = []

    def emit(rows: list[dict]):
        nonlocal last_eval
        last_eval = rows
        history.extend(rows)
        if metrics_path is not None:
            with metrics_path.open("a") as f:
                for r in rows:
                    f.write(json.dumps(r) + "\n")
        if writer is not None:
            step = rows[0]["env_steps"]
            numeric = [k for k, v in rows[0].items() if isinstance(v, float)
                       and k not in ("wall_time",)]
            for k in numeric:
                vals = [r[k] for r in rows]
                writer.add_scalar(f"eval_mean/{k}", float(np.mean(vals)), step)
                for r in rows:
                    writer.add_scalar(f"eval_seed{r['seed']}/{k}", r[k], step)
            writer.flush()

    def do_eval(state, iteration):
        ev = _to_host(program.evaluate(state))
        rows = _eval_rows(cfg, ev, iteration, wall_offset + time.perf_counter() - t_start)
        emit(rows)
        sr = [r.get("success_rate", float("nan")) for r in rows]
        ret = [r["return"] for r in rows]
        progress.update(
            iteration * cfg.steps_per_iteration,
            float(np.mean(sr)),
            f"iter {iteration}/{cfg.iterations}  steps {iteration * cfg.steps_per_iteration:,}"
            f"  success {np.mean(sr):.3f}  return {np.mean(ret):.2f}",
        )

    def save(state, iteration):
        if checkpointer is None:
            return
        checkpointer.save(
            iteration, state, {"normalizer": state.normalizer, "policy": state.params.policy},
            {"wall_time": wall_offset + time.perf_counter() - t_start,
             "env_steps": iteration * cfg.steps_per_iteration},
        )

    if iteration == 0 or not any(r.get("iteration") == iteration for r in history):
        do_eval(state, iteration)

    # -- signals
    stop = {"sig": None}
    old_handlers = {}
    if handle_signals and threading.current_thread() is threading.main_thread():
        def on_signal(signum, frame):  # noqa: ARG001
            stop["sig"] = signum

        for sig in (signal.SIGINT, signal.SIGTERM):
            old_handlers[sig] = signal.signal(sig, on_signal)

    interrupted = False
    try:
        while iteration < cfg.iterations:
            state, m = program.step(state)
            iteration += 1
            m = _to_host(m)
            bad = ~(m["finite/loss"] & m["finite/params"])
            if bad.any():
                seeds_bad = [cfg.seed + int(i) for i in np.flatnonzero(bad)]
                what = "loss" if not m["finite/loss"].all() else "parameters"
                last = checkpointer.latest_step() if checkpointer else None
                where = (f"the last good checkpoint (iteration {last}) is kept in "
                         f"{checkpointer.directory}" if last is not None else "no checkpoint was written")
                raise NonFiniteError(
                    f"training stopped: non-finite {what} at iteration {iteration} "
                    f"(env step {iteration * cfg.steps_per_iteration}) for seed(s) {seeds_bad}; "
                    f"{where}. Lower the learning rate or check the environment for NaNs."
                )
            progress.update(iteration * cfg.steps_per_iteration)
            if iteration % cfg.eval_interval == 0 or iteration == cfg.iterations:
                do_eval(state, iteration)
            if stop["sig"] is not None:
                save(state, iteration)
                interrupted = True
                progress.log(
                    f"received {signal.Signals(stop['sig']).name}: saved the checkpoint of "
                    f"iteration {iteration} and stopped; resume with resume=True"
                )
                break
            if iteration % cfg.checkpoint_interval == 0 or iteration == cfg.iterations:
                save(state, iteration)
            if callback is not None:
                callback(iteration, m)
    finally:
        for sig, h in old_handlers.items():
            signal.signal(sig, h)
        progress.close()
        if writer is not None:
            writer.close()
        if checkpointer is not None:
            checkpointer.close()

    if not last_eval:
        last_eval = [r for r in history if r.get("iteration") == iteration][-cfg.seeds:]
    if out is not None and is_main:
        try:
            from mjxreward.plots import learning_curve_png

            learning_curve_png(history, out / "learning_curve.png",
                               title=f"{cfg.scene}/{cfg.reward}/{cfg.algorithm}")
        except Exception as e:  # noqa: BLE001 -- a plot never fails a run
            progress.log(f"learning curve not written: {type(e).__name__}: {e}")
    host = _to_host({"params": state.params, "normalizer": state.normalizer})
    return TrainResult(
        config=cfg,
        run_dir=str(out) if out is not None else None,
        iterations=iteration,
        env_steps=iteration * cfg.steps_per_iteration,
        metrics=last_eval,
        history=history,
        params=host["params"],
        normalizer=host["normalizer"],
        interrupted=interrupted,
        compile_seconds=program.compile_seconds,
        wall_seconds=time.perf_counter() - t_start,
        obs_size=program.obs_size,
        action_size=program.action_size,
    )


# ----------------------------------------------------------------------------- policies


def _read_run_config(run_dir: Path) -> tuple[TrainConfig, dict]:
    path = Path(run_dir) / "config.json"
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: is {run_dir} a training run directory?")
    raw = json.loads(path.read_text())
    return TrainConfig.from_dict(raw["config"]), raw


def load_policy(run_dir: str | os.PathLike, seed_index: int = 0, step: int | None = None):
    """Jitted deterministic ``obs -> action`` (normaliser applied) of seed ``seed_index``
    from the latest (or ``step``) checkpoint of ``run_dir``."""
    run_dir = Path(run_dir)
    cfg, raw = _read_run_config(run_dir)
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

        return jax.vmap(one)(_seed_keys(cfg))

    abstract = jax.tree.map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=dev),
                            jax.eval_shape(abstract_policy))
    checkpointer = ckpt_lib.Checkpointer(run_dir / "checkpoints", fp, cfg.checkpoint_keep)
    try:
        pol, _ = checkpointer.restore_policy(abstract, step)
    finally:
        checkpointer.close()
    pick = lambda x: x[seed_index]  # noqa: E731
    return _policy_fn(network, jax.tree.map(pick, pol["normalizer"]),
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
        run_cfg, _ = _read_run_config(Path(run_dir_or_policy))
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
