"""What a training run is: :class:`TrainConfig`.

``TrainConfig.algorithm`` names an agent of the registry (:mod:`mjxreward.runner.registry`):
each agent's own module gives its preset (the values of the fields left ``None``), the
fields only it reads and its checks on them. The built-in agents, the paper's rows:
``"ppo"`` (DPPO), ``"a2c"`` (A3C, as synchronous A2C), ``"ddpg"`` (DDPG) and ``"sac"``
(Brax's SAC, not a paper row); see :mod:`mjxreward.agents`.

Validation happens on construction, before anything is traced, and names the bad value
and what is allowed.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from typing import Any, Mapping

import numpy as np

from mjxreward.envs.registry import scenes
from mjxreward.rewards import PBRS_REWARDS, REWARDS, RewardParams
from mjxreward.runner import registry

#: ``TrainConfig`` fields added after the first checkpoints were written; ``None`` (their
#: default, kept by the presets that do not read them) leaves them out of
#: ``fingerprint()``, so checkpoints written before these fields existed still match.
LATE_FIELDS = ("critic_learning_rate", "batch_size", "max_replay_size",
               "min_replay_size", "tau", "exploration_noise", "grad_updates_per_step",
               "population", "n_step", "policy_delay", "target_noise", "target_noise_clip")


def __getattr__(name: str):
    # Derived from the registry on use, so importing this module loads no agent.
    if name == "ALGORITHMS":  # algorithm -> its preset
        return {n: dict(a.preset) for n, a in registry.agents().items()}
    if name == "OFF_POLICY":  # the replay-buffer algorithms
        return tuple(n for n, a in registry.agents().items() if a.replay)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# ----------------------------------------------------------------------------- checks


def need(ok: bool, msg: str) -> None:
    """Raises ``ValueError(msg)`` unless ``ok``."""
    if not ok:
        raise ValueError(msg)


def _is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


def check_int(config, name: str, lo: int) -> None:
    """``config.<name>`` is an integer >= ``lo``, else a ``ValueError`` naming it."""
    v = getattr(config, name)
    need(_is_int(v) and v >= lo, f"{name} must be an integer >= {lo}, got {v!r}")


def check_number(config, name: str, allow_zero: bool = False, upper: float | None = None) -> None:
    """``config.<name>`` is a finite number > 0 (>= 0 with ``allow_zero``), at most
    ``upper`` when given, else a ``ValueError`` naming it."""
    v = getattr(config, name)
    ok = isinstance(v, (int, float, np.number)) and not isinstance(v, bool) and math.isfinite(v)
    ok = ok and (v >= 0 if allow_zero else v > 0) and (upper is None or v <= upper)
    rng = f"{'>= 0' if allow_zero else '> 0'}" + (f" and <= {upper}" if upper else "")
    need(ok, f"{name} must be a finite number {rng}, got {v!r}")


def check_bool(config, name: str) -> None:
    """``config.<name>`` is a bool, else a ``ValueError`` naming it."""
    v = getattr(config, name)
    need(isinstance(v, bool), f"{name} must be a bool, got {v!r}")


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
      algorithm: a registered agent (mjxreward.runner.registry): "ppo" (paper's DPPO
        row), "a2c" (paper's A3C row), "ddpg" (paper's DDPG row) or "sac" (Brax's SAC);
        the last two learn off-policy from a replay buffer.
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
      n_step: off-policy: rewards the critic's target sums before it bootstraps (the
        discounted sum of up to n_step rewards of one episode, then gamma^n times the
        target critic); 1 is the one-step target (the presets' value).
      policy_delay: TD3: critic steps per actor (and target) step.
      target_noise: TD3: std of the Gaussian added to the target action.
      target_noise_clip: TD3: the bound of that noise.
      population: PPO/A2C: settings trained side by side in the same compiled program,
        ``{field: [values]}`` over ``learning_rate``, ``entropy_cost``,
        ``clipping_epsilon``, ``discounting``, ``gae_lambda``; the members are the
        Cartesian product (in the order given), each trained on the run's ``seeds``
        seeds (the same keys for every member). ``None``: one member, the fields' own
        values. ``runs`` = members x seeds is the program's leading axis.

    >>> cfg = TrainConfig(scene="B", reward="subtask", seeds=2)
    >>> cfg.algorithm, cfg.learning_rate, cfg.steps_per_iteration  # PPO's preset fills None
    ('ppo', 0.0003, 5120)
    >>> grid = cfg.replace(population={"learning_rate": [1e-4, 3e-4], "entropy_cost": [1e-3, 1e-2]})
    >>> grid.runs  # 4 settings x 2 seeds, one compiled program
    8
    >>> TrainConfig(reward="nope")
    Traceback (most recent call last):
    ValueError: unknown reward 'nope'; choose one of [...]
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
    # -- off-policy (ddpg, sac) only; None for ppo/a2c (see LATE_FIELDS)
    critic_learning_rate: float | None = None
    batch_size: int | None = None
    max_replay_size: int | None = None
    min_replay_size: int | None = None
    tau: float | None = None
    exploration_noise: float | None = None
    grad_updates_per_step: int | None = None
    population: dict[str, Any] | None = None
    n_step: int | None = None
    policy_delay: int | None = None
    target_noise: float | None = None
    target_noise_clip: float | None = None

    def __post_init__(self):
        set_ = functools.partial(object.__setattr__, self)
        agent = registry.get_agent(self.algorithm)  # unknown: the error lists the known
        for k, v in agent.preset.items():
            if getattr(self, k) is None:
                set_(k, v)
        set_("policy_hidden", tuple(self.policy_hidden))
        set_("value_hidden", tuple(self.value_hidden))
        set_("reward_overrides", dict(self.reward_overrides or {}))
        set_("env_overrides", dict(self.env_overrides or {}))
        if self.population is not None:
            set_("population", {str(k): list(v) if isinstance(v, (list, tuple)) else v
                                for k, v in dict(self.population).items()})
        if isinstance(self.reward, str):
            set_("reward", self.reward.lower())
        if self.reward in PBRS_REWARDS and "shaping_discount" not in self.reward_overrides:
            # The shaping keeps the optimal policy only at the learner's own gamma.
            self.reward_overrides["shaping_discount"] = self.discounting
        self.validate()

    def validate(self) -> None:
        """Raises ``ValueError`` naming the bad value and what is allowed (no compiling):
        the fields every agent reads here, then the algorithm's own checks."""
        agent = registry.get_agent(self.algorithm)
        need(self.scene in scenes(), f"unknown scene {self.scene!r}; choose one of {sorted(scenes())}")
        need(self.reward in REWARDS, f"unknown reward {self.reward!r}; choose one of {sorted(REWARDS)}")
        if self.reward in PBRS_REWARDS:
            got = self.reward_overrides.get("shaping_discount")
            need(got == self.discounting,
                 f"reward_overrides shaping_discount ({got!r}) must equal discounting "
                 f"({self.discounting!r}) for the potential-based reward {self.reward!r}")
        for name in ("seeds", "timesteps", "num_envs", "unroll_length", "eval_interval",
                     "eval_episodes", "checkpoint_interval", "checkpoint_keep"):
            check_int(self, name, 1)
        need(self.episode_length is None or (_is_int(self.episode_length) and self.episode_length >= 1),
             f"episode_length must be None or an integer >= 1, got {self.episode_length!r}")
        need(_is_int(self.seed) and self.seed >= 0, f"seed must be an integer >= 0, got {self.seed!r}")
        for name in ("policy_hidden", "value_hidden"):
            v = getattr(self, name)
            need(
                len(v) >= 1 and all(_is_int(h) and h >= 1 for h in v),
                f"{name} must be a non-empty tuple of positive integers, got {v!r}",
            )
        check_number(self, "learning_rate")
        check_number(self, "entropy_cost", allow_zero=True)
        check_number(self, "discounting", upper=1.0)
        check_number(self, "reward_scaling")
        if self.max_grad_norm is not None:
            check_number(self, "max_grad_norm")
        check_bool(self, "normalize_observations")
        for name, owners in registry.agent_fields().items():
            need(name in agent.fields or getattr(self, name) is None,
                 f"{name} is not read by algorithm {self.algorithm!r} (it is a field of "
                 f"{', '.join(owners)}); leave it unset, got {getattr(self, name)!r}")
        if agent.validate is not None:
            agent.validate(self)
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
    def members(self) -> list[dict[str, Any]]:
        """The population's members, each ``{field: value}`` (``[{}]`` without one)."""
        if not self.population:
            return [{}]
        names = list(self.population)
        return [dict(zip(names, vals)) for vals in itertools.product(*self.population.values())]

    @property
    def runs(self) -> int:
        """Trainings in the program: population members x seeds (run r is member
        ``r // seeds`` on seed ``seed + r % seeds``)."""
        return len(self.members()) * self.seeds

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
        for k in LATE_FIELDS:  # unset: as before these fields existed
            if d[k] is None:
                d.pop(k)
        if d.get("n_step") == 1:  # one-step targets: the runs from before n-step returns
            d.pop("n_step")
        return d

    def checkpoint_fingerprint(self, obs_size: int, action_size: int, episode_length: int) -> dict:
        """What a checkpoint of this run is stamped with and must match on restore: the
        :meth:`fingerprint` and the env's sizes (one definition for saving and loading)."""
        return {**self.fingerprint(), "obs_size": int(obs_size), "action_size": int(action_size),
                "episode_length": int(episode_length)}

    def replace(self, **kw) -> "TrainConfig":
        return dataclasses.replace(self, **kw)


registry.declare_config_fields(f.name for f in dataclasses.fields(TrainConfig))
