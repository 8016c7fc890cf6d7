"""Workspace-wide layouts: a target anywhere in a reachable shell in front of the arm and
1-3 sphere obstacles of varied radius, one of them across the straight start-target
segment: the env's ``randomize="workspace"`` level (:mod:`mjxreward.envs.arm`), on the
model :data:`WORKSPACE_XML` (three obstacle slots; unused ones parked with radius 0).

The distributions (all uniform, independent unless stated):

* target: distance ``r`` from the shoulder pivot in ``SHELL`` (0.35-0.75 m), azimuth about
  the vertical through the shoulder in ``AZIMUTH`` (-30 to +70 degrees from +x), height
  in ``HEIGHT`` (0.08-0.45 m);
* obstacle count in {1, 2, 3} (one count per draw, so rejection does not bias it); radii
  in ``RADIUS`` (0.03-0.07 m);
* obstacle 0 "blocks": its centre is the point a fraction ``u`` in (0.35, 0.65) along the
  segment from the end effector's start to the target, moved perpendicular to it by
  ``radius + gap``, ``gap`` in (-0.02, 0.02) m, in a random direction, so its surface
  passes within 2 cm of the segment;
* obstacles 1 and 2: a point a fraction in (0.2, 0.8) along the segment plus an offset
  uniform in a cube of half-side ``SPREAD`` (0.15 m);
* unused obstacles sit at ``PARK``, far below the floor, with ``active`` False.

A candidate is rejected when an active obstacle's surface is within ``TARGET_CLEARANCE``
of the target or ``START_CLEARANCE`` of the arm in its start pose, or dips below the floor,
or the target breaks the scene's reach rules; of ``CANDIDATES`` drawn at once the first
valid one is used (``found`` says whether one was).
"""

from __future__ import annotations

from importlib.resources import files
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjxreward.envs.scene import MIN_TARGET_HEIGHT, TARGET_HALF_RANGE, ArmScene, Layout

MAX_OBSTACLES = 3
SHELL = (0.35, 0.75)
AZIMUTH = (np.deg2rad(-30.0), np.deg2rad(70.0))
HEIGHT = (MIN_TARGET_HEIGHT, 0.45)
RADIUS = (0.03, 0.07)
BLOCK_GAP = 0.02
SPREAD = 0.15
PARK = (0.0, 0.0, -10.0)
CANDIDATES = 16

#: The workspace level's model: the paper scenes' arm with MAX_OBSTACLES obstacle slots.
WORKSPACE_XML = str(files("mjxreward.scenes") / "workspace.xml")


class WorkspaceLayout(NamedTuple):
    """target (..., 3), obstacles (..., 3, 3) centres and radii (..., 3), m; active
    (..., 3) bool; found (...) bool (False: no valid candidate, the draw is unusable)."""

    target: jax.Array
    obstacles: jax.Array
    radii: jax.Array
    active: jax.Array
    found: jax.Array


def workspace_violations(scene: ArmScene, lay: WorkspaceLayout) -> dict:
    """Per-rule failure flags (batch dims lead) of workspace layouts: the scene's rules
    (``ArmScene.layout_violations``) on the active obstacles with their radii, and
    ``obstacle_below_floor``."""
    bad = scene.layout_violations(Layout(lay.target, lay.obstacles), lay.radii, lay.active)
    bad["obstacle_below_floor"] = jnp.any(lay.active & (lay.obstacles[..., 2] - lay.radii < 0.0), -1)
    return bad


def _unit_perpendicular(d, v):
    """A unit vector perpendicular to ``d`` (..., 3), from the random vector ``v``."""
    d = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
    p = v - jnp.sum(v * d, -1, keepdims=True) * d
    return p / jnp.maximum(jnp.linalg.norm(p, axis=-1, keepdims=True), 1e-9)


def default_workspace_layout(scene: ArmScene) -> WorkspaceLayout:
    """The layout written in the workspace model: its obstacles below z = -1 m are parked
    (inactive). The env falls back to it when no candidate of a draw is valid.

    >>> from mjxreward.envs import load_scene
    >>> lay = default_workspace_layout(load_scene("A", WORKSPACE_XML))
    >>> lay.active.tolist(), bool(lay.found)
    ([True, False, False], True)
    """
    base = scene.default_layout
    active = np.asarray(base.obstacles)[:, 2] > -1.0
    return WorkspaceLayout(jnp.asarray(base.target), jnp.asarray(base.obstacles),
                           jnp.asarray(scene.obstacle_radii), jnp.asarray(active), jnp.asarray(True))


