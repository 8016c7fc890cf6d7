"""Agents: each builds a program (per-seed ``init_one`` / ``train_iteration``) from
Brax parts and registers it with the runner (:func:`mjxreward.runner.program.register_agent`).

Modules: ``ppo`` (PPO and its A2C preset: the paper's DPPO and A3C rows), ``offpolicy``
(DDPG, the paper's third row, and Brax's SAC; they share the replay program).
Importing this package registers all four algorithms.
"""

from mjxreward.agents import offpolicy, ppo

__all__ = ["offpolicy", "ppo"]
