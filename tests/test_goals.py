"""The planners' goal region: goals drawn from the env's whole success region."""

import itertools
import types

import numpy as np
import pytest

from mjxreward.envs import load_scene
from mjxreward.planners import ompl_adapter
from mjxreward.planners.certify import MIN_CLEARANCE, certify_path
from mjxreward.planners.goals import MIN_SEPARATION, GoalRegion
from mjxreward.planners.kinematics import ArmKinematics

needs_ompl = pytest.mark.skipif(not ompl_adapter.available(),
                                reason='OMPL is an optional extra: pip install -e ".[planners]"')


def _on_target(scene, radius):
    """Scene A's default target with a small obstacle centred on it: the ball's centre is
    blocked, only its rim (farther than radius + the tool's capsule radius) is free."""
    t = np.asarray(scene.default_layout.target)
    return types.SimpleNamespace(target=t, obstacles=t[None].copy(),
                                 radii=np.array([radius], np.float32), active=np.array([True]))


def test_goals_are_in_the_success_region_distinct_and_from_several_branches():
    s = load_scene("A")
    kin = ArmKinematics(s, s.default_layout)
    region = GoalRegion(kin, s.home_qpos[:6], 0.05, np.random.default_rng(0))
    goals = region.draw(64)
    assert len(goals) >= 8 and region.goals == goals and region.attempts == 64
    check = ArmKinematics(s, s.default_layout)  # another instance: no state shared
    dist = [float(np.linalg.norm(check.ee(q) - check.target)) for q in goals]
    assert max(dist) < 0.05
    assert all(check.clearance(q) >= MIN_CLEARANCE for q in goals)
    assert all(np.all(q >= check.lower) and np.all(q <= check.upper) for q in goals)
    sep = [float(np.linalg.norm(a - b)) for a, b in itertools.combinations(goals, 2)]
    assert min(sep) >= MIN_SEPARATION
    # The whole ball, not its centre: the old goals aimed at the target within 2.5 cm.
    assert max(dist) > 0.03
    # Several branches: goals far apart in joint space (more than a turn of one joint).
    assert max(sep) > np.pi
    # More draws keep adding distinct goals.
    more = region.draw(32)
    assert more and len(region.goals) == len(goals) + len(more)


def test_contains_is_the_env_s_success_rule():
    s = load_scene("A")
    kin = ArmKinematics(s, s.default_layout)
    region = GoalRegion(kin, s.home_qpos[:6], 0.05, np.random.default_rng(1))
    assert not region.contains(s.home_qpos[:6])  # 0.36 m from the target
    q = region.draw(16, most=1)[0]
    assert region.contains(q)
    out = q.copy()
    out[2] = kin.upper[2] + 0.01
    assert not region.contains(out)  # outside the joint limits


def test_bad_arguments_are_one_line_errors():
    s = load_scene("A")
    with pytest.raises(ValueError, match=r"tolerance must be > 0 m, got 0"):
        GoalRegion(ArmKinematics(s, s.default_layout), s.home_qpos[:6], 0, np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"margin 0\); got kinematics at margin 0.005"):
        GoalRegion(ArmKinematics(s, s.default_layout, margin=0.005), s.home_qpos[:6], 0.05,
                   np.random.default_rng(0))


@needs_ompl
def test_an_obstacle_on_the_target_is_solved_only_with_the_region():
    """The old goals (IK aimed at the target, 2.5 cm, at the planning margin) are all
    blocked by a 1 cm obstacle on the target; the region's rim is free, and the planner
    given it returns a certified path that ends in the ball."""
    s = load_scene("A")
    lay = _on_target(s, 0.01)
    tuned = ompl_adapter.CONFIGS["tuned"]
    old = ompl_adapter._goals(ArmKinematics(s, lay, margin=tuned.margin), lay.target, s.home_qpos[:6],
                              0.05, np.random.default_rng(0), tuned.ik_tries, tuned.ik_near_start,
                              tuned.near_start_spread, tuned.goals, tuned.nearest_goal_first)
    assert old == []
    r = ompl_adapter.plan(s, lay, time_limit=2.0, config="tuned")
    assert not r.success and r.reason == "no collision-free inverse-kinematics solution"
    r = ompl_adapter.plan(s, lay, time_limit=2.0, config="region")
    assert r.success, r.reason
    exact = ArmKinematics(s, lay)
    assert certify_path(exact, r.joint_path) == ""
    assert np.linalg.norm(exact.ee(r.joint_path[-1]) - lay.target) < 0.05
    assert r.seconds > 0


def test_an_unknown_goal_kind_is_refused():
    s = load_scene("A")
    cfg = ompl_adapter.PlannerConfig("x", goal="ball")
    with pytest.raises(ValueError, match=r"unknown goal 'ball'; choose 'states' or 'region'"):
        ompl_adapter.plan(s, s.default_layout, config=cfg)
