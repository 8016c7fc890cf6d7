"""Scenes: MJCF loading and validation, layouts, obstacle geometry, randomised layouts.

No reward math lives here. A scene is an MJCF file (``scenes/`` ships as the package
``mjxreward.scenes``) holding the arm of ``arm.xml`` and:

* a site ``ee`` (the end effector E) on the last link;
* a mocap body ``target`` (the target T; a site only, no collision);
* mocap bodies ``obstacle0``, ``obstacle1``, ... each with one sphere geom of the same
  name (the obstacles O_k, colliding with every arm capsule; conaffinity 0 is allowed
  only in a model with ``nuserdata`` > 0, whose env checks the obstacles itself: the
  workspace model);
* a keyframe ``home``: the start pose.

The *layout* is the target position and the obstacle centres. It lives in the MJX data's
``mocap_pos``, so it travels with the physics state (Brax's ``AutoResetWrapper`` restores
it with ``pipeline_state``). The positions written in the MJCF are the scene's default
layout.

Randomised layouts (``ArmScene.sample_layout``), drawn independently per episode:

* target: uniform in the box ``default target +- TARGET_HALF_RANGE``
  (+-0.08, +-0.08, +-0.05 m);
* each obstacle centre: uniform in ``default centre +- OBSTACLE_HALF_RANGE``
  (+-0.04 m on each axis).

A draw is rejected (``ArmScene.layout_violations``) when the target's distance to any
obstacle surface is below ``TARGET_CLEARANCE`` (0.05 m: inside or touching an obstacle),
the target is out of reach (farther than ``REACH`` = 0.80 m or nearer than
``MIN_REACH`` = 0.20 m from the shoulder joint, or lower than ``MIN_TARGET_HEIGHT`` =
0.08 m above the floor), or an obstacle is within ``START_CLEARANCE`` (0.03 m) of the arm's
collision capsules in the start pose. ``SAMPLE_CANDIDATES`` (8) draws are made at once; the
first valid one is used, and the default layout when none is (it never happened in the
documented ranges; ``tests/test_scenes.py`` checks the rate).
"""

from __future__ import annotations

import dataclasses
import os
from importlib.resources import files
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

TARGET_HALF_RANGE = (0.08, 0.08, 0.05)
OBSTACLE_HALF_RANGE = (0.04, 0.04, 0.04)
TARGET_CLEARANCE = 0.05
START_CLEARANCE = 0.03
REACH = 0.80
MIN_REACH = 0.20
MIN_TARGET_HEIGHT = 0.08
SAMPLE_CANDIDATES = 8

ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")


@dataclasses.dataclass(frozen=True)
class SceneSpec:
    """A registered scene: its name, MJCF file and a one-line description."""

    name: str
    xml_file: str
    description: str

    @property
    def xml_path(self) -> str:
        return str(files("mjxreward.scenes") / self.xml_file)


#: The registered scenes, by upper-case name ('A', 'B').
SCENES: dict[str, SceneSpec] = {
    "A": SceneSpec("A", "scene_a.xml", "one obstacle between the start pose and the target"),
    "B": SceneSpec("B", "scene_b.xml", "two interfering obstacles on the straight path"),
}


def resolve_scene(name) -> SceneSpec:
    """The :class:`SceneSpec` called ``name`` (case-insensitive)."""
    key = str(name).upper() if isinstance(name, str) else None
    if key not in SCENES:
        raise ValueError(f"unknown scene {name!r}; choose one of {sorted(SCENES)} (case-insensitive)")
    return SCENES[key]


class Layout(NamedTuple):
    """Target and obstacle centres (a pytree; batch dims lead).

    Attributes:
      target: (..., 3) the target T, m.
      obstacles: (..., K, 3) the obstacle centres O_k, m.

    >>> import jax, jax.numpy as jnp
    >>> one = Layout(target=jnp.array([0.6, 0.3, 0.15]), obstacles=jnp.zeros((2, 3)))
    >>> batch = jax.tree.map(lambda x: jnp.stack([x] * 5), one)  # 5 layouts, for vmap
    >>> batch.target.shape, batch.obstacles.shape
    ((5, 3), (5, 2, 3))
    """

    target: jax.Array
    obstacles: jax.Array


