"""Environments: the paper's arm scenes on MJX and a toy task, behind one scene registry.

Modules: ``scene`` (MJCF loading, layouts, obstacle geometry), ``arm`` (:class:`ArmEnv`
and :func:`make`, Brax's ``Env`` interface), ``toy`` (a pure-JAX point-reaching task for
fast tests), ``registry`` (scene names -> env factories), ``heldout`` (the seeded
held-out layouts), ``workspace`` (the workspace-wide layout sampler of the
``randomize="workspace"`` level).
"""

from mjxreward.envs.arm import ENV_DEFAULTS, ArmEnv, make
from mjxreward.envs.registry import SceneFactory, make_env, register_scene, scene_factory, scenes
from mjxreward.envs.scene import SCENES, ArmScene, Layout, load_scene
from mjxreward.envs.toy import ToyReach, make_toy

__all__ = ["ENV_DEFAULTS", "SCENES", "ArmEnv", "ArmScene", "Layout", "SceneFactory",
           "ToyReach", "load_scene", "make", "make_env", "make_toy", "register_scene",
           "scene_factory", "scenes"]
