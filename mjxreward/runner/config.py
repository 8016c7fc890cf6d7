"""What a training run is: :class:`TrainConfig` and the per-algorithm presets.

Algorithms (``TrainConfig.algorithm``), the paper's rows:

* ``"ppo"`` serves the paper's **DPPO** row (distributed PPO): many parallel envs feed one
  learner, clipped surrogate objective, several epochs of minibatch SGD per batch.
  DPPO's "distributed" part is exactly what the env batch (and devices) give here.
* ``"a2c"`` serves the paper's **A3C** row. A3C's asynchronous workers are replaced by the
  synchronous advantage actor-critic (A2C), which the A3C literature found to match it: one
  gradient step per batch (1 epoch, 1 minibatch), no clipping (epsilon 1e9, so the ratio
  is never clipped; with one on-policy step the surrogate's gradient is the policy
  gradient), n-step returns bootstrapped by the critic (GAE lambda = 1), no advantage
  normalisation, and a larger learning rate.
* ``"ddpg"`` (the paper's **DDPG** row) and ``"sac"`` (Brax's SAC): off-policy, replay
  buffer per seed, target networks (:mod:`mjxreward.agents.offpolicy`).

Validation happens on construction, before anything is traced, and names the bad value
and what is allowed.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, Mapping

import numpy as np

from mjxreward.envs.registry import scenes
from mjxreward.rewards import REWARDS, RewardParams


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
    # Paper row "DDPG" (mjxreward.agents.offpolicy): replay buffer, Polyak targets, Gaussian noise.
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
    # Brax's SAC (mjxreward.agents.offpolicy): not a paper row, the stochastic modern variant.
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

#: Algorithms trained by :mod:`mjxreward.agents.offpolicy` (replay buffer, target networks).
OFF_POLICY = ("ddpg", "sac")

#: ``TrainConfig`` fields only the off-policy algorithms use; ``None`` (their default, kept
#: by the on-policy presets) leaves them out of ``fingerprint()``, so on-policy checkpoints
#: written before these fields existed still match.
OFF_POLICY_FIELDS = ("critic_learning_rate", "batch_size", "max_replay_size",
                     "min_replay_size", "tau", "exploration_noise", "grad_updates_per_step")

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
        (mjxreward.agents.offpolicy).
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

        need(self.scene in scenes(), f"unknown scene {self.scene!r}; choose one of {sorted(scenes())}")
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
