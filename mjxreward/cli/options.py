"""How the command line is read: the options tyro parses for ``train`` (the chosen
agent's settings among them), and the checks and rewrites applied to the arguments before
tyro sees them (aliases, repeated options, one-line refusals of bad choices).
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import json
import typing
from typing import Annotated, Callable, Literal, Optional

import tyro

from mjxreward.envs.registry import scenes
from mjxreward.rewards import REWARDS
from mjxreward.runner.config import ALGORITHMS, SHARED_FIELDS, TrainConfig
from mjxreward.runner.registry import get_agent, setting_owners


class UsageError(ValueError):
    """A bad command line (printed as one line, exit status 2)."""


class ConfigError(Exception):
    """A TrainConfig refusal raised while tyro parses: not a ValueError, so that it reaches
    :func:`main` (one line, exit status 2) instead of tyro's boxed parse error."""


def _literal(names) -> object:
    return Literal[tuple(names)]  # type: ignore[valid-type]


# --scene/--reward/--algorithm as typed choices that --help lists. The scenes are read
# from the registry when this module is imported; scenes registered later still work
# from the Python API (TrainConfig validates against the registry at that time).
@dataclasses.dataclass(frozen=True)
class CliTrainConfig(TrainConfig):
    """The training configuration of the command line (a TrainConfig).

    Attributes:
      scene: the scene: A (one obstacle) or B (two interfering obstacles).
      reward: the reward: sparse (the paper's baseline), position (eqs. 1-3),
        orientation (eqs. 4-7), azimuth (eqs. 8-9), subtask (eqs. 10-11) or sa
        (azimuth + subtask); azimuth_pbrs, subtask_pbrs and sa_pbrs are their
        potential-based forms (not the paper's); see docs/rewards.md.
      algorithm: ppo (the paper's DPPO row), a2c (its A3C row), ddpg (its DDPG row),
        sac (Brax's SAC) or td3 (DDPG with twin critics, a delayed actor); the options
        of its settings are listed under "config.agent options" (--algorithm NAME --help).
    """

    scene: _literal(scenes()) = "A"  # type: ignore[valid-type]
    reward: _literal(sorted(REWARDS)) = "sa"  # type: ignore[valid-type]
    algorithm: _literal(sorted(ALGORITHMS)) = "ppo"  # type: ignore[valid-type]

    def __post_init__(self):
        try:
            super().__post_init__()
        except ValueError as e:
            raise ConfigError(str(e)) from None

    def plain(self) -> TrainConfig:
        """The same configuration as a plain :class:`TrainConfig`."""
        return TrainConfig(**{n: getattr(self, n) for n in SHARED_FIELDS}, agent=self.agent)


def cli_train_config(algorithm: str) -> type:
    """:class:`CliTrainConfig` whose ``agent`` field is ``algorithm``'s settings class, so
    that tyro offers those settings (and only those) as options, in their own group.
    PPO's ``population`` is left out (``train --population NAME=[values]`` gives it).

    >>> cls = cli_train_config("ddpg")
    >>> cls().agent.batch_size, "population" in cli_train_config("ppo")().agent.names()
    (256, True)
    """
    settings = get_agent(algorithm).settings
    view = settings
    if "population" in settings.names():
        view = dataclasses.make_dataclass(
            settings.__name__,
            [("population", tyro.conf.Suppress[Optional[dict]], dataclasses.field(default=None))],
            bases=(settings,), frozen=True)
        view.__module__ = settings.__module__
        view.__doc__ = settings.__doc__
    cls = dataclasses.make_dataclass(
        "CliTrainConfig", [("algorithm", _literal(sorted(ALGORITHMS)), algorithm),
                           ("agent", view, dataclasses.field(default_factory=view))],
        bases=(CliTrainConfig,), frozen=True)
    cls.__module__, cls.__doc__ = __name__, CliTrainConfig.__doc__
    return cls


def parse_value(text: str):
    """An override value: a Python literal (``True``, ``0.2``, ``[0.4, 0.3, 0.1]``,
    ``'scene'``), else JSON (``true``, ``null``), else the text itself.

    >>> parse_value("True"), parse_value("true"), parse_value("[0.4, 0.3, 0.1]"), parse_value("scene")
    (True, True, [0.4, 0.3, 0.1], 'scene')
    """
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        pass
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_pairs(items: tuple[str, ...], what: str, example: str) -> list[tuple[str, object]]:
    """``("sequence_length=7", "danger_radius=0.04")`` -> ``[(name, value), ...]`` in
    order, values by :func:`parse_value`."""
    out = []
    for item in items:
        if "=" not in item:
            raise UsageError(f"bad {what} {item!r}: write NAME=VALUE, e.g. {example}")
        key, value = item.split("=", 1)
        out.append((key.strip(), parse_value(value.strip())))
    return out


