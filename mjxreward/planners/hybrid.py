"""A hybrid planner: the learned policy proposes, the exact check verifies, OMPL falls back.

For each query the policy's episode (its joint path, from
:func:`mjxreward.evaluation.evaluate_layouts` with ``joint_paths=True``) is checked the
way an OMPL path is: each straight joint-space segment certified collision-free at margin
0 by the env's collision rule (:mod:`mjxreward.planners.certify`, with
:class:`~mjxreward.planners.kinematics.ArmKinematics`), every state inside the joint
limits, and its last state within the success radius of the target. A proposal that
passes is the answer. One that fails, or a query the policy did not solve, goes to OMPL with the full time limit
(:func:`mjxreward.planners.ompl_adapter.plan`): the very call OMPL alone makes for that
query, with the same configuration, seed and time limit. So the hybrid's success is at
least OMPL's alone, up to OMPL's own run-to-run randomness (its sampler is not seeded:
a query solved near the time limit can go either way in two runs of OMPL alone too).
"""

from __future__ import annotations

import time
from typing import NamedTuple, Sequence

import numpy as np

from mjxreward.envs.scene import ArmScene
from mjxreward.planners.certify import certify_path
from mjxreward.planners.kinematics import ArmKinematics
from mjxreward.planners.ompl_adapter import DENSITY, plan


class HybridResult(NamedTuple):
    """One query's outcome.

    Attributes:
      success: a verified collision-free path to the goal region.
      source: ``"policy"`` (its proposal passed), ``"ompl"`` (the fallback found the path)
        or ``"none"``.
      path_length: the end effector's path length, m (NaN without a path).
      seconds: this query's wall time here: verifying the proposal, plus OMPL's when it
        fell back (the policy's own rollout time is the caller's to add: batched or not).
      reason: why the proposal was refused ("" when it passed), then OMPL's failure reason.
      joint_path: (N, 6) the answer's joint path, rad (``None`` without one).
    """

    success: bool
    source: str
    path_length: float
    seconds: float
    reason: str
    joint_path: np.ndarray | None = None


def dense_path(joint_path: np.ndarray, density: float = DENSITY) -> np.ndarray:
    """``joint_path`` (N, 6) with each segment split into ``ceil(length * density)``
    straight joint-space steps (``density`` states per radian, as OMPL's paths here).

    >>> dense_path(np.array([[0.0] * 6, [1.0] + [0.0] * 5]), density=4)[:, 0].tolist()
    [0.0, 0.25, 0.5, 0.75, 1.0]
    """
    q = np.asarray(joint_path, np.float64)
    out = [q[:1]]
    for a, b in zip(q[:-1], q[1:]):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) * density)))
        out.append(a + (b - a) * (np.arange(1, k + 1) / k)[:, None])
    return np.concatenate(out)


def verify(kin: ArmKinematics, joint_path: np.ndarray, target, goal_tolerance: float = 0.05) -> str:
    """Why ``joint_path`` is not a solution ("" when it is): a state outside the joint
    limits, a segment not certified collision-free at ``kin``'s margin
    (:func:`mjxreward.planners.certify.certify_path`: sound, where a fixed sampling
    density can miss a contact between its states), or a last state outside the goal
    region."""
    why = certify_path(kin, joint_path)
    if why:
        return why.replace("the path", "the proposal")
    if np.linalg.norm(kin.ee(np.asarray(joint_path)[-1]) - np.asarray(target)) >= goal_tolerance:
        return "the proposal ends outside the goal region"
    return ""


def proposal(qpos: np.ndarray, success: float) -> np.ndarray | None:
    """The policy's joint path up to the end of its episode (the first state that stays
    the same to the end), or ``None`` when the policy did not succeed."""
    if not success > 0:
        return None
    q = np.asarray(qpos, np.float64)
    moving = np.nonzero(np.any(q[1:] != q[:-1], axis=-1))[0]
    return q[: (moving[-1] + 2 if moving.size else 1)]


def hybrid(scene: ArmScene, layouts: Sequence, policy: dict, time_limit: float = 1.0,
           goal_tolerance: float = 0.05, config: str = "tuned", seed: int = 0) -> list[HybridResult]:
    """The hybrid's answer for each layout.

    Args:
      scene: the scene the layouts belong to (the workspace model's for workspace layouts).
      layouts: the queries, one ``Layout``/``WorkspaceLayout`` each.
      policy: ``evaluate_layouts(..., joint_paths=True)`` on the same layouts (``qpos``
        (N, T + 1, 6) and ``success`` (N,)).
      time_limit: OMPL's seconds per fallback query.
      goal_tolerance: the success radius, m.
      config: OMPL's configuration for the fallback (``ompl_adapter.CONFIGS``).
      seed: OMPL's seed base: query ``i`` plans with ``seed + i``, as OMPL alone does here.

    Returns:
      One :class:`HybridResult` per layout.
    """
    out = []
    for i, lay in enumerate(layouts):
        t0 = time.perf_counter()
        path = proposal(policy["qpos"][i], policy["success"][i])
        reason = "the policy did not reach the target" if path is None else ""
        if path is not None:
            kin = ArmKinematics(scene, lay, margin=0.0)
            reason = verify(kin, path, lay.target, goal_tolerance)
            if not reason:
                out.append(HybridResult(True, "policy", kin.ee_path_length(dense_path(path)),
                                        time.perf_counter() - t0, "", path))
                continue
        r = plan(scene, lay, time_limit, goal_tolerance, seed=seed + i, config=config)
        out.append(HybridResult(r.success, "ompl" if r.success else "none", r.path_length,
                                time.perf_counter() - t0, "; ".join(x for x in (reason, r.reason) if x),
                                r.joint_path if r.success else None))
    return out


def summarize(results: Sequence[HybridResult], policy_seconds=0.0) -> dict:
    """The hybrid's figures: success, where the paths came from, the median path length
    (m) and the per-query latency's median and 95th percentile (s), each query charged
    ``policy_seconds`` for the policy's rollout on top of its own time (a number for
    all, or one per query, e.g. each query's batch-1 rollout).

    >>> rs = [HybridResult(True, "policy", 0.5, 0.01, ""), HybridResult(True, "ompl", 0.9, 0.21, "x"),
    ...       HybridResult(False, "none", float("nan"), 1.01, "x")]
    >>> f = summarize(rs, policy_seconds=0.01)
    >>> f["success"], f["from_policy"], f["from_ompl"], f["path_length_median"], round(f["seconds_median"], 2)
    (0.667, 1, 1, 0.7, 0.22)
    >>> round(summarize(rs, policy_seconds=[0.5, 0.0, 0.0])["seconds_median"], 2)  # per query
    0.51
    """
    ok = np.array([r.success for r in results])
    secs = np.array([r.seconds for r in results]) + np.asarray(policy_seconds, float)
    lengths = np.array([r.path_length for r in results])[ok]
    return {"queries": len(results), "success": round(float(ok.mean()), 3),
            "from_policy": sum(r.source == "policy" for r in results),
            "from_ompl": sum(r.source == "ompl" for r in results),
            "path_length_median": float(np.median(lengths)) if ok.any() else None,
            "seconds_median": float(np.median(secs)), "seconds_p95": float(np.percentile(secs, 95))}


__all__ = ["HybridResult", "dense_path", "hybrid", "proposal", "summarize", "verify"]
