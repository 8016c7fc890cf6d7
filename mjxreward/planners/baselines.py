"""Trivial planners: how many queries need no search at all.

- :func:`joint_line`: the straight joint-space segment from the start to a goal of the
  env's success region (:class:`~mjxreward.planners.goals.GoalRegion`), the goals tried
  nearest first (joint-space distance); the first segment the certified check passes is
  the answer.
- :func:`cartesian_line`: the hand moved along the straight line from its start position
  to the target, by inverse kinematics at points ``step`` apart (each solve starting from
  the previous solution), up to the first point inside the goal ball; the resulting joint
  path must pass the certified check.

Both return :class:`~mjxreward.planners.ompl_adapter.PlanResult`, their ``seconds`` the
whole query (goal draws or IK, and the certified check), and use only NumPy and MuJoCo.
"""

from __future__ import annotations

import time

import numpy as np

from mjxreward.envs.scene import ArmScene, Layout
from mjxreward.planners.certify import certify_path, certify_segment
from mjxreward.planners.goals import GoalRegion
from mjxreward.planners.hybrid import dense_path as _dense
from mjxreward.planners.kinematics import ArmKinematics
from mjxreward.planners.ompl_adapter import PlanResult


def joint_line(scene: ArmScene, layout: Layout, goal_tolerance: float = 0.05, draws: int = 32,
               seed: int = 0, canonical_goals: bool = False) -> PlanResult:
    """The straight joint-space line to the nearest goal it can reach straight.

    Args:
      scene: the loaded scene.
      layout: the query's target and obstacles.
      goal_tolerance: the success radius, m.
      draws: inverse-kinematics draws of the goal region.
      seed: seeds the draws.
      canonical_goals: goals in canonical form (:func:`~mjxreward.planners.goals.canonical_goal`).

    >>> from mjxreward.envs import load_scene
    >>> s = load_scene("A")
    >>> r = joint_line(s, s.default_layout)
    >>> r.success, bool(np.linalg.norm(ArmKinematics(s, s.default_layout).ee(r.joint_path[-1])
    ...                                 - s.default_layout.target) < 0.05)
    (True, True)
    """
    t0 = time.perf_counter()
    kin = ArmKinematics(scene, layout, margin=0.0)
    start = np.asarray(scene.home_qpos[:6], np.float64)
    goals = GoalRegion(kin, start, goal_tolerance, np.random.default_rng(seed),
                       canonical=canonical_goals).draw(draws)
    if not goals:
        return PlanResult(False, float("nan"), time.perf_counter() - t0, None,
                          "no collision-free inverse-kinematics solution")
    reach = kin.joint_reach()
    for g in sorted(goals, key=lambda q: float(np.linalg.norm(q - start))):
        if certify_segment(kin, start, g, reach)[0]:
            path = _dense(np.stack([start, g]))
            return PlanResult(True, kin.ee_path_length(path), time.perf_counter() - t0, path)
    return PlanResult(False, float("nan"), time.perf_counter() - t0, None,
                      "no straight joint-space line to a goal is free")


def cartesian_line(scene: ArmScene, layout: Layout, goal_tolerance: float = 0.05,
                   step: float = 0.01) -> PlanResult:
    """The hand's straight line to the target, followed by inverse kinematics.

    Args:
      scene: the loaded scene.
      layout: the query's target and obstacles.
      goal_tolerance: the success radius, m.
      step: distance between the line's IK points, m.

    >>> from mjxreward.envs import load_scene
    >>> s = load_scene("A")
    >>> cartesian_line(s, s.default_layout).reason  # the straight line runs into the obstacle
    'the path collides, or comes within 0.1 mm of a contact (certified check)'
    """
    t0 = time.perf_counter()
    kin = ArmKinematics(scene, layout, margin=0.0)
    q = np.asarray(scene.home_qpos[:6], np.float64)
    a, b = kin.ee(q), np.asarray(layout.target, np.float64)
    n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
    path = [q]
    for k in range(1, n + 1):
        p = a + (b - a) * k / n
        q = kin.solve_ik(p, q, tolerance=1e-3)
        if q is None:
            return PlanResult(False, float("nan"), time.perf_counter() - t0, None,
                              "inverse kinematics fails along the line")
        path.append(q)
        if np.linalg.norm(p - b) < goal_tolerance - 1e-3:
            break
    path = np.stack(path)
    why = certify_path(kin, path)
    if why:
        return PlanResult(False, float("nan"), time.perf_counter() - t0, None, why)
    dense = _dense(path)
    return PlanResult(True, kin.ee_path_length(dense), time.perf_counter() - t0, dense)


__all__ = ["cartesian_line", "joint_line"]