def parse_overrides(items: tuple[str, ...], what: str) -> dict:
    """NAME=VALUE overrides as a dict (a repeated name: the last value wins)."""
    return dict(parse_pairs(items, what, "sequence_length=7"))


#: Short spellings accepted on the command line.
ALIASES = {"--algo": "--algorithm"}


#: Each command's options that take several values: given more than once, their values add
#: up (tyro alone would keep the last occurrence only).
MULTI_FLAGS = {"train": ("--reward-param", "--env-param", "--population"),
               "experiment": ("--only", "--share-from")}


def merge_repeated(args: list[str], flags=MULTI_FLAGS["train"]) -> list[str]:
    """``args`` with each of ``flags`` given once, followed by the values of all its
    occurrences (``--flag=value`` forms included), at its first position.

    >>> merge_repeated(["train", "--env-param", "a=1", "--seeds", "2", "--env-param=b=2"])
    ['train', '--env-param', 'a=1', 'b=2', '--seeds', '2']
    """
    values: dict[str, list[str]] = {}
    kept: list[str] = []  # the other arguments, and each flag once, in their order
    current = None
    for a in args:
        flag, eq, value = a.partition("=")
        if a.startswith("--") and flag in flags:
            if flag not in values:
                values[flag] = []
                kept.append(flag)
            values[flag].extend([value] if eq else [])
            current = None if eq else flag
        elif a.startswith("-"):
            current = None
            kept.append(a)
        elif current is not None:
            values[current].append(a)
        else:
            kept.append(a)
    return [x for a in kept for x in ([a, *values[a]] if a in values else [a])]


def _option_values(args: list[str]):
    """``(flag, value)`` for each argument read as an option with a value: ``--flag=value``,
    or ``--flag`` and the argument after it."""
    for i, a in enumerate(args):
        flag, eq, value = a.partition("=")
        if eq or i + 1 < len(args):
            yield flag, value if eq else args[i + 1]


def check_choices(args: list[str]) -> None:
    """``--scene/--reward/--algorithm`` of ``train`` checked before tyro parses, so a bad
    value gets the one-line error that names the allowed ones."""
    if not args or args[0] != "train":
        return
    choices = {"--scene": ("scene", scenes()), "--reward": ("reward", sorted(REWARDS)),
               "--algorithm": ("algorithm", sorted(ALGORITHMS))}
    for flag, value in _option_values(args):
        if flag in choices:
            what, allowed = choices[flag]
            if value not in allowed:
                raise UsageError(f"unknown {what} {value!r}; choose one of {list(allowed)}")


def chosen_algorithm(args: list[str]) -> str:
    """The value of the last ``--algorithm`` in ``args`` (``TrainConfig``'s default without)."""
    got = TrainConfig.algorithm
    for flag, value in _option_values(args):
        if flag == "--algorithm":
            got = value
    return got


def check_agent_options(args: list[str], algorithm: str) -> None:
    """An option of another agent's settings refused in one line that names its agents
    (tyro's own refusal says only that the option is unknown)."""
    own, owners = get_agent(algorithm).settings.names(), setting_owners()
    for a in args[1:]:
        flag = a.partition("=")[0]
        if not flag.startswith("--"):
            continue
        name = flag[2:].replace("-", "_")
        name = name[3:] if name.startswith("no_") and name[3:] in owners else name
        if name in owners and name not in own:
            raise UsageError(f"{flag} is not an option of --algorithm {algorithm} (it is a "
                             f"setting of {', '.join(owners[name])}); its options: "
                             f"mjxreward train --algorithm {algorithm} --help")


def train_command(train: Callable, algorithm: str) -> Callable:
    """The ``train`` command with its ``config`` typed :func:`cli_train_config` of
    ``algorithm``: what tyro parses for ``mjxreward train --algorithm NAME``.

    >>> def train(config: CliTrainConfig, quiet: bool = False): ...
    >>> train_command(train, "sac").__annotations__["config"].__origin__().agent.n_step
    1
    """
    hints = typing.get_type_hints(train, include_extras=True)
    hints["config"] = Annotated[cli_train_config(algorithm), tyro.conf.OmitArgPrefixes]
    sig = inspect.signature(train)
    params = [p.replace(annotation=hints[p.name]) for p in sig.parameters.values()]

    @functools.wraps(train)
    def command(*args, **kw):
        return train(*args, **kw)

    del command.__wrapped__  # tyro reads this signature, not train's
    command.__signature__ = sig.replace(parameters=params, return_annotation=None)
    command.__annotations__ = {**hints, "return": None}
    return command
