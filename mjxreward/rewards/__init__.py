"""The rewards of Xie et al. (2019) as pure, jit-compatible ``jnp`` functions.

Every equation is documented in ``docs/rewards.md``, with each choice the paper leaves
open; equation numbers refer to the paper. No MuJoCo/MJX import here: the functions take
plain arrays, broadcast over any leading batch dimensions, and are safe under ``jit``, ``vmap``, ``grad`` and ``lax.scan``.

Units: lengths in metres, angles in radians. Shapes: ``(...)`` is any batch shape,
``K`` the number of obstacles, ``n`` the discipline-sequence length.

Two carries travel through an episode:

* :class:`DisciplineSequence` -- the ring buffer of the last ``n`` "did the watched
  distance shrink?" bits with its running count of ones (``O(1)`` per step in ``n``).
* :class:`RewardCarry` -- the active subtask ``L`` and one sequence per subtask.

Modules: ``params`` (RewardParams, validation), ``azimuth`` (eqs. 1-9), ``subtask``
(eqs. 10-13, the discipline sequence), ``shaping`` (potential-based forms of the dense
terms), ``variants`` (the sparse baseline, the six named variants, their potential-based
forms and :func:`get_reward`). Everything is re-exported here.
"""

from mjxreward.rewards.params import (APPROACH, AVOID, Array, RewardParams,
                                      validate_params)
from mjxreward.rewards.azimuth import (azimuth_reward, azimuth_weights,
                                       desired_direction, motion_angle, orientation_reward,
                                       position_reward)
from mjxreward.rewards.subtask import (DisciplineSequence, RewardCarry,
                                       discipline_init, discipline_update,
                                       obstacle_avoidance_reward, reward_carry_init,
                                       subtask_reward, subtask_update,
                                       target_approaching_reward)
from mjxreward.rewards.shaping import (azimuth_potential, coulomb_potential, location_potential,
                                       shaping, subtask_potential)
from mjxreward.rewards.variants import (PBRS_REWARDS, REWARDS, RewardFn, RewardInput,
                                        get_reward, reward_terms, sparse_reward)

__all__ = [
    "APPROACH",
    "AVOID",
    "Array",
    "RewardParams",
    "validate_params",
    "azimuth_reward",
    "azimuth_weights",
    "desired_direction",
    "motion_angle",
    "orientation_reward",
    "position_reward",
    "DisciplineSequence",
    "RewardCarry",
    "discipline_init",
    "discipline_update",
    "obstacle_avoidance_reward",
    "reward_carry_init",
    "subtask_reward",
    "subtask_update",
    "target_approaching_reward",
    "azimuth_potential",
    "coulomb_potential",
    "location_potential",
    "shaping",
    "subtask_potential",
    "PBRS_REWARDS",
    "REWARDS",
    "RewardFn",
    "RewardInput",
    "get_reward",
    "reward_terms",
    "sparse_reward",
]
