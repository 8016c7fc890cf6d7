"""A sound collision check of joint-space paths: clearance-certified straight segments.

A check that samples a segment at a fixed density (OMPL's 50 states per radian here) can
miss a contact between two samples: a 0.02 rad step moves a point 0.6 m out on the arm by
1.2 cm, and a capsule passing a sphere can penetrate it by up to about s^2 / (8 (r_a + r_o))
between samples s apart (about 1 mm for s = 2 cm). This check cannot miss one.

The bound. Every point of the arm's capsules moves, for a joint velocity q', at a speed of
at most sum_j R_j |q'_j|, where R_j bounds the distance of any capsule point that joint j
moves from joint j's anchor (the triangle inequality down the chain of anchors, each link's
distances being rigid, so R_j holds in every configuration; :meth:`ArmKinematics.joint_reach`).
Along a straight segment q(t) = q_a + t (q_b - q_a), t in [0, 1], no point moves farther than
t sum_j R_j |q_b,j - q_a,j|. So if the arm at q(t) keeps a clearance c > 0 (from every
obstacle and the floor, at the checker's margin), every state up to q(t + c / rate) is
collision-free, and the walk goes on from there. A state whose clearance is below
``min_clearance`` stops it: the segment is refused as not certified (conservative: it may
be free). Joint limits: a straight segment between two states inside the limits' box stays
inside it, so each state of the path is checked against them.

Where the arm is far from obstacles the steps are long (5 cm of clearance at 1 m/rad of
reach: 0.05 rad), so the check costs fewer states than 50 per radian there and more only
near contact, where a fixed density is the one that can miss.
"""

from __future__ import annotations

import numpy as np

from mjxreward.planners.kinematics import ArmKinematics

#: The clearance, m, below which a state stops a certified walk (the segment is refused).
MIN_CLEARANCE = 1e-4

#: The most states one segment's walk may check before it is refused as not certified.
MAX_STATES = 100_000


def certify_segment(kin: ArmKinematics, qa, qb, reach: np.ndarray | None = None,
                    min_clearance: float = MIN_CLEARANCE) -> tuple[bool, int]:
    """Whether every state of the straight joint-space segment ``qa`` -> ``qb`` is free at
    ``kin``'s margin, certified by clearance (see the module doc).

    Args:
      kin: the scene's kinematics for one layout (its ``margin`` is the clearance kept).
      qa, qb: (6,) joint angles, rad.
      reach: (6,) :meth:`ArmKinematics.joint_reach` (computed when ``None``), m per rad.
      min_clearance: a state closer than this, m, refuses the segment.

    Returns:
      ``(free, states)``: the verdict and how many states the walk checked.

    >>> from mjxreward.envs import load_scene
    >>> s = load_scene("A")
    >>> kin = ArmKinematics(s, s.default_layout)
    >>> q = s.home_qpos.astype(np.float64)
    >>> certify_segment(kin, q, q + np.array([0.1, 0, 0, 0, 0, 0]))[0]
    True
    """
    qa, qb = np.asarray(qa, np.float64), np.asarray(qb, np.float64)
    reach = kin.joint_reach() if reach is None else reach
    rate = float(reach @ np.abs(qb - qa))  # m of motion per unit t, at most
    t, states = 0.0, 0
    while states < MAX_STATES:
        c = kin.clearance(qa + min(t, 1.0) * (qb - qa))
        states += 1
        if not c >= min_clearance:
            return False, states
        if t >= 1.0 or rate == 0.0:
            return True, states
        t = min(1.0, t + c / rate)
    return False, states


def certify_path(kin: ArmKinematics, joint_path: np.ndarray,
                 min_clearance: float = MIN_CLEARANCE) -> str:
    """Why ``joint_path`` (N, 6) is not certified free ("" when it is): a state outside the
    joint limits, or a segment that :func:`certify_segment` refuses.

    >>> from mjxreward.envs import load_scene
    >>> s = load_scene("A")
    >>> q = s.home_qpos.astype(np.float64)
    >>> certify_path(ArmKinematics(s, s.default_layout), np.stack([q, q + 0.05]))
    ''
    """
    q = np.asarray(joint_path, np.float64)
    if np.any(q < kin.lower) or np.any(q > kin.upper):
        return "the path leaves the joint limits"
    reach = kin.joint_reach()
    if len(q) == 1:
        return "" if kin.clearance(q[0]) >= min_clearance else "the path's state is in collision"
    for a, b in zip(q[:-1], q[1:]):
        if not certify_segment(kin, a, b, reach, min_clearance)[0]:
            return "the path collides, or comes within 0.1 mm of a contact (certified check)"
    return ""


__all__ = ["MAX_STATES", "MIN_CLEARANCE", "certify_path", "certify_segment"]
