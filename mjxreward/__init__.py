"""mjxreward: MJX arm environments and the optimised rewards of Xie et al. (2019)."""

from mjxreward._xla import configure_xla_flags as _configure_xla_flags

_configure_xla_flags()  # before JAX starts; see mjxreward/_xla.py


def _import_mjx_quietly():
    # mujoco.mjx prints "Failed to import warp" to stdout when the optional GPU backend is
    # absent (always, on CPU); keep that out of our CLI's JSON output.
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        import mujoco.mjx  # noqa: F401


_import_mjx_quietly()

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

from mjxreward.env import ENV_DEFAULTS, SCENES, ArmEnv, make  # noqa: E402
from mjxreward.scene import ArmScene, Layout, load_scene  # noqa: E402
from mjxreward.training import (  # noqa: E402
    TrainConfig,
    TrainResult,
    evaluate,
    load_policy,
    train,
)
from mjxreward.rendering import render_run as render  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "ENV_DEFAULTS",
    "SCENES",
    "ArmEnv",
    "ArmScene",
    "Layout",
    "TrainConfig",
    "TrainResult",
    "evaluate",
    "load_policy",
    "load_scene",
    "make",
    "render",
    "train",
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
