"""Deprecated alias of the old ``mjxreward.training``: moved to
the runner (mjxreward.runner) and the PPO agent (mjxreward.agents.ppo).

Every name still resolves here, with a ``DeprecationWarning``, until 0.3.
"""

from mjxreward._deprecated import alias

__getattr__, __dir__ = alias(
    __name__,
    ['mjxreward.runner.config',
     'mjxreward.runner.loop',
     'mjxreward.runner.policy',
     'mjxreward.runner.program',
     'mjxreward.runner.rollout',
     'mjxreward.runner.distributed',
     'mjxreward.envs.registry',
     'mjxreward.agents.ppo'],
    {'Program': ('mjxreward.agents.ppo', 'PPOProgram')},
)
