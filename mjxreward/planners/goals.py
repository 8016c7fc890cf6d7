"""The goal region a planner is given: every configuration the env counts as a success.

The env ends an episode as a success when the end effector is within ``goal_tolerance``
(5 cm) of the target and no arm capsule touches an obstacle or the floor (margin 0). A
sampling-based planner needs goal *configurations*; this module draws them from that whole
region, not from a few inverse-kinematics solutions near the ball's centre:

- each draw aims at a point drawn uniformly in the ball (``r = R u^(1/3)``), not at the
  centre, so solutions on every side of the ball are found;
- each draw starts inverse kinematics from a uniformly random configuration inside the
  joint limits (every other draw: near the start pose), so solutions come from the arm's
  different branches (elbow up and down, base turned either way);
- a solution is kept when its end effector is inside the ball and its clearance is at
  least the certified check's :data:`~mjxreward.planners.certify.MIN_CLEARANCE` (0.1 mm,
  the margin the path's final check can certify; the env's own margin is 0), and when it
  is at least ``min_separation`` rad from every goal kept before (no duplicates).

With ``canonical=True`` each solution is first brought to its canonical form
(:func:`canonical_goal`): the start's angle on the joints that do not move the end
effector, and every joint a whole number of turns nearest the start, so that no goal asks
the arm to spin around for nothing (docs/protocol.md, "Canonical goals"); the default keeps
solutions as they come, as the published planner figures did.

:class:`GoalRegion` keeps drawing for as long as it is asked, so a planner can be given
more goals while it runs (the planners' ``goal="region"`` configurations do, between
slices of their time limit).
"""

from __future__ import annotations

import numpy as np

from mjxreward.planners.certify import MIN_CLEARANCE
from mjxreward.planners.kinematics import ArmKinematics

#: Inverse kinematics aims at a point of the ball; it stops this close to it, m.
IK_TOLERANCE = 1e-3
#: Kept goals are at least this far apart in joint space (Euclidean), rad.
MIN_SEPARATION = 0.1


class GoalRegion:
    """Draws distinct collision-free goal configurations from the env's success region.

    Args:
      kin: the scene's kinematics for one layout at margin 0 (the env's rule).
      start: (6,) the start configuration, rad (half the draws start near it).
      tolerance: the success radius around ``kin.target``, m.
      rng: a NumPy generator (the draws are a function of it).
      min_separation: kept goals are at least this far apart, rad.
      near_spread: half-width of the draws' starts near ``start``, rad.
      canonical: bring each solution to :func:`canonical_goal` form before it is tested.

    >>> from mjxreward.envs import load_scene
    >>> s = load_scene("A")
    >>> region = GoalRegion(ArmKinematics(s, s.default_layout), s.home_qpos[:6], 0.05,
    ...                     np.random.default_rng(0))
    >>> goals = region.draw(16)
    >>> kin = ArmKinematics(s, s.default_layout)
    >>> all(np.linalg.norm(kin.ee(q) - kin.target) < 0.05 and kin.clearance(q) > 0 for q in goals)
    True
    """

    def __init__(self, kin: ArmKinematics, start, tolerance: float, rng: np.random.Generator,
                 min_separation: float = MIN_SEPARATION, near_spread: float = 0.3,
                 canonical: bool = False):
        if not tolerance > 0:
            raise ValueError(f"tolerance must be > 0 m, got {tolerance!r}")
        if kin.margin != 0.0:
            raise ValueError(f"the goal region is the env's (margin 0); got kinematics at "
                             f"margin {kin.margin}")
        self.kin, self.start, self.tolerance = kin, np.asarray(start, np.float64), float(tolerance)
        self.rng, self.min_separation, self.near_spread = rng, float(min_separation), float(near_spread)
        self.goals: list[np.ndarray] = []
        self.attempts = 0
        self.canonical = bool(canonical)
        self.free = free_joints(kin, self.start) if canonical else ()

    def contains(self, q) -> bool:
        """Whether configuration ``q`` (6,) is in the region: inside the joint limits, the
        end effector inside the ball, the clearance at least ``MIN_CLEARANCE``."""
        q = np.asarray(q, np.float64)
        if np.any(q < self.kin.lower) or np.any(q > self.kin.upper):
            return False
        if not np.linalg.norm(self.kin.ee(q) - self.kin.target) < self.tolerance:
            return False
        return self.kin.clearance(q) >= MIN_CLEARANCE

    def _aim(self) -> np.ndarray:
        """A point drawn uniformly in the ball, shrunk by the IK tolerance so that a solution
        within it of the point is inside the ball."""
        v = self.rng.normal(size=3)
        r = (self.tolerance - IK_TOLERANCE) * self.rng.uniform() ** (1 / 3)
        return self.kin.target + r * v / np.linalg.norm(v)

    def _from(self) -> np.ndarray:
        kin = self.kin
        if self.attempts % 2 == 1:  # every other draw near the start: goals a short move away
            return np.clip(self.start + self.rng.uniform(-self.near_spread, self.near_spread, 6),
                           kin.lower, kin.upper)
        return self.rng.uniform(kin.lower, kin.upper)

    def draw(self, attempts: int, most: int | None = None) -> list[np.ndarray]:
        """Makes ``attempts`` inverse-kinematics draws (fewer once ``most`` new goals are
        kept); returns the new goals kept, each (6,) rad, and adds them to ``goals``."""
        new = []
        for _ in range(int(attempts)):
            if most is not None and len(new) >= most:
                break
            aim, q0 = self._aim(), self._from()
            self.attempts += 1
            q = self.kin.solve_ik(aim, q0, tolerance=IK_TOLERANCE)
            if q is not None and self.canonical:
                q = canonical_goal(q, self.start, self.kin.lower, self.kin.upper, self.free)
            if q is None or not self.contains(q):
                continue
            if any(np.linalg.norm(q - g) < self.min_separation for g in self.goals):
                continue
            self.goals.append(q)
            new.append(q)
        return new


