"""The agent registry: what an algorithm is, in one object its own module registers.

An algorithm is an :class:`Agent`: its program class (a
:class:`~mjxreward.runner.program.CompiledProgram` subclass), its networks and policy
factory, and its settings class (an :class:`~mjxreward.runner.config.AgentSettings`
dataclass whose defaults are its preset and whose ``validate`` holds its checks).
``TrainConfig`` looks the algorithm up here for its settings, and
:func:`~mjxreward.runner.program.make_program` for its program; nothing else names
algorithms. Adding one is one module that calls
:func:`register_agent`, and one line that makes it found: an entry point of the group
``mjxreward.agents`` (``pyproject.toml`` lists the built-in modules, ppo with a2c, ddpg
and sac; another installed package can add its own), or, without packaging, the
``MJXREWARD_AGENTS`` environment variable (a comma-separated list of modules).

Both are imported the first time the registry is read, not when this module is, so the
runner names no agent module and ``TrainConfig`` stays cheap to import.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
from typing import Any, Callable, Mapping

#: Environment variable naming extra agent modules (comma-separated) to import.
AGENTS_ENV = "MJXREWARD_AGENTS"
#: The entry-point group of agent modules.
ENTRY_POINTS = "mjxreward.agents"


@dataclasses.dataclass(frozen=True)
class Agent:
    """How one algorithm is built and configured.

    Attributes:
      name: the ``TrainConfig.algorithm`` value.
      program: ``program(config, env, devices)`` -> a ``CompiledProgram``.
      make_networks: ``(config, obs_size, action_size)`` -> networks with a
        ``policy_network``.
      make_inference_fn: ``networks -> make_policy``, where
        ``make_policy((normalizer, policy_params), deterministic)`` is Brax's policy
        factory (``policy(obs, key) -> (action, extras)``).
      settings: the agent's settings dataclass (a subclass of
        :class:`~mjxreward.runner.config.AgentSettings`): its fields are the agent's own
        settings, their defaults its preset, its ``validate(config)`` its checks (called
        on construction of the ``TrainConfig``, before any tracing).
      replay: whether it learns off-policy from a replay buffer (benchmarks and the
        docs group the agents by it).
      summary: one line for ``mjxreward train --help`` and the docs.

    >>> get_agent("a2c").preset["num_epochs"], get_agent("ddpg").replay
    (1, True)
    >>> get_agent("td3").settings.__name__, "policy_delay" in get_agent("td3").fields
    ('TD3Settings', True)
    """

    name: str
    program: Callable[..., Any]
    make_networks: Callable[[Any, int, int], Any]
    make_inference_fn: Callable[[Any], Callable]
    settings: type
    replay: bool = False
    summary: str = ""

    @property
    def preset(self) -> dict[str, Any]:
        """The agent's defaults, ``{setting: value}``."""
        return self.settings().to_dict()

    @property
    def fields(self) -> tuple[str, ...]:
        """The names of the agent's settings."""
        return self.settings.names()


_AGENTS: dict[str, Agent] = {}
_loaded = False
#: ``TrainConfig``'s shared field names, declared by :mod:`mjxreward.runner.config` (which
#: the ``mjxreward.runner`` package imports before this module), so that this module,
#: which config imports, needs no import of config.
_SHARED_FIELDS: set[str] = set()


def declare_shared_fields(names) -> None:
    """Records the ``TrainConfig`` fields no agent setting may be named like (called by config)."""
    _SHARED_FIELDS.update(names)


def register_agent(agent: Agent) -> Agent:
    """Makes ``TrainConfig(algorithm=agent.name)`` train with ``agent``; returns it.

    Raises:
      ValueError: the name is taken by another agent, or a setting has the name of a field
        every agent shares (``TrainConfig``'s own).
    """
    clash = sorted(set(agent.fields) & _SHARED_FIELDS)
    if clash:
        raise ValueError(f"agent {agent.name!r} has settings named like TrainConfig's shared "
                         f"fields: {clash}; rename them")
    old = _AGENTS.get(agent.name)
    if old is not None and old.program is not agent.program:
        raise ValueError(f"algorithm {agent.name!r} is already registered (by "
                         f"{old.program.__module__}.{old.program.__qualname__})")
    _AGENTS[agent.name] = agent
    return agent


def agents() -> Mapping[str, Agent]:
    """Every registered agent by name (the built-in ones and ``MJXREWARD_AGENTS``'s)."""
    global _loaded
    if not _loaded:
        _loaded = True
        from importlib.metadata import entry_points

        for ep in entry_points(group=ENTRY_POINTS):
            ep.load()
        for mod in filter(None, (m.strip() for m in os.environ.get(AGENTS_ENV, "").split(","))):
            importlib.import_module(mod)
    return dict(_AGENTS)


def get_agent(name: str) -> Agent:
    """The agent registered for algorithm ``name``.

    >>> get_agent("ppo").program.__name__
    'PPOProgram'

    Raises:
      ValueError: no agent is registered under ``name`` (the message lists those that are).
    """
    registered = agents()
    if not registered:
        raise ValueError(f"unknown algorithm {name!r}: no agent is registered (is mjxreward "
                         f"installed? pip install -e . declares the {ENTRY_POINTS!r} entry points)")
    if name not in registered:
        raise ValueError(f"unknown algorithm {name!r}; choose one of {sorted(registered)}")
    return registered[name]


def setting_owners() -> dict[str, tuple[str, ...]]:
    """Each agent setting's name and the agents that have it.

    >>> setting_owners()["num_epochs"]
    ('a2c', 'ppo')
    """
    out: dict[str, list[str]] = {}
    for a in agents().values():
        for f in a.fields:
            out.setdefault(f, []).append(a.name)
    return {f: tuple(sorted(v)) for f, v in out.items()}
