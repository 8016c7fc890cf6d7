"""mjxreward: MJX arm environments and the optimised rewards of Xie et al. (2019).

The package follows the pipeline, each layer importing only those before it:
``rewards`` (the paper's equations, pure ``jnp``) -> ``envs`` (scenes on MJX, the scene
registry) -> ``runner`` (config, the agent registry, the compiled program base, the
training loop, run directories, checkpoints) <- ``agents`` (PPO/A2C, DDPG, SAC: each
registers itself) -> ``evaluation`` (the arm's per-layout episodes and recordings) ->
``experiments`` (the paper's tables: specs, runs, statistics, reports), with ``viz``
(plots, videos), ``evidence``, ``cluster`` (Ray and SLURM executors), ``bench`` and ``cli``
on top.

The names below are the user's API. They load on first use, so ``import
mjxreward.rewards`` stays pure ``jnp``: no Brax, no MuJoCo, no change to ``XLA_FLAGS``
(``mjxreward.envs`` sets the CPU flags, before JAX starts a backend). The equations'
parts (``position_reward``, ``reward_terms`` ...) are in :mod:`mjxreward.rewards`.

>>> import mjxreward
>>> mjxreward.TrainConfig(scene="A", reward="sa").algorithm
'ppo'
"""

import importlib as _importlib

from mjxreward._version import __version__

#: Each public name and the module it lives in (``(module, name there)`` when renamed).
_FACE = {
    # environments
    "make": "mjxreward.envs", "ArmEnv": "mjxreward.envs", "ArmScene": "mjxreward.envs",
    "Layout": "mjxreward.envs", "SCENES": "mjxreward.envs", "ENV_DEFAULTS": "mjxreward.envs",
    "load_scene": "mjxreward.envs", "register_scene": "mjxreward.envs",
    # training and its results
    "TrainConfig": "mjxreward.runner", "TrainResult": "mjxreward.runner",
    "train": "mjxreward.runner", "evaluate": "mjxreward.runner",
    "load_policy": "mjxreward.runner", "Policy": "mjxreward.runner", "render": ("mjxreward.video.rendering", "render_run"),
    "preset": "mjxreward.runner.presets",
    # the rewards a user picks
    "REWARDS": "mjxreward.rewards", "RewardParams": "mjxreward.rewards",
    "get_reward": "mjxreward.rewards", "sparse_reward": "mjxreward.rewards",
    "azimuth_reward": "mjxreward.rewards", "subtask_reward": "mjxreward.rewards",
    "discipline_update": "mjxreward.rewards",
}

__all__ = sorted(_FACE)


def __getattr__(name: str):
    where = _FACE.get(name)
    if where is None:
        raise AttributeError(f"module 'mjxreward' has no attribute {name!r}")
    module, attr = where if isinstance(where, tuple) else (where, name)
    value = getattr(_importlib.import_module(module), attr)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(_FACE))
