"""mjxreward: MJX arm environments and the optimised rewards of Xie et al. (2019)."""

from mjxreward._xla import configure_xla_flags as _configure_xla_flags

_configure_xla_flags()  # before JAX starts; see mjxreward/_xla.py

from mjxreward.rewards import (  # noqa: E402
    REWARDS,
    DisciplineSequence,
    RewardCarry,
    RewardInput,
    RewardParams,
    azimuth_reward,
    azimuth_weights,
    discipline_init,
    discipline_update,
    get_reward,
    obstacle_avoidance_reward,
    orientation_reward,
    position_reward,
    reward_carry_init,
    reward_terms,
    sparse_reward,
    subtask_reward,
    subtask_update,
    target_approaching_reward,
)

__version__ = "0.1.0"

__all__ = [
    "REWARDS",
    "DisciplineSequence",
    "RewardCarry",
    "RewardInput",
    "RewardParams",
    "azimuth_reward",
    "azimuth_weights",
    "discipline_init",
    "discipline_update",
    "get_reward",
    "obstacle_avoidance_reward",
    "orientation_reward",
    "position_reward",
    "reward_carry_init",
    "reward_terms",
    "sparse_reward",
    "subtask_reward",
    "subtask_update",
    "target_approaching_reward",
]