def free_joints(kin: ArmKinematics, q, step: float = 1.0, tol: float = 1e-9) -> tuple[int, ...]:
    """The joints whose rotation by ``step`` rad at ``q`` leaves the end effector's position
    where it is (within ``tol`` m): for a position-only goal, free to keep at any angle.

    >>> from mjxreward.envs import load_scene
    >>> s = load_scene("A")
    >>> free_joints(ArmKinematics(s, s.default_layout), s.home_qpos[:6])  # the flange's roll
    (5,)
    """
    q = np.asarray(q, np.float64)
    ee = kin.ee(q)
    out = []
    for j in range(len(q)):
        moved = q.copy()
        moved[j] += step
        if np.linalg.norm(kin.ee(moved) - ee) <= tol:
            out.append(j)
    return tuple(out)


def canonical_goal(q, start, lower, upper, free=()) -> np.ndarray:
    """A goal configuration in canonical form: each joint of ``free`` at the start's angle,
    then every joint moved by a whole number of turns (2π) to the angle nearest the start's
    that lies within ``[lower, upper]`` (a joint with no such angle keeps its own).

    Args:
      q: (6,) the solution, rad.
      start: (6,) the start configuration, rad.
      lower, upper: (6,) the joint limits, rad.
      free: joints that do not move the end effector (:func:`free_joints`).

    Returns:
      (6,) the canonical configuration, rad: the same end-effector position as ``q``.

    >>> tau = 2 * np.pi
    >>> lim = np.full(3, tau)
    >>> canonical_goal([0.1 + tau, -3.0, 2.5], np.zeros(3), -lim, lim, free=(2,)).round(3).tolist()
    [0.1, -3.0, 0.0]
    >>> canonical_goal([4.0, 0.0, 0.0], np.zeros(3), -lim, lim).round(3).tolist()  # 4 - 2π is nearer 0
    [-2.283, 0.0, 0.0]
    """
    q = np.array(q, np.float64)
    start = np.asarray(start, np.float64)
    lower, upper = np.asarray(lower, np.float64), np.asarray(upper, np.float64)
    for j in free:
        q[j] = start[j]
    tau = 2 * np.pi
    for j in range(len(q)):
        k = np.round((start[j] - q[j]) / tau)
        inside = [c for c in (q[j] + n * tau for n in (0, k - 1, k, k + 1)) if lower[j] <= c <= upper[j]]
        if inside:
            q[j] = min(inside, key=lambda c: abs(c - start[j]))
    return q


__all__ = ["GoalRegion", "IK_TOLERANCE", "MIN_SEPARATION", "canonical_goal", "free_joints"]
