"""Named training presets: complete :class:`~mjxreward.runner.config.TrainConfig` values
for a task, each chosen by the protocol of docs/protocol.md (on tuning seeds) and shown on
fresh seeds that played no part in the choice; the figures are in the preset's
``evidence``.

Use one from Python (``preset("dependable-B", seeds=10)``) or the command line
(``mjxreward train --preset dependable-B --seeds 10``; any option given after or before
``--preset`` overrides the preset's value).
"""

from __future__ import annotations

from typing import Any, NamedTuple

from mjxreward.rewards import PBRS_REWARDS
from mjxreward.runner import registry
from mjxreward.runner.config import SHARED_FIELDS, TrainConfig


class Preset(NamedTuple):
    """A named configuration and where its evidence is.

    Attributes:
      name: the preset's name (``--preset NAME``).
      config: the complete configuration (one seed; set ``seeds`` yourself).
      summary: one line: what it is for and what it reached.
      evidence: the published cell with its figures (a path in the repository).
    """

    name: str
    config: TrainConfig
    summary: str
    evidence: str


_PRESETS: dict[str, Preset] = {}


def register_preset(p: Preset) -> Preset:
    """Adds ``p`` to the presets (a name given twice is refused)."""
    if p.name in _PRESETS:
        raise ValueError(f"preset {p.name!r} exists already")
    _PRESETS[p.name] = p
    return p


def presets() -> dict[str, Preset]:
    """The presets by name."""
    return dict(_PRESETS)


def preset(name: str, **overrides: Any) -> TrainConfig:
    """The configuration of preset ``name``, with ``overrides`` (TrainConfig fields).

    Raises:
      ValueError: an unknown name (the message lists the known ones) or a bad override.

    >>> cfg = preset("dependable-B", seeds=10, seed=1000)
    >>> cfg.scene, cfg.seeds, cfg.seed
    ('B', 10, 1000)
    """
    if name not in _PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose one of {sorted(_PRESETS)}")
    fields = set(SHARED_FIELDS) | set(registry.setting_owners())
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise ValueError(f"unknown TrainConfig field(s) {unknown} for preset {name!r}")
    return _PRESETS[name].config.replace(**overrides)


def cli_args(config: TrainConfig) -> list[str]:
    """The ``mjxreward train`` options that rebuild ``config`` from the defaults (the
    preset's options, placed before the user's own so that theirs win).

    >>> cli_args(TrainConfig(scene="B", reward="subtask", timesteps=3_000_000))
    ['--scene', 'B', '--reward', 'subtask', '--timesteps', '3000000']
    """
    base = TrainConfig(algorithm=config.algorithm)
    out: list[str] = []
    for name in (*SHARED_FIELDS, *config.agent.names()):
        value, default = getattr(config, name), getattr(base, name)
        flag = "--" + name.replace("_", "-")
        if name == "reward_overrides":
            given = {k: v for k, v in value.items()  # the PBRS discount follows discounting
                     if not (k == "shaping_discount" and config.reward in PBRS_REWARDS
                             and v == config.discounting)}
            out += ["--reward-param", *(f"{k}={v!r}" for k, v in given.items())] if given else []
        elif name == "env_overrides":
            out += ["--env-param", *(f"{k}={v!r}" for k, v in value.items())] if value else []
        elif name == "population":
            out += ["--population", *(f"{k}={list(v)!r}" for k, v in value.items())] if value else []
        elif value == (TrainConfig.algorithm if name == "algorithm" else default):
            continue
        elif isinstance(value, bool):
            out.append(flag if value else "--no-" + flag[2:])
        elif isinstance(value, tuple):
            out += [flag, *(str(v) for v in value)]
        else:
            out += [flag, "None" if value is None else str(value)]
    return out


def expand_preset(args: list[str]) -> list[str]:
    """``train`` arguments with ``--preset NAME`` replaced by :func:`cli_args` of the preset,
    put right after ``train`` (a later option of the user's wins over the preset's).

    >>> expand_preset(["train", "--seeds", "2", "--preset", "dependable-B"])[:3]
    ['train', '--scene', 'B']
    """
    rest, name = [], None
    i = 1
    while i < len(args):
        flag, eq, value = args[i].partition("=")
        if flag == "--preset":
            if not eq and i + 1 >= len(args):
                raise ValueError(f"--preset needs a name; choose one of {sorted(_PRESETS)}")
            name = value if eq else args[i + 1]
            i += 1 if eq else 2
            continue
        rest.append(args[i])
        i += 1
    if name is None:
        return args
    return [args[0], *cli_args(preset(name)), *rest]


# ----------------------------------------------------------------------------- the presets

# Frozen 2026-12-16, by the protocol's score on tuning seeds 0-3, before any fresh-seed run:
# candidate 5 of docs/protocol.md (the subtask reward with the library's A2C settings) was
# the only one to converge on 4 of 4 tuning seeds (KM median 614 k steps); the reference
# (subtask, PPO) converged on 2 of 4. Its fresh-seed cell is train/experiments/dependable_b.toml.
register_preset(Preset(
    name="dependable-B",
    config=TrainConfig(scene="B", reward="subtask", algorithm="a2c", timesteps=3_000_000,
                       num_envs=512, eval_interval=10, checkpoint_interval=20),
    summary="scene B: the subtask reward with A2C, 3 M env steps (docs/protocol.md's choice "
            "on tuning seeds; fresh-seed figures in results/dependable-B)",
    evidence="results/dependable-B/report.md",
))

# Frozen 2026-12-18, by docs/protocol.md's rule for the workspace tuning (its last change),
# before any fresh-seed run: stage 5 (the subtask reward, PPO at the library's
# settings, the layout curriculum with its floor, ramp_steps = 17.4 M, 60 M env steps)
# scored (a) 3/4 seeds at 0.9 and a median seed of 0.919 on the 3,000 held-out layouts
# (tuning seeds 0-3), against stage 4's 1/4 and 0.892. It misses the workspace goal there.
# Its fresh-seed cell is train/experiments/dependable_workspace.toml.
register_preset(Preset(
    name="dependable-workspace",
    # Four minibatches: PPO's preset when this was chosen and shown (it changed after).
    config=TrainConfig(scene="A", reward="subtask", algorithm="ppo", timesteps=60_000_000,
                       num_envs=512, num_minibatches=4, eval_interval=50, eval_episodes=128,
                       checkpoint_interval=100,
                       env_overrides={"randomize": "workspace",
                                      "curriculum": {"ramp_steps": 17_400_000}}),
    summary="the workspace level (random layouts of 1-3 obstacles): the subtask reward with "
            "PPO and the layout curriculum with its floor, 60 M env steps (docs/protocol.md's "
            "choice on tuning seeds; fresh-seed figures in results/dependable-workspace)",
    evidence="results/dependable-workspace/report.md",
))

__all__ = ["Preset", "cli_args", "expand_preset", "preset", "presets", "register_preset"]
