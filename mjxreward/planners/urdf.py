"""The arm of a scene as URDF and SRDF, for planners that read a robot description (mplib).

The arm exists only as MJCF. :func:`arm_urdf` writes the kinematic chain from the loaded
MuJoCo model: one link per body from the arm's base to the last wrist, one revolute joint
per hinge (axis, position and limits as in the model) and a fixed ``ee`` link at the
end-effector site. URDF has no capsule, so each colliding capsule of the arm
(``scene.arm_geoms``) becomes a cylinder of its axis length and two spheres at its ends:
the same solid. Only those capsules collide in the env, so only they are written.

:func:`arm_srdf` disables every pair of links: the env's arm never collides with itself
(its capsules have conaffinity 0), so a planner must not check self-collision either.
"""

from __future__ import annotations

import itertools
from xml.sax.saxutils import quoteattr

import mujoco
import numpy as np

from mjxreward.envs.scene import ArmScene

#: The name of the fixed link at the end-effector site.
EE_LINK = "ee"


def _rpy(quat: np.ndarray) -> tuple[float, float, float]:
    """URDF's fixed-axis roll, pitch, yaw of a MuJoCo (w, x, y, z) quaternion."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, np.float64))
    r = mat.reshape(3, 3)
    pitch = float(np.arcsin(np.clip(-r[2, 0], -1.0, 1.0)))
    if abs(r[2, 0]) < 1 - 1e-9:
        return float(np.arctan2(r[2, 1], r[2, 2])), pitch, float(np.arctan2(r[1, 0], r[0, 0]))
    return 0.0, pitch, float(np.arctan2(-r[0, 1], r[1, 1]))  # gimbal lock: yaw carries it


def _origin(pos, quat=(1.0, 0.0, 0.0, 0.0)) -> str:
    r, p, y = _rpy(np.asarray(quat))
    x = np.asarray(pos, np.float64)
    return f'<origin xyz="{x[0]:.9g} {x[1]:.9g} {x[2]:.9g}" rpy="{r:.9g} {p:.9g} {y:.9g}"/>'


def arm_chain(scene: ArmScene) -> list[int]:
    """Body ids from the body that holds the first arm joint's parent to the last wrist."""
    m = scene.model
    body = int(m.site_bodyid[scene.ee_site])
    chain = []
    while body > 0:
        chain.append(body)
        if m.body_jntnum[body] == 0 and len(chain) > 1:
            break  # the fixed base the first joint hangs from
        body = int(m.body_parentid[body])
    return chain[::-1]


def arm_urdf(scene: ArmScene, name: str = "mjxreward_arm") -> str:
    """The arm of ``scene`` as a URDF document.

    Args:
      scene: the loaded scene.
      name: the robot's name.

    Returns:
      The URDF text; joint names are the MJCF's, links are named after the MJCF bodies.

    Raises:
      ValueError: an arm body with more than one joint, or a joint that is not a hinge at
        its body's origin.

    >>> from mjxreward.envs import load_scene
    >>> text = arm_urdf(load_scene("A"))
    >>> text.count("<joint "), text.count('type="revolute"'), text.count("<cylinder ")
    (7, 6, 5)
    """
    m = scene.model
    chain = arm_chain(scene)
    body_name = lambda b: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)  # noqa: E731
    arm_geoms = {int(g) for g in scene.arm_geoms}
    out = [f"<robot name={quoteattr(name)}>"]
    for b in chain:
        out.append(f"  <link name={quoteattr(body_name(b))}>")
        for g in np.flatnonzero(m.geom_bodyid == b):
            if int(g) not in arm_geoms:
                continue
            if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_CAPSULE:
                raise ValueError(f"arm geom {int(g)} is not a capsule (type {int(m.geom_type[g])})")
            radius, half = float(m.geom_size[g, 0]), float(m.geom_size[g, 1])
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, m.geom_quat[g])
            axis = mat.reshape(3, 3)[:, 2]
            pieces = [(m.geom_pos[g], m.geom_quat[g], f'<cylinder radius="{radius:.9g}" length="{2 * half:.9g}"/>')]
            pieces += [(m.geom_pos[g] + s * half * axis, (1.0, 0.0, 0.0, 0.0), f'<sphere radius="{radius:.9g}"/>')
                       for s in (-1.0, 1.0)]
            for pos, quat, shape in pieces:
                out.append(f"    <collision>{_origin(pos, quat)}<geometry>{shape}</geometry></collision>")
        out.append("  </link>")
    for parent, child in zip(chain, chain[1:]):
        if m.body_jntnum[child] != 1:
            raise ValueError(f"arm body {body_name(child)!r} has {int(m.body_jntnum[child])} joints; "
                             "the URDF export needs exactly one")
        j = int(m.body_jntadr[child])
        if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE or np.any(np.abs(m.jnt_pos[j]) > 1e-12):
            raise ValueError(f"joint {j} is not a hinge at its body's origin")
        lo, hi = (float(v) for v in m.jnt_range[j])
        ax = m.jnt_axis[j]
        out.append(f"  <joint name={quoteattr(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j))} "
                   f'type="revolute"><parent link={quoteattr(body_name(parent))}/>'
                   f"<child link={quoteattr(body_name(child))}/>{_origin(m.body_pos[child], m.body_quat[child])}"
                   f'<axis xyz="{ax[0]:.9g} {ax[1]:.9g} {ax[2]:.9g}"/>'
                   f'<limit lower="{lo:.9g}" upper="{hi:.9g}" effort="1" velocity="1"/></joint>')
    last = chain[-1]
    out.append(f"  <link name={quoteattr(EE_LINK)}/>")
    out.append(f'  <joint name="ee_fixed" type="fixed"><parent link={quoteattr(body_name(last))}/>'
               f"<child link={quoteattr(EE_LINK)}/>{_origin(m.site_pos[scene.ee_site], m.site_quat[scene.ee_site])}</joint>")
    out.append("</robot>")
    return "\n".join(out) + "\n"


def arm_srdf(scene: ArmScene, name: str = "mjxreward_arm") -> str:
    """An SRDF that disables every link pair of :func:`arm_urdf`'s robot (no self-collision,
    as in the env).

    >>> from mjxreward.envs import load_scene
    >>> arm_srdf(load_scene("A")).count("<disable_collisions ")  # 8 links: 28 pairs
    28
    """
    m = scene.model
    links = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in arm_chain(scene)] + [EE_LINK]
    pairs = "\n".join(f'  <disable_collisions link1={quoteattr(a)} link2={quoteattr(b)} reason="Never"/>'
                      for a, b in itertools.combinations(links, 2))
    return f"<robot name={quoteattr(name)}>\n{pairs}\n</robot>\n"
