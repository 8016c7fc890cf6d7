"""What a training run is: :class:`TrainConfig`, and the base of each agent's settings.

A :class:`TrainConfig` holds the fields every agent reads (scene, reward, budget, networks,
discount, logging) and one ``agent`` field: the chosen algorithm's own settings, an
:class:`AgentSettings` subclass that the agent's module defines with its defaults (its
preset) and its checks. ``TrainConfig.algorithm`` names the agent in the registry
(:mod:`mjxreward.runner.registry`). The built-in agents, the paper's rows: ``"ppo"``
(DPPO), ``"a2c"`` (A3C, as synchronous A2C), ``"ddpg"`` (DDPG); and ``"sac"`` (Brax's SAC)
and ``"td3"``, not paper rows; see :mod:`mjxreward.agents`.

A new agent with a setting of its own adds the field to its own settings class; nothing
here changes. Validation happens on construction, before anything is traced, and names
the bad value and what is allowed.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import itertools
import math
from typing import Any, Mapping

import numpy as np

from mjxreward.envs.registry import scenes
from mjxreward.rewards import PBRS_REWARDS, REWARDS, RewardParams
from mjxreward.runner import registry

#: The fields of a run's fingerprint that are the env's, not the config's
#: (:meth:`TrainConfig.checkpoint_fingerprint`).
ENV_SIZES = ("obs_size", "action_size", "episode_length")


def __getattr__(name: str):
    # Derived from the registry on use, so importing this module loads no agent.
    if name == "ALGORITHMS":  # algorithm -> its preset (its settings' defaults)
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


# ----------------------------------------------------------------------------- settings


@dataclasses.dataclass(frozen=True)
class AgentSettings:
    """The settings of one agent: the base of each agent's own settings dataclass.

    A subclass (frozen, like this one) lists the agent's settings with their defaults (the
    agent's preset) and extends :meth:`validate`. A setting may not share a name with a
    ``TrainConfig`` field (the registry refuses it).

    >>> @dataclasses.dataclass(frozen=True)
    ... class Steps(AgentSettings):
    ...     step_size: float = 0.1
    >>> Steps().replace(step_size=0.2).to_dict()
    {'step_size': 0.2}
    """

    def validate(self, config: "TrainConfig") -> None:
        """Raises ``ValueError`` naming a bad value and what is allowed (no compiling).

        Args:
          config: the whole run, for checks that involve its shared fields (``num_envs``,
            ``timesteps``, ...).
        """

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The settings' field names, in order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    def to_dict(self) -> dict[str, Any]:
        """``{field: value}`` in field order (not recursive: values stay as they are)."""
        return {n: getattr(self, n) for n in self.names()}

    def replace(self, **kw) -> "AgentSettings":
        return dataclasses.replace(self, **kw)


# ----------------------------------------------------------------------------- config


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training run (frozen; validated on construction).

    The fields below are read by every agent. ``agent`` holds the chosen algorithm's own
    settings (its module's :class:`AgentSettings` subclass; ``None`` gives its defaults,
    the agent's preset). They can also be given flat, by name, as in
    ``TrainConfig(algorithm="ddpg", batch_size=128)``, and read flat (``cfg.batch_size``
    is ``cfg.agent.batch_size``); a name the chosen agent does not have is refused, naming
    the agents that have it. ``config.json`` and the checkpoint fingerprint record the
    shared fields and the agent's settings flat, beside ``algorithm``. Counts of steps are
    per seed.

    Attributes:
      scene: "A" or "B" (the paper's scenes), or a name given to
        register_scene.
      reward: a reward variant of mjxreward.REWARDS ("sparse",
        "position", "orientation", "azimuth", "subtask", "sa").
      algorithm: a registered agent (mjxreward.runner.registry): "ppo" (paper's DPPO
        row), "a2c" (paper's A3C row), "ddpg" (paper's DDPG row), "sac" (Brax's SAC) or
        "td3"; the last three learn off-policy from a replay buffer.
      seeds: number of independent initialisations, trained together (paper: 30).
      seed: the first seed; seed i of the run uses PRNGKey(seed + i).
      timesteps: environment steps per seed (rounded up to whole iterations).
      num_envs: parallel environments per seed (keep <= 2048 on CPU).
      unroll_length: steps per env per iteration; a batch is num_envs * unroll_length
        (off-policy: actor steps per iteration, each followed by gradient steps).
      policy_hidden: hidden layer sizes of the policy MLP.
      value_hidden: hidden layer sizes of the value MLP (off-policy: the Q MLP).
      discounting: gamma.
      max_grad_norm: global gradient-norm clip (None: no clipping).
      reward_scaling: multiplier of rewards inside the loss.
      normalize_observations: Brax's running mean/std observation normaliser.
      episode_length: step limit of an episode (Brax EpisodeWrapper; truncation is
        bootstrapped); None: the env's own episode_length (150 control steps in the
        paper scenes), else 200.
      eval_interval: iterations between deterministic evaluations (also at 0 and at end).
      eval_episodes: evaluation episodes per seed.
      checkpoint_interval: iterations between checkpoints (also at the end).
      checkpoint_keep: how many checkpoints to keep.
      reward_overrides: RewardParams fields to change, e.g. {"sequence_length": 7}.
      env_overrides: keyword arguments for the scene's env constructor.
      agent: the algorithm's settings (e.g. mjxreward.agents.ppo.PPOSettings); None: its
        defaults.

    >>> cfg = TrainConfig(scene="B", reward="subtask", seeds=2)
    >>> cfg.algorithm, cfg.agent.learning_rate, cfg.steps_per_iteration  # PPO's defaults
    ('ppo', 0.0003, 5120)
    >>> type(TrainConfig(algorithm="ddpg", batch_size=128).agent).__name__
    'DDPGSettings'
    >>> grid = cfg.replace(population={"learning_rate": [1e-4, 3e-4], "entropy_cost": [1e-3, 1e-2]})
    >>> grid.runs  # 4 settings x 2 seeds, one compiled program
    8
    >>> TrainConfig(reward="nope")
    Traceback (most recent call last):
    ValueError: unknown reward 'nope'; choose one of [...]
    >>> TrainConfig(algorithm="ddpg", num_epochs=2)
    Traceback (most recent call last):
    ValueError: num_epochs is not a setting of algorithm 'ddpg' (it is one of a2c, ppo); leave it unset, got 2
    """

    scene: str = "A"
    reward: str = "sa"
    algorithm: str = "ppo"
    seeds: int = 1
    seed: int = 0
    timesteps: int = 2_000_000
    num_envs: int = 512
    unroll_length: int = 10
    policy_hidden: tuple[int, ...] = (64, 64)
    value_hidden: tuple[int, ...] = (128, 128)
    discounting: float = 0.97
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
    agent: AgentSettings | None = None

    def __post_init__(self):
        set_ = functools.partial(object.__setattr__, self)
        set_("agent", _settings_of(self.algorithm, self.agent))
        if "population" in self.agent.names() and self.agent.population is not None:
            pop = {str(k): list(v) if isinstance(v, (list, tuple)) else v
                   for k, v in dict(self.agent.population).items()}
            set_("agent", self.agent.replace(population=pop))
        set_("policy_hidden", tuple(self.policy_hidden))
        set_("value_hidden", tuple(self.value_hidden))
        set_("reward_overrides", dict(self.reward_overrides or {}))
        set_("env_overrides", dict(self.env_overrides or {}))
        if isinstance(self.reward, str):
            set_("reward", self.reward.lower())
        if self.reward in PBRS_REWARDS and "shaping_discount" not in self.reward_overrides:
            # The shaping keeps the optimal policy only at the learner's own gamma.
            self.reward_overrides["shaping_discount"] = self.discounting
        self.validate()

    def __getattr__(self, name: str):
        # Only for names that are not fields: the agent's settings, read flat.
        agent = self.__dict__.get("agent")
        if agent is not None and name in agent.names():
            return getattr(agent, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def validate(self) -> None:
        """Raises ``ValueError`` naming the bad value and what is allowed (no compiling):
        the fields every agent reads here, then the agent's own checks."""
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
        check_number(self, "discounting", upper=1.0)
        check_number(self, "reward_scaling")
        if self.max_grad_norm is not None:
            check_number(self, "max_grad_norm")
        check_bool(self, "normalize_observations")
        self.agent.validate(self)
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
        pop = getattr(self.agent, "population", None)
        if not pop:
            return [{}]
        names = list(pop)
        return [dict(zip(names, vals)) for vals in itertools.product(*pop.values())]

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
        """The shared fields and the agent's settings in one flat dict (``config.json``)."""
        d = {n: getattr(self, n) for n in SHARED_FIELDS}
        d["policy_hidden"] = list(self.policy_hidden)
        d["value_hidden"] = list(self.value_hidden)
        return {**d, **copy.deepcopy(self.agent.to_dict())}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "TrainConfig":
        """The config of a flat dict (:meth:`to_dict`'s, or an older ``config.json``'s).

        Keys that are neither shared fields nor the algorithm's settings are dropped
        (older files list every agent's fields, ``None`` or unread), as are ``None``
        settings (their default then applies, as the presets filled them before).
        """
        algorithm = d.get("algorithm", cls.algorithm)
        own = registry.get_agent(algorithm).settings.names()
        return cls(**{k: v for k, v in d.items()
                      if k in SHARED_FIELDS or (k in own and v is not None)})

    def fingerprint(self) -> dict:
        """The fields a checkpoint must agree on (all but run length, logging cadence): the
        shared fields, ``algorithm`` and the agent's settings, flat."""
        d = self.to_dict()
        for k in ("timesteps", "eval_interval", "eval_episodes", "checkpoint_interval",
                  "checkpoint_keep"):
            d.pop(k)
        for k in self.agent.names():  # unset (no population): as before the field existed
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

    @staticmethod
    def current_layout(saved: Mapping[str, Any]) -> dict:
        """A stored flat config or fingerprint (``config.json``'s, a checkpoint's) with the
        keys that are neither shared fields nor the saved algorithm's settings dropped.
        Those written while ``TrainConfig`` listed every agent's fields flat carry the
        others (``None``, or a value the agent never read); so dropped, they compare equal
        to what this version writes for the same run, and their checkpoints restore.
        Missing keys stay missing (a run from before a setting existed still differs).

        >>> TrainConfig.current_layout({"algorithm": "ddpg", "entropy_cost": 0.001,
        ...                             "num_epochs": None, "tau": 0.005, "obs_size": 10})
        {'algorithm': 'ddpg', 'tau': 0.005, 'obs_size': 10}
        """
        try:
            own = registry.get_agent(saved.get("algorithm", "")).settings.names()
        except ValueError:  # an algorithm not registered here: compared as it is
            return dict(saved)
        keep = set(SHARED_FIELDS) | set(own) | set(ENV_SIZES)
        return {k: v for k, v in saved.items() if k in keep}

    def replace(self, **kw) -> "TrainConfig":
        """A copy with ``kw`` changed; shared fields and the agent's settings, flat, by name.
        A new ``algorithm`` starts from its own defaults (the old agent's are dropped)."""
        if "algorithm" in kw and kw["algorithm"] != self.algorithm and "agent" not in kw:
            kw = {**kw, "agent": None}
        return dataclasses.replace(self, **kw)


#: The fields every agent reads (all of TrainConfig's but ``agent``).
SHARED_FIELDS = tuple(f.name for f in dataclasses.fields(TrainConfig) if f.name != "agent")
registry.declare_shared_fields(SHARED_FIELDS + ("agent",))

_dataclass_init = TrainConfig.__init__


def _settings_of(algorithm: str, agent: AgentSettings | None) -> AgentSettings:
    """``agent`` as ``algorithm``'s own settings class (``None``: its defaults). A view of
    the same fields (the CLI's subclass) becomes the class itself; another agent's
    settings are refused. An unknown algorithm: the error lists the registered ones."""
    settings = registry.get_agent(algorithm).settings
    if agent is None:
        return settings()
    if type(agent) is settings:
        return agent
    need(isinstance(agent, settings) and type(agent).names() == settings.names(),
         f"agent settings {type(agent).__name__} are not those of algorithm {algorithm!r} "
         f"({settings.__name__})")
    return settings(**agent.to_dict())


@functools.wraps(_dataclass_init)
def _init(self, *args, **kw):
    # TrainConfig(**shared, **agent_settings_by_name): the names that are not fields go
    # into the chosen agent's settings. None is a setting's default (as the presets
    # filled None before); None for another agent's setting is no setting at all.
    flat = {k: kw.pop(k) for k in list(kw) if k not in SHARED_FIELDS and k != "agent"}
    if flat:
        algorithm = kw.get("algorithm", TrainConfig.algorithm)
        settings = registry.get_agent(algorithm).settings
        defaults = {f.name: f.default for f in dataclasses.fields(settings)}
        for name, v in flat.items():
            if name not in defaults and v is not None:
                owners = registry.setting_owners().get(name)
                need(owners is not None, f"unknown TrainConfig field {name!r}; the shared fields "
                     f"are {list(SHARED_FIELDS)} and {algorithm!r}'s settings {list(defaults)}")
                need(False, f"{name} is not a setting of algorithm {algorithm!r} (it is one of "
                     f"{', '.join(owners)}); leave it unset, got {v!r}")
        kw["agent"] = _settings_of(algorithm, kw.get("agent")).replace(**{k: defaults[k] if v is None else v
                                      for k, v in flat.items() if k in defaults})
    _dataclass_init(self, *args, **kw)


TrainConfig.__init__ = _init
