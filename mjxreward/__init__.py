"""mjxreward: MJX arm environments and the optimised rewards of Xie et al. (2019).

The package follows the pipeline, each layer importing only those before it:
``rewards`` (the paper's equations, pure ``jnp``) -> ``envs`` (scenes on MJX, the scene
registry) -> ``runner`` (config, the compiled program base, the training loop, run
directories, checkpoints) <- ``agents`` (PPO/A2C, DDPG/SAC: programs registered with the
runner) -> ``experiments`` (the paper's tables: specs, runs, statistics, reports), with
``viz`` (plots, videos), ``bench`` and ``cli`` on top.
"""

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

from mjxreward.envs import ENV_DEFAULTS, SCENES, ArmEnv, ArmScene, Layout, load_scene, make  # noqa: E402
from mjxreward.envs import register_scene  # noqa: E402
from mjxreward import agents  # noqa: E402,F401  (registers ppo, a2c, ddpg, sac with the runner)
from mjxreward.runner import TrainConfig, TrainResult, evaluate, load_policy, train  # noqa: E402
from mjxreward.viz.rendering import render_run as render  # noqa: E402

from mjxreward._version import __version__  # noqa: E402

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
    "register_scene",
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
