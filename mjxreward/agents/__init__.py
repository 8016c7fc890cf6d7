"""Agents: each module builds a program (per-seed ``init_one`` / ``train_iteration``) from
Brax parts and registers its :class:`~mjxreward.runner.registry.Agent` (program, preset,
fields, checks).

Modules: ``ppo`` (PPO and its A2C preset: the paper's DPPO and A3C rows), ``replay`` (the
replay-buffer program off-policy agents share), ``ddpg`` (the paper's third row),
``sac`` (Brax's SAC), ``td3`` (DDPG with twin critics, target smoothing and a delayed
actor) and ``parts`` (the optimiser chain, normaliser and finiteness check
they all build alike). Importing this package registers all five algorithms; the runner's
registry finds them through the ``mjxreward.agents`` entry points of ``pyproject.toml``. A
new one is one module like these and one entry-point line (or ``MJXREWARD_AGENTS``).
"""

# ppo first: the registry lists the algorithms in the order they register.
from mjxreward.agents import ppo  # noqa: I001
from mjxreward.agents import parts, replay, ddpg, sac, td3

__all__ = ["ddpg", "parts", "ppo", "replay", "sac", "td3"]
