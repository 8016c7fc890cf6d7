"""Native-MuJoCo kinematics of an arm scene for planners: collision checks by the env's own
rule, damped-least-squares inverse kinematics and end-effector path lengths.

Collision is what :class:`mjxreward.envs.arm.ArmEnv` calls one: an arm capsule within its
radius of an obstacle sphere, or below the floor (exact capsule/sphere/plane distances).
Two checkers compute it: ``"mujoco"`` (MuJoCo's own ``mj_geomDistance`` on each arm
capsule and each obstacle and floor geom, the default wherever every arm geom is a
capsule or sphere) and ``"numpy"`` (the env's formulas in NumPy: any arm geom, as its
capsule or bounding sphere). They agree on every configuration tested
(``tests/test_planners.py``); the MuJoCo one is 5-6x faster (docs/environments.md;
``python -m mjxreward.bench planner --check-cost``).
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np

from mjxreward.envs.scene import ArmScene, Layout, point_segment_distance


class ArmKinematics:
    """Forward/inverse kinematics and collision checks of ``scene`` for one layout.

    Args:
      scene: the loaded scene.
      layout: the target and obstacle centres, m (a ``WorkspaceLayout``: its radii and
        active slots too).
      margin: extra clearance a configuration must keep from obstacles and floor, m (a
        planner's straight segments are checked at a finite resolution).

    >>> from mjxreward.envs import load_scene
    >>> s = load_scene("A")
    >>> kin = ArmKinematics(s, s.default_layout)
    >>> kin.in_collision(s.home_qpos), bool(np.linalg.norm(kin.ee(s.home_qpos) - s.home_ee) < 1e-6)
    (False, True)
    """

    def __init__(self, scene: ArmScene, layout: Layout, margin: float = 0.0, checker: str = "auto"):
        self.scene, self.margin = scene, float(margin)
        m = scene.model
        self.model, self.data = m, mujoco.MjData(m)
        self.target = np.asarray(layout.target, np.float64)
        self.obstacles = np.asarray(layout.obstacles, np.float64).reshape(-1, 3)
        # A workspace layout carries its own radii; its unused slots count with radius 0.
        radii = getattr(layout, "radii", None)
        radii = scene.obstacle_radii if radii is None else radii
        active = getattr(layout, "active", None)
        self.radii = np.where(True if active is None else active, radii, 0.0).astype(np.float64).reshape(-1)
        self.lower, self.upper = scene.joint_range[:6, 0].astype(np.float64), scene.joint_range[:6, 1].astype(np.float64)
        self.checker = self._choose_checker(checker)

    def _choose_checker(self, checker: str) -> str:
        """Sets up the MuJoCo checker (a model copy with this layout's radii, the obstacle
        bodies at its centres) and returns the checker's name."""
        if checker not in ("auto", "mujoco", "numpy"):
            raise ValueError(f"checker must be 'auto', 'mujoco' or 'numpy', got {checker!r}")
        m, s = self.model, self.scene
        # ints on both sides: a numpy int never equals MuJoCo's enum in a tuple test
        shapes = (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_SPHERE))
        native_ok = all(int(m.geom_type[g]) in shapes for g in s.arm_geoms)
        if checker == "numpy" or (checker == "auto" and not native_ok):
            return "numpy"
        if not native_ok:
            raise ValueError("checker='mujoco' needs capsule or sphere arm geoms; use 'numpy'")
        geoms = np.asarray(s.obstacle_geoms)
        if not np.array_equal(m.geom_size[geoms, 0], self.radii):  # per-layout radii
            m = copy.copy(m)
            m.geom_size[geoms, 0] = self.radii
            self.model, self.data = m, mujoco.MjData(m)
        self.data.mocap_pos[np.asarray(s.obstacle_mocap)] = self.obstacles
        others = [int(g) for g, r in zip(geoms, self.radii) if r > 0]  # parked slots: none
        if s.floor_z is not None:
            others += [i for i in range(m.ngeom) if int(m.geom_type[i]) == int(mujoco.mjtGeom.mjGEOM_PLANE)
                       and m.geom_conaffinity[i]]
        self._pairs = [(int(a), o) for o in others for a in s.arm_geoms]
        self._fromto = np.zeros(6)
        return "mujoco"

    def _forward(self, q, jacobian: bool = False) -> None:
        self.data.qpos[:6] = q
        mujoco.mj_kinematics(self.model, self.data)
        if jacobian:  # mj_jacSite reads the com-based motion dofs
            mujoco.mj_comPos(self.model, self.data)

    def ee(self, q) -> np.ndarray:
        """(3,) end-effector position at joint angles ``q`` (6,), m."""
        self._forward(q)
        return self.data.site_xpos[self.scene.ee_site].copy()

    def capsule_axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Both (n, 3) end points of each arm capsule's axis, m, in the configuration last
        set by ``ee``, ``in_collision`` or ``clearance``."""
        s = self.scene
        centre = self.data.geom_xpos[s.arm_geoms]
        axis = self.data.geom_xmat[s.arm_geoms].reshape(-1, 3, 3)[:, :, 2]
        return centre - s.arm_half[:, None] * axis, centre + s.arm_half[:, None] * axis

    def in_collision(self, q) -> bool:
        """True when configuration ``q`` puts an arm capsule within ``margin`` of an
        obstacle surface or of the floor."""
        self._forward(q)
        if self.checker == "mujoco":
            reach, d, m, ft = self.margin + 1e-3, self.data, self.model, self._fromto
            return any(mujoco.mj_geomDistance(m, d, a, o, reach, ft) < self.margin
                       for a, o in self._pairs)
        s = self.scene
        a, b = self.capsule_axes()
        dist = point_segment_distance(self.obstacles[:, None, :], a[None], b[None])  # (K, n)
        if np.any(dist < s.arm_radius[None] + self.radii[:, None] + self.margin):
            return True
        return s.floor_z is not None and bool(
            np.any(np.minimum(a[:, 2], b[:, 2]) - s.arm_radius < s.floor_z + self.margin))

    def clearance(self, q) -> float:
        """The smallest distance, m, from an arm capsule to an obstacle surface or the floor
        at configuration ``q``, less ``margin`` (negative: ``in_collision``; the same rule)."""
        self._forward(q)
        if self.checker == "mujoco":
            m, d, ft = self.model, self.data, self._fromto
            return min((mujoco.mj_geomDistance(m, d, a, o, 10.0, ft) for a, o in self._pairs),
                       default=np.inf) - self.margin  # nothing to hit: no active obstacle, no floor
        s = self.scene
        a, b = self.capsule_axes()
        dist = point_segment_distance(self.obstacles[:, None, :], a[None], b[None])
        c = float(np.min(dist - s.arm_radius[None] - self.radii[:, None]))
        if s.floor_z is not None:
            c = min(c, float(np.min(np.minimum(a[:, 2], b[:, 2]) - s.arm_radius)) - s.floor_z)
        return c - self.margin

    def joint_reach(self) -> np.ndarray:
        """(6,) for each arm joint, a bound, m per rad (m per m for a slide joint), on the
        speed of any arm capsule point per unit of that joint's velocity, in every
        configuration: the distances down the chain of joint anchors to the capsule's
        farther axis end, plus its radius (each a rigid distance; the triangle inequality).
        ``mjxreward.planners.certify`` walks segments by it."""
        m, d, s = self.model, self.data, self.scene
        self._forward(s.home_qpos[:6])
        joints = [j for j in range(m.njnt) if m.jnt_qposadr[j] < 6]
        reach = np.zeros(6)
        for g, half, r in zip(s.arm_geoms, s.arm_half, s.arm_radius):
            chain, b = [], int(m.geom_bodyid[g])  # the joints that move geom g, root first
            while b > 0:
                chain = [j for j in joints if m.jnt_bodyid[j] == b] + chain
                b = int(m.body_parentid[b])
            centre, axis = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)[:, 2]
            ends = (centre - half * axis, centre + half * axis)
            last = d.xanchor[chain[-1]]  # the geom is rigid from here on
            own = max(float(np.linalg.norm(e - last)) for e in ends) + float(r)
            tail = 0.0  # the bound from the chain's last anchor back to joint j's, built outward
            for i in range(len(chain) - 1, -1, -1):
                j = chain[i]
                if i + 1 < len(chain):
                    tail += float(np.linalg.norm(d.xanchor[chain[i + 1]] - d.xanchor[j]))
                bound = tail + own
                if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE:
                    bound = 1.0
                k = int(m.jnt_qposadr[j])
                reach[k] = max(reach[k], bound)
        return reach

    def solve_ik(self, target, q0, iterations: int = 200, tolerance: float = 0.01,
                 damping: float = 0.05) -> np.ndarray | None:
        """Joint angles (6,) putting the end effector within ``tolerance`` of ``target``,
        by damped least squares from ``q0`` inside the joint limits; ``None`` if it fails."""
        q = np.clip(np.asarray(q0, np.float64), self.lower, self.upper)
        jac = np.zeros((3, self.model.nv))
        for _ in range(iterations):
            self._forward(q, jacobian=True)
            err = np.asarray(target, np.float64) - self.data.site_xpos[self.scene.ee_site]
            if np.linalg.norm(err) < tolerance:
                return q
            mujoco.mj_jacSite(self.model, self.data, jac, None, self.scene.ee_site)
            j = jac[:, :6]
            dq = j.T @ np.linalg.solve(j @ j.T + damping**2 * np.eye(3), err)
            q = np.clip(q + dq, self.lower, self.upper)
        return None

    def ee_path_length(self, joint_path: np.ndarray) -> float:
        """Length of the end effector's path through a dense joint-space path (N, 6), m."""
        pts = np.array([self.ee(q) for q in joint_path])
        return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=-1)))