def level_ranges(scene: ArmScene, level) -> tuple:
    """The target ranges ``(shell, azimuth, height)`` (each ``(lo, hi)``: m, rad, m) and
    the largest obstacle count at curriculum ``level`` in [0, 1]
    (:mod:`mjxreward.envs.curriculum`): each range widens linearly from the local
    half-range (:data:`~mjxreward.envs.scene.TARGET_HALF_RANGE`) around the default
    layout's target at 0 to the full range at 1; the count from 1 to 3.

    >>> from mjxreward.envs import load_scene
    >>> (r, _, _), most = level_ranges(load_scene("A", WORKSPACE_XML), 1.0)
    >>> [round(float(x), 2) for x in r], int(most)
    ([0.35, 0.75], 3)
    """
    level = jnp.clip(jnp.asarray(level, jnp.float32), 0.0, 1.0)
    sh, t = np.asarray(scene.shoulder_pos, np.float64), np.asarray(scene.default_layout.target, np.float64)
    rho0 = float(np.hypot(*(t - sh)[:2]))
    centre = (float(np.linalg.norm(t - sh)), float(np.arctan2(*(t - sh)[1::-1])), float(t[2]))
    half = (TARGET_HALF_RANGE[0], TARGET_HALF_RANGE[1] / rho0, TARGET_HALF_RANGE[2])
    ranges = []
    for (lo, hi), c, h in zip((SHELL, AZIMUTH, HEIGHT), centre, half):
        c = min(max(c, lo), hi)
        below, above = min(h, c - lo), min(h, hi - c)  # the local half-ranges, inside the full
        ranges.append((c - (below + level * (c - lo - below)), c + (above + level * (hi - c - above))))
    most = 1 + jnp.round(level * (MAX_OBSTACLES - 1)).astype(jnp.int32)
    return tuple(ranges), most


def sample_workspace_layout(scene: ArmScene, rng: jax.Array, count=None, level=None) -> WorkspaceLayout:
    """One workspace layout (jit- and vmap-safe); see the module docstring.

    Args:
      scene: any arm scene (its start pose, shoulder and reach rules are used).
      rng: a PRNG key.
      count: the number of obstacles, 1-3 (an int or int array); ``None`` draws it.
      level: a curriculum level in [0, 1] (a float or traced scalar) narrowing the target
        ranges and the obstacle count (:func:`level_ranges`); ``None``: the full ranges.

    >>> from mjxreward.envs import load_scene
    >>> lay = sample_workspace_layout(load_scene("A"), jax.random.PRNGKey(0))
    >>> lay.obstacles.shape, lay.radii.shape, bool(lay.active[0]), bool(lay.found)
    ((3, 3), (3,), True, True)
    """
    n, k = CANDIDATES, MAX_OBSTACLES
    ks = jax.random.split(rng, 9)
    u = lambda key, shape, lo, hi: jax.random.uniform(key, shape, minval=lo, maxval=hi)  # noqa: E731
    sh = jnp.asarray(scene.shoulder_pos)
    shell, azimuth, height, most = SHELL, AZIMUTH, HEIGHT, k
    if level is not None:
        (shell, azimuth, height), most = level_ranges(scene, level)
    r, phi, z = u(ks[0], (n,), *shell), u(ks[1], (n,), *azimuth), u(ks[2], (n,), *height)
    rho = jnp.sqrt(jnp.maximum(r**2 - (z - sh[2]) ** 2, 0.0))
    target = jnp.stack([sh[0] + rho * jnp.cos(phi), sh[1] + rho * jnp.sin(phi), z], -1)
    start = jnp.asarray(scene.home_ee)
    seg = target - start
    radii = u(ks[3], (n, k), *RADIUS)
    # One count for all candidates: rejection would otherwise favour fewer obstacles.
    count = jax.random.randint(ks[4], (), 1, most + 1) if count is None else jnp.asarray(count)
    active = jnp.broadcast_to(jnp.arange(k)[None, :] < count, (n, k))
    frac = jnp.concatenate([u(ks[5], (n, 1), 0.35, 0.65), u(ks[6], (n, k - 1), 0.2, 0.8)], -1)
    on_seg = start + frac[..., None] * seg[:, None, :]
    side = _unit_perpendicular(seg, jax.random.normal(ks[7], (n, 3)))
    block = on_seg[:, 0] + side * (radii[:, 0] + u(ks[8], (n,), -BLOCK_GAP, BLOCK_GAP))[:, None]
    others = on_seg[:, 1:] + u(jax.random.fold_in(rng, 1), (n, k - 1, 3), -SPREAD, SPREAD)
    centres = jnp.concatenate([block[:, None], others], 1)
    centres = jnp.where(active[..., None], centres, jnp.asarray(PARK, jnp.float32))
    cand = WorkspaceLayout(target, centres, radii, active, jnp.ones((n,), bool))
    bad = workspace_violations(scene, cand)
    ok = ~(bad["target_in_obstacle"] | bad["target_out_of_reach"] | bad["obstacle_on_arm"]
           | bad["obstacle_below_floor"])
    i = jnp.argmax(ok)
    return WorkspaceLayout(target[i], centres[i], radii[i], active[i], ok[i])
