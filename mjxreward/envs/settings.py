"""The settings of an arm env, checked: what :func:`mjxreward.envs.arm.make` accepts, its
defaults, and the one-line errors a bad value gets before anything is built or traced.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any, NamedTuple

import numpy as np

from mjxreward.envs.layouts import LAYOUT_MODES
from mjxreward.envs.scene import resolve_scene
from mjxreward.rewards import REWARDS, RewardParams

#: Env overrides accepted by :func:`~mjxreward.envs.arm.make`, with their defaults.
ENV_DEFAULTS: dict[str, Any] = {
    "control_dt": 0.04,
    "physics_dt": 0.01,
    "episode_length": 150,
    "randomize": False,
    "init_noise": 0.0,
    "target": None,
    "obstacles": None,
    "xml_path": None,
    "curriculum": False,
}

#: ``randomize`` levels: fixed layout, draws around the default, workspace-wide draws.
RANDOMIZE_LEVELS = tuple(LAYOUT_MODES)

#: The paper's best discipline-sequence length per scene (spec section 5).
SCENE_SEQUENCE_LENGTH = {"A": 9, "B": 7}

REWARD_FIELDS = tuple(f.name for f in dataclasses.fields(RewardParams))


class EnvSettings(NamedTuple):
    """Checked settings of one arm env (:func:`check_settings`)."""

    scene: str  #: the scene's canonical name ('A', 'B')
    reward: str  #: a key of REWARDS, lower case
    params: RewardParams  #: before a ``length_scale="scene"`` is resolved
    scene_scaled: bool  #: ``length_scale="scene"``: the scene's own length, set by make
    control_dt: float  #: s
    physics_dt: float  #: s, dividing control_dt
    episode_length: int  #: control steps
    randomize: str  #: one of RANDOMIZE_LEVELS
    init_noise: float  #: rad
    target: Any  #: (3,) m or None (the scene's)
    obstacles: Any  #: (K, 3) m or None
    xml_path: Any  #: a user MJCF or None
    curriculum: Any  #: as given; parsed against the level by envs.curriculum


def check_settings(scene, reward, overrides: dict) -> EnvSettings:
    """The settings of ``make(scene, reward, **overrides)``, every value checked.

    Raises:
      ValueError: an unknown scene, reward or override, or a bad value, in one line that
        names it and what is allowed.

    >>> check_settings("b", "SA", {"episode_length": 100}).episode_length
    100
    >>> check_settings("A", "sa", {"control_dt": 0.025})
    Traceback (most recent call last):
    ValueError: control_dt (0.025) must be a whole multiple (1, 2, 3, ...) of physics_dt (0.01); got a ratio of 2.5
    """
    spec = resolve_scene(scene)
    if not isinstance(reward, str) or reward.lower() not in REWARDS:
        raise ValueError(f"unknown reward {reward!r}; choose one of {sorted(REWARDS)}")
    allowed = sorted(set(ENV_DEFAULTS) | set(REWARD_FIELDS) | {"params"})
    unknown = sorted(set(overrides) - set(allowed))
    if unknown:
        raise ValueError(f"unknown override(s) {unknown}; allowed: env {sorted(ENV_DEFAULTS)}, "
                         f"'params', and reward parameters {sorted(REWARD_FIELDS)}")
    env_kw = {k: overrides.get(k, v) for k, v in ENV_DEFAULTS.items()}
    reward_kw = {k: v for k, v in overrides.items() if k in REWARD_FIELDS}
    scene_scaled = isinstance(reward_kw.get("length_scale"), str)
    if scene_scaled:
        if reward_kw["length_scale"] != "scene":
            raise ValueError(f"length_scale must be a number > 0 (m) or 'scene', got "
                             f"{reward_kw['length_scale']!r}")
        del reward_kw["length_scale"]  # set from the scene's geometry by make

    params = overrides.get("params")
    if params is None:
        params = RewardParams(sequence_length=SCENE_SEQUENCE_LENGTH.get(spec.name, 9))
    elif not isinstance(params, RewardParams):
        raise ValueError(f"params must be a mjxreward.RewardParams, got {type(params).__name__}")
    if reward_kw:
        params = params.replace(**reward_kw)  # validates; ValueError names the field

    control_dt = _positive_number("control_dt", env_kw["control_dt"])
    physics_dt = _positive_number("physics_dt", env_kw["physics_dt"])
    ratio = control_dt / physics_dt
    if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * max(ratio, 1.0):
        raise ValueError(
            f"control_dt ({control_dt!r}) must be a whole multiple (1, 2, 3, ...) of "
            f"physics_dt ({physics_dt!r}); got a ratio of {ratio:.6g}"
        )
    n = env_kw["episode_length"]
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        raise ValueError(f"episode_length must be an integer >= 1 (control steps), got {n!r}")
    level = _randomize_level(env_kw["randomize"])
    if level == "workspace":
        given = [k for k in ("xml_path", "target", "obstacles") if env_kw[k] is not None]
        if given:
            raise ValueError(f"randomize='workspace' draws every layout on the package's "
                             f"workspace model; drop {given}")
    noise = env_kw["init_noise"]
    if isinstance(noise, bool) or not isinstance(noise, numbers.Real) or not (0 <= noise < math.inf):
        raise ValueError(f"init_noise must be a finite number >= 0 (rad), got {noise!r}")
    return EnvSettings(spec.name, reward.lower(), params, scene_scaled, control_dt, physics_dt,
                       int(n), level, float(noise), env_kw["target"], env_kw["obstacles"],
                       env_kw["xml_path"], env_kw["curriculum"])


def _positive_number(name, value):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a positive finite number of seconds, got {value!r}")
    return float(value)


def _randomize_level(value) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "local" if value else "none"
    if isinstance(value, str) and value.lower() in RANDOMIZE_LEVELS:
        return value.lower()
    raise ValueError(f"randomize must be one of {list(RANDOMIZE_LEVELS)} (or True = 'local', "
                     f"False = 'none'), got {value!r}")
