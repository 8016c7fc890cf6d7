"""Environments: the paper's arm scenes on MJX and a toy task, behind one scene registry.

Modules: ``scene`` (MJCF loading, layouts, obstacle geometry), ``settings`` (what
:func:`make` accepts, checked), ``arm`` (:class:`ArmEnv` and :func:`make`, Brax's ``Env``
interface), ``toy`` (a pure-JAX point-reaching task for
fast tests), ``registry`` (scene names -> env factories), ``heldout`` (the seeded
held-out layouts), ``workspace`` (the workspace-wide layout sampler of the
``randomize="workspace"`` level).
"""

from mjxreward._xla import configure_xla_flags as _configure_xla_flags

_configure_xla_flags()  # before JAX starts a backend; see mjxreward/_xla.py


def _import_mjx_quietly():
    # mujoco.mjx prints "Failed to import warp" to stdout when the optional GPU backend is
    # absent (always, on CPU); keep that out of our CLI's JSON output.
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        import mujoco.mjx  # noqa: F401


_import_mjx_quietly()

from mjxreward.envs.arm import ENV_DEFAULTS, ArmEnv, make  # noqa: E402
from mjxreward.envs.registry import SceneFactory, make_env, register_scene, scene_factory, scenes  # noqa: E402
from mjxreward.envs.scene import SCENES, ArmScene, Layout, load_scene  # noqa: E402
from mjxreward.envs.toy import ToyReach, make_toy  # noqa: E402

__all__ = ["ENV_DEFAULTS", "SCENES", "ArmEnv", "ArmScene", "Layout", "SceneFactory",
           "ToyReach", "load_scene", "make", "make_env", "make_toy", "register_scene",
           "scene_factory", "scenes"]
