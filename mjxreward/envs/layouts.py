"""Layout modes of :class:`~mjxreward.envs.arm.ArmEnv`, one small object per mode.

``randomize`` picks one (:data:`LAYOUT_MODES`): ``"none"`` (the env's fixed layout),
``"local"`` (a new draw around it at every reset) and ``"workspace"`` (workspace-wide
draws with per-episode obstacle radii and a varying obstacle count). A mode is built from
the scene's data alone -- :func:`make_layout_mode` ``(name, scene, layout)`` -- and knows
no env; the env asks it for the episode's layout and radii, the radii of a state, the
observation of the obstacles, and whether the physics must check penetration itself, and
never branches on the mode's name.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

import numpy as np

from mjxreward.envs.scene import Layout
from mjxreward.envs.workspace import (WorkspaceLayout, default_workspace_layout,
                                      sample_workspace_layout)


class FixedLayout:
    """``randomize="none"``: every episode on the env's own layout.

    Attributes:
      name: the ``randomize`` value.
      draws: whether a reset draws a new layout (so episodes differ).
      per_obstacle_obs: observation entries per obstacle.
      exact_contacts: whether the obstacles are checked by exact distances at every
        substep (they take no part in MJX contacts).
    """

    name = "none"
    draws = False
    per_obstacle_obs = 4
    exact_contacts = False

    def __init__(self, scene, layout: Layout):
        """``scene``: the :class:`~mjxreward.envs.scene.ArmScene`; ``layout``: the fixed
        layout (the ``"none"`` mode's every episode, the ``"local"`` draws' centre)."""
        self.scene = scene
        self.layout = Layout(np.asarray(layout.target, np.float32),
                             np.asarray(layout.obstacles, np.float32))
        self.num_obstacles = int(scene.num_obstacles)
        self._radii = np.asarray(scene.obstacle_radii, np.float32)

    def check_model(self, model) -> None:
        """Raises ``ValueError`` when the MuJoCo model cannot hold this mode's state."""

    def radii(self, d):
        """(K,) obstacle radii of the episode in ``d`` (MJX data), m."""
        del d
        return self._radii

    def draw(self, key, level=None) -> tuple[Layout, jax.Array | None]:
        """The episode's layout (and per-episode radii, or ``None``) for a reset; ``level``:
        the curriculum level of a training draw (the workspace mode's; others ignore it)."""
        del key, level
        return Layout(jnp.asarray(self.layout.target), jnp.asarray(self.layout.obstacles)), None

    def given(self, layout) -> tuple[Layout, jax.Array | None]:
        """A caller's layout (``reset_to``) as the episode's layout and radii."""
        return Layout(jnp.asarray(layout.target, jnp.float32),
                      jnp.asarray(layout.obstacles, jnp.float32)), None

    def obstacle_obs(self, to_obstacles, d_eo, radii):
        """(K * per_obstacle_obs,) the obstacles' part of the observation."""
        del radii
        return jnp.concatenate([to_obstacles, d_eo[:, None]], axis=-1).reshape(-1)


class LocalLayouts(FixedLayout):
    """``randomize="local"``: a new draw around the env's layout at every reset."""

    name = "local"
    draws = True

    def draw(self, key, level=None):
        del level
        return self.scene.sample_layout(key, self.layout), None


class WorkspaceLayouts(FixedLayout):
    """``randomize="workspace"``: workspace-wide draws, radii per episode (in the model's
    ``userdata``; 0 for an unused, parked slot), exact penetration checks."""

    name = "workspace"
    draws = True
    per_obstacle_obs = 5
    exact_contacts = True

    def check_model(self, model) -> None:
        if model.nuserdata < self.num_obstacles:
            raise ValueError(f"randomize='workspace' needs a model with nuserdata >= "
                             f"{self.num_obstacles} (the per-episode radii), got "
                             f"{model.nuserdata}")

    def radii(self, d):
        return d.userdata[: self.num_obstacles]

    def draw(self, key, level=None):
        """A workspace layout (at a curriculum ``level``: narrowed ranges); the default one
        (obstacle 0 only) when no draw is valid."""
        lay = sample_workspace_layout(self.scene, key, level=level)
        default = default_workspace_layout(self.scene)
        return self.given(jax.tree.map(lambda a, b: jnp.where(lay.found, a, b), lay, default))

    def given(self, layout):
        if not isinstance(layout, WorkspaceLayout):
            raise ValueError("randomize='workspace' needs a WorkspaceLayout (radii and "
                             f"active slots), got {type(layout).__name__}")
        radii = jnp.where(layout.active, jnp.asarray(layout.radii, jnp.float32), 0.0)
        return super().given(layout)[0], radii

    def obstacle_obs(self, to_obstacles, d_eo, radii):
        # A parked slot reads as absent: zero vector, "far" distance, radius 0.
        on = (radii > 0)[:, None]
        return jnp.concatenate(
            [jnp.where(on, to_obstacles, 0.0), jnp.where(on, d_eo[:, None], 1.0), radii[:, None]],
            axis=-1).reshape(-1)


#: The modes by their ``randomize`` name (classes: :func:`make_layout_mode` builds one).
LAYOUT_MODES = {m.name: m for m in (FixedLayout, LocalLayouts, WorkspaceLayouts)}


def layout_mode(name: str) -> type[FixedLayout]:
    """The mode called ``name`` (its class).

    >>> layout_mode("workspace").per_obstacle_obs
    5
    """
    if name not in LAYOUT_MODES:
        raise ValueError(f"randomize must be one of {tuple(LAYOUT_MODES)}, got {name!r}")
    return LAYOUT_MODES[name]


def make_layout_mode(name: str, scene, layout: Layout) -> FixedLayout:
    """The mode ``name`` of ``scene`` around its fixed ``layout``; checks that the scene's
    model can hold the mode's state (``ValueError`` otherwise).

    >>> from mjxreward.envs.scene import load_scene
    >>> scene = load_scene("A")
    >>> mode = make_layout_mode("none", scene, scene.default_layout)
    >>> mode.radii(None).tolist() == scene.obstacle_radii.tolist(), mode.draws
    (True, False)
    """
    mode = layout_mode(name)(scene, layout)
    mode.check_model(scene.model)
    return mode


__all__ = ["FixedLayout", "LAYOUT_MODES", "LocalLayouts", "WorkspaceLayouts", "layout_mode",
           "make_layout_mode"]