def load_model(xml_path: str) -> mujoco.MjModel:
    """Loads and validates an MJCF scene; a bad file raises ``ValueError``.

    Args:
      xml_path: path to the MJCF file.

    Returns:
      The compiled ``mujoco.MjModel``.
    """
    path = os.fspath(xml_path)
    if not os.path.isfile(path):
        raise ValueError(f"scene file {path!r} does not exist; give an MJCF file or a scene name {sorted(SCENES)}")
    try:
        model = mujoco.MjModel.from_xml_path(path)
    except Exception as exc:  # mujoco raises ValueError with the parser's message
        raise ValueError(f"cannot load MJCF {path!r}: {exc}") from exc
    validate_model(model, path)
    return model


def _name(model, objtype, i):
    return mujoco.mj_id2name(model, objtype, i) or ""


def validate_model(model: mujoco.MjModel, source: str = "<model>") -> None:
    """Raises ``ValueError`` unless ``model`` has what the env needs (see module doc)."""
    problems = []
    joints = [_name(model, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(model.njnt)]
    if tuple(joints) != ARM_JOINTS or not np.all(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE):
        problems.append(f"joints must be the 6 hinges {list(ARM_JOINTS)}, found {joints}")
    if model.nu != 6 or not np.all(model.actuator_trnid[:, 0] == np.arange(model.nu)):
        problems.append(f"need 6 motors, one per joint in joint order, found {model.nu} actuators")
    elif not np.all(model.actuator_ctrllimited):
        problems.append("every actuator needs a ctrlrange (the torque limit)")
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ee") < 0:
        problems.append("no site named 'ee' (the end effector)")
    tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "target")
    if tid < 0 or model.body_mocapid[tid] < 0:
        problems.append("no mocap body named 'target'")
    k = 0
    while mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"obstacle{k}") >= 0:
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"obstacle{k}")
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"obstacle{k}")
        if model.body_mocapid[bid] < 0:
            problems.append(f"body 'obstacle{k}' must be a mocap body")
        if gid < 0 or model.geom_type[gid] != mujoco.mjtGeom.mjGEOM_SPHERE or model.geom_bodyid[gid] != bid:
            problems.append(f"body 'obstacle{k}' needs a sphere geom named 'obstacle{k}'")
        elif model.geom_conaffinity[gid] == 0 and model.nuserdata == 0:
            # conaffinity 0 only where the env checks the obstacles itself (per-episode
            # radii in userdata: the workspace model, scenes/workspace.xml).
            problems.append(f"geom 'obstacle{k}' must have conaffinity 1 to collide with the arm")
        k += 1
    if k == 0:
        problems.append("no obstacle: need mocap bodies 'obstacle0', 'obstacle1', ...")
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home") < 0:
        problems.append("no keyframe named 'home' (the start pose)")
    if problems:
        raise ValueError(f"invalid scene {source}: " + "; ".join(problems))


def commit_eager(tree):
    """``tree`` with every array committed to its device, when called eagerly (a traced
    ``tree`` is returned as it is).

    JAX keys a jitted function's compiled programs on whether each input is committed. A
    jitted step's outputs are, while an eager reset's ``jnp.zeros`` are not, so without this
    ``jax.jit(env.step)`` compiled twice: once for the reset state, once for its own output.

    >>> import jax.numpy as jnp
    >>> jnp.zeros(2).committed, commit_eager({"a": jnp.zeros(2)})["a"].committed
    (False, True)
    """
    leaves = jax.tree.leaves(tree)
    if any(isinstance(x, jax.core.Tracer) for x in leaves):
        return tree
    return jax.tree.map(lambda x: jax.device_put(x, x.sharding) if isinstance(x, jax.Array) else x, tree)


def point_segment_distance(p, a, b):
    """Distance from points to line segments (numpy in, numpy out; jax in, jax out).

    The scene's clearance measure: an obstacle centre's distance to a link or to the
    straight start-target segment.

    Args:
      p: points, shape (..., 3), metres.
      a: segment starts, shape broadcastable with ``p``, (..., 3), metres.
      b: segment ends, same shape as ``a``; ``a == b`` is a point.

    Returns:
      The distances, shape ``p.shape[:-1]`` broadcast with ``a.shape[:-1]``, metres.

    >>> import numpy as np
    >>> float(point_segment_distance(np.array([0.5, 1.0, 0.0]), np.zeros(3), np.array([1.0, 0, 0])))
    1.0
    >>> float(point_segment_distance(np.array([2.0, 0.0, 0.0]), np.zeros(3), np.array([1.0, 0, 0])))
    1.0
    """
    xp = jnp if isinstance(p, jax.Array) or isinstance(a, jax.Array) else np
    ab = b - a
    t = xp.clip(xp.sum((p - a) * ab, -1) / xp.maximum(xp.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
    closest = a + t[..., None] * ab
    return xp.sqrt(xp.sum((p - closest) ** 2, -1))


class ArmScene:
    """A loaded scene: the native model plus the ids and geometry the env needs.

    Attributes:
      name: the scene's name ('A', 'B', or the file for a user MJCF).
      model: the ``mujoco.MjModel``.
      num_obstacles: K.
      obstacle_radii: (K,) sphere radii, m.
      home_qpos: (6,) the start pose, rad.
      default_layout: the :class:`Layout` written in the MJCF.
      ctrl_limit: (6,) torque limits, N m (the actuators' ctrlrange upper bound).
      arm_geoms: ids of the arm's colliding capsules.
      arm_half, arm_radius: (n,) each arm geom's capsule half-length (0 for a non-capsule)
        and radius (its bounding radius for a non-capsule), m.
      floor_z: height of the colliding floor plane, m (``None`` without one).
      start_segments: ((n, 3), (n, 3), (n,)) the capsules' axis end points and radii in
        the start pose (for the start-clearance check).

    >>> scene = load_scene("B")
    >>> scene.name, scene.num_obstacles, scene.obstacle_radii.tolist()
    ('B', 2, [0.05, 0.05])
    >>> scene.default_layout.obstacles.shape
    (2, 3)
    """

    def __init__(self, model: mujoco.MjModel, name: str = "<model>"):
        validate_model(model, name)
        self.name = name
        self.model = model
        m = model
        self.ee_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
        self.target_mocap = int(m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "target")])
        obstacle_bodies, obstacle_geoms = [], []
        while mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"obstacle{len(obstacle_bodies)}") >= 0:
            k = len(obstacle_bodies)
            obstacle_bodies.append(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"obstacle{k}"))
            obstacle_geoms.append(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"obstacle{k}"))
        self.num_obstacles = len(obstacle_bodies)
        self.obstacle_mocap = np.array([m.body_mocapid[b] for b in obstacle_bodies], np.int32)
        self.obstacle_geoms = np.array(obstacle_geoms, np.int32)
        self.obstacle_radii = np.array([m.geom_size[g, 0] for g in obstacle_geoms], np.float32)
        key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
        self.home_qpos = np.array(m.key_qpos[key], np.float32)
        self.default_layout = Layout(
            np.array(m.body_pos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "target")], np.float32),
            np.array([m.body_pos[b] for b in obstacle_bodies], np.float32),
        )
        self.ctrl_limit = np.array(m.actuator_ctrlrange[:, 1], np.float32)
        self.joint_range = np.array(m.jnt_range, np.float32)
        # The arm's colliding geoms: those on bodies with a joint and a contype bit.
        arm_bodies = set(int(b) for b in m.jnt_bodyid)
        self.arm_geoms = np.array(
            [g for g in range(m.ngeom) if m.geom_contype[g] and self._on_arm(m, g, arm_bodies)], np.int32
        )
        # Each arm geom as a capsule: half-length along its z axis (0 for other shapes) and
        # radius (the bounding radius for other shapes). The env and the planners use these.
        g = self.arm_geoms
        capsule = np.isin(m.geom_type[g], (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER))
        self.arm_half = np.where(capsule, m.geom_size[g, 1], 0.0).astype(np.float32)
        self.arm_radius = np.where(capsule, m.geom_size[g, 0], m.geom_rbound[g]).astype(np.float32)
        floor = [i for i in range(m.ngeom)
                 if m.geom_type[i] == mujoco.mjtGeom.mjGEOM_PLANE and m.geom_conaffinity[i]]
        self.floor_z = float(m.geom_pos[floor[0], 2]) if floor else None
        data = mujoco.MjData(m)
        data.qpos[:] = self.home_qpos
        mujoco.mj_kinematics(m, data)
        self.home_ee = np.array(data.site_xpos[self.ee_site], np.float32)
        self.shoulder_pos = np.array(data.xpos[m.jnt_bodyid[1]], np.float32)  # shoulder_lift pivot
        # Each link as its capsule in the home pose (its axis end points and radius), so
        # an obstacle beside a long link is judged by its distance to the capsule, not to
        # the link's bounding sphere. The same arm_half/arm_radius as the env's collisions.
        ends0, ends1 = [], []
        for g, half in zip(self.arm_geoms, self.arm_half):
            c, axis = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)[:, 2]
            ends0.append(c - half * axis)
            ends1.append(c + half * axis)
        radii = self.arm_radius
        self.start_segments = (np.array(ends0, np.float32), np.array(ends1, np.float32), np.array(radii, np.float32))

    @property
    def length_scale(self) -> float:
        """The scene's length scale l for eqs. 1-2, m: the distance from the end effector's
        start (the home pose) to the target of the default layout. Fixed by this rule from
        the geometry alone, never from training results (docs/rewards.md)."""
        return float(np.linalg.norm(self.default_layout.target - self.home_ee))

    @staticmethod
    def _on_arm(m, g, arm_bodies):
        b = int(m.geom_bodyid[g])
        while b != 0:
            if b in arm_bodies:
                return True
            b = int(m.body_parentid[b])
        return False

    # ------------------------------------------------------------------ layouts

    def layout_violations(self, layout: Layout, radii=None, active=None):
        """Per-rule failure flags of a layout (numpy or jnp; batch dims lead).

        Args:
          layout: target (..., 3) and obstacle centres (..., K, 3), m.
          radii: (..., K) obstacle radii, m (default: the scene's).
          active: (..., K) bool, the obstacles that count (default: all).

        Returns:
          A dict of (...) bool arrays: ``target_in_obstacle``, ``target_out_of_reach``,
          ``obstacle_on_arm`` (an obstacle overlaps the arm in the start pose).
        """
        xp = jnp if isinstance(layout.target, jax.Array) else np
        t = layout.target
        o = layout.obstacles
        r = self.obstacle_radii if radii is None else radii
        on = True if active is None else active
        d_to = xp.sqrt(xp.sum((t[..., None, :] - o) ** 2, -1)) - r  # (..., K)
        reach = xp.sqrt(xp.sum((t - self.shoulder_pos) ** 2, -1))
        a, b, rad = self.start_segments
        seg = point_segment_distance(o[..., :, None, :], a, b)  # (..., K, n)
        gap = seg - rad - xp.asarray(r)[..., None]
        return {
            "target_in_obstacle": xp.any(on & (d_to < TARGET_CLEARANCE), -1),
            "target_out_of_reach": (reach > REACH) | (reach < MIN_REACH) | (t[..., 2] < MIN_TARGET_HEIGHT),
            "obstacle_on_arm": xp.any(xp.asarray(on)[..., None] & (gap < START_CLEARANCE), (-2, -1)),
        }

    def check_layout(self, target=None, obstacles=None) -> Layout:
        """Validates a user layout (``None`` keeps the default); raises ``ValueError``.

        Args:
          target: (3,) target position, m.
          obstacles: (K, 3) obstacle centres, m.

        Returns:
          The layout as float32 numpy arrays.
        """
        t = self.default_layout.target if target is None else np.asarray(target, np.float32)
        o = self.default_layout.obstacles if obstacles is None else np.asarray(obstacles, np.float32)
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise ValueError(f"target must be 3 finite coordinates (m), got {target!r}")
        k = self.num_obstacles
        if o.shape != (k, 3) or not np.all(np.isfinite(o)):
            raise ValueError(f"obstacles must be {k} finite centre(s) of shape ({k}, 3) in scene {self.name}, got {obstacles!r}")
        layout = Layout(t, o)
        bad = {key: bool(v) for key, v in self.layout_violations(layout).items()}
        if bad["target_in_obstacle"]:
            d = np.linalg.norm(t - o, axis=-1) - self.obstacle_radii
            raise ValueError(
                f"target {t.tolist()} is inside or within {TARGET_CLEARANCE} m of an obstacle "
                f"(surface distances {np.round(d, 4).tolist()} m); allowed: >= {TARGET_CLEARANCE} m"
            )
        if bad["target_out_of_reach"]:
            reach = float(np.linalg.norm(t - self.shoulder_pos))
            raise ValueError(
                f"target {t.tolist()} is out of reach ({reach:.3f} m from the shoulder at "
                f"{self.shoulder_pos.round(4).tolist()}, height {t[2]:.3f} m); allowed: "
                f"{MIN_REACH} <= distance <= {REACH} m and height >= {MIN_TARGET_HEIGHT} m"
            )
        if bad["obstacle_on_arm"]:
            raise ValueError(
                f"obstacles {o.tolist()} overlap the arm in its start pose; allowed: >= "
                f"{START_CLEARANCE} m between every obstacle and every arm link"
            )
        return layout

    def sample_layout(self, rng: jax.Array, base: Layout | None = None) -> Layout:
        """A random valid layout around ``base`` (default: the scene's), jit-safe.

        Args:
          rng: a PRNG key.
          base: the layout the ranges are centred on.

        Returns:
          A :class:`Layout` of jnp arrays; ``base`` when no candidate is valid.
        """
        base = self.default_layout if base is None else base
        k_t, k_o = jax.random.split(rng)
        n, k = SAMPLE_CANDIDATES, self.num_obstacles
        half_t = jnp.asarray(TARGET_HALF_RANGE, jnp.float32)
        half_o = jnp.asarray(OBSTACLE_HALF_RANGE, jnp.float32)
        t = jnp.asarray(base.target) + jax.random.uniform(k_t, (n, 3), minval=-1.0, maxval=1.0) * half_t
        o = jnp.asarray(base.obstacles) + jax.random.uniform(k_o, (n, k, 3), minval=-1.0, maxval=1.0) * half_o
        bad = self.layout_violations(Layout(t, o))
        ok = ~(bad["target_in_obstacle"] | bad["target_out_of_reach"] | bad["obstacle_on_arm"])
        i = jnp.argmax(ok)
        found = ok[i]
        return Layout(
            jnp.where(found, t[i], jnp.asarray(base.target)),
            jnp.where(found, o[i], jnp.asarray(base.obstacles)),
        )


def load_scene(scene="A", xml_path: str | None = None) -> ArmScene:
    """An :class:`ArmScene` for a registered scene name, or a user MJCF at ``xml_path``.

    The model is validated on loading (the bodies, sites and actuators the env needs); a
    user MJCF that lacks one is refused with a ``ValueError`` naming it.

    >>> load_scene("a").default_layout.target.round(3).tolist()  # m, from scenes/scene_a.xml
    [0.618, 0.333, 0.135]
    >>> load_scene("C")
    Traceback (most recent call last):
    ValueError: unknown scene 'C'; choose one of ['A', 'B'] (case-insensitive)
    """
    if xml_path is not None:
        return ArmScene(load_model(xml_path), name=os.path.basename(os.fspath(xml_path)))
    spec = resolve_scene(scene)
    return ArmScene(load_model(spec.xml_path), name=spec.name)
