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


@needs_ompl
@pytest.mark.parametrize("name", ["region-anytime", "region-bitstar"])
def test_the_optimising_configs_solve_on_the_region_and_bitstar_refines_to_its_limit(name):
    """The two optimising baselines on the region (issue: RRT* is not one): each returns a
    certified path that ends in the ball; BIT*, once it has a path, keeps refining it for
    the rest of the time limit instead of stopping at the first (unless the path is the
    straight segment to its goal, which no path beats: BIT* then stops)."""
    s = load_scene("B")
    lay = s.default_layout
    r = ompl_adapter.plan(s, lay, time_limit=0.5, config=name)
    assert r.success, r.reason
    exact = ArmKinematics(s, lay)
    assert certify_path(exact, r.joint_path) == ""
    assert np.linalg.norm(exact.ee(r.joint_path[-1]) - lay.target) < 0.05
    if name == "region-bitstar":  # refined to the limit, unless its path is provably optimal
        q = np.asarray(r.joint_path)
        length = np.linalg.norm(np.diff(q, axis=0), axis=1).sum()
        straight = np.linalg.norm(q[-1] - q[0])
        assert r.seconds >= 0.5 or length == pytest.approx(straight, rel=1e-6), (r.seconds, length)


def test_an_unknown_goal_kind_is_refused():
    s = load_scene("A")
    cfg = ompl_adapter.PlannerConfig("x", goal="ball")
    with pytest.raises(ValueError, match=r"unknown goal 'ball'; choose 'states' or 'region'"):
        ompl_adapter.plan(s, s.default_layout, config=cfg)


# ------------------------------------------------------------------ trivial baselines


def _free(scene):
    """Scene A's default target with its obstacle moved far out of reach."""
    from mjxreward.envs.scene import Layout

    return Layout(np.asarray(scene.default_layout.target), np.array([[0.0, -3.0, 0.5]], np.float32))


def test_the_joint_line_is_one_certified_straight_segment_to_a_goal():
    from mjxreward.planners.baselines import joint_line

    s = load_scene("A")
    lay = _free(s)
    r = joint_line(s, lay)
    assert r.success and r.reason == ""
    kin = ArmKinematics(s, lay)
    q = r.joint_path
    np.testing.assert_allclose(q[0], s.home_qpos[:6], atol=1e-12)
    # Straight: every state on the chord from the first to the last.
    t = np.linalg.norm(q - q[0], axis=-1) / np.linalg.norm(q[-1] - q[0])
    np.testing.assert_allclose(q, q[0] + t[:, None] * (q[-1] - q[0]), atol=1e-9)
    assert certify_path(kin, q) == "" and np.linalg.norm(kin.ee(q[-1]) - lay.target) < 0.05
    # Blocked where that line's hand passes mid-way: the answer, if any, avoids it.
    mid = kin.ee(q[len(q) // 2])
    from mjxreward.envs.scene import Layout

    blocked = Layout(np.asarray(lay.target), mid[None].astype(np.float32))
    r2 = joint_line(s, blocked)
    if r2.success:
        assert certify_path(ArmKinematics(s, blocked), r2.joint_path) == ""
    else:
        assert r2.reason in ("no straight joint-space line to a goal is free",
                             "no collision-free inverse-kinematics solution")


def test_the_cartesian_line_moves_the_hand_straight_to_the_ball():
    from mjxreward.planners.baselines import cartesian_line

    s = load_scene("A")
    lay = _free(s)
    r = cartesian_line(s, lay, step=0.01)
    assert r.success, r.reason
    kin = ArmKinematics(s, lay)
    a, b = kin.ee(s.home_qpos[:6]), np.asarray(lay.target, np.float64)
    ee = np.stack([kin.ee(q) for q in r.joint_path])
    # The hand stays near the segment a -> b (IK points within 1 mm of it, joint-space
    # interpolation between points 1 cm apart bulges little) and stops in the ball.
    u = (b - a) / np.linalg.norm(b - a)
    off = ee - a - ((ee - a) @ u)[:, None] * u
    assert np.max(np.linalg.norm(off, axis=-1)) < 0.005
    assert np.linalg.norm(ee[-1] - b) < 0.05
    assert np.linalg.norm(b - a) - 0.05 <= r.path_length <= np.linalg.norm(b - a)


def test_canonical_goals_keep_the_pose_and_spin_no_joint_for_nothing():
    """Canonical goals (docs/protocol.md, "Canonical goals"): the same draws as the plain
    region, each in the ball with its clearance, the free last joint at the start's angle,
    no joint more than half a turn from the start where a whole turn brings it nearer within
    the limits; on scene A's default layout they are nearer the start than the plain ones."""
    from mjxreward.planners.goals import canonical_goal, free_joints

    s = load_scene("A")
    kin = ArmKinematics(s, s.default_layout)
    start = np.asarray(s.home_qpos[:6], np.float64)
    assert free_joints(kin, start) == (5,)  # the flange's roll moves the site 0 mm
    plain = GoalRegion(kin, start, 0.05, np.random.default_rng(0)).draw(64)
    canon = GoalRegion(kin, start, 0.05, np.random.default_rng(0), canonical=True).draw(64)
    assert len(canon) >= 8
    for q in canon:
        assert np.linalg.norm(kin.ee(q) - kin.target) < 0.05 and kin.clearance(q) >= MIN_CLEARANCE
        assert q[5] == start[5]
        for j in range(6):
            for turn in (-2 * np.pi, 2 * np.pi):
                if kin.lower[j] <= q[j] + turn <= kin.upper[j]:
                    assert abs(q[j] - start[j]) <= abs(q[j] + turn - start[j]) + 1e-9
    near = lambda gs: np.median([np.linalg.norm(q - start) for q in gs])  # noqa: E731
    assert near(canon) < near(plain)
    # By hand: a base a turn away and a random roll come back to the start's angles.
    q = start + np.array([2 * np.pi + 0.2, 0.1, 0.0, 0.0, 0.0, 2.5])
    got = canonical_goal(q, start, kin.lower, kin.upper, free=(5,))
    assert np.allclose(got - start, [0.2, 0.1, 0, 0, 0, 0])
    assert np.allclose(kin.ee(got), kin.ee(q), atol=1e-9)  # the same hand position


@needs_ompl
def test_canonical_goals_reach_every_planner_and_the_bench_refuses_them_without_a_region(capsys):
    from mjxreward.bench import planner
    from mjxreward.planners import baselines

    s = load_scene("A")
    cfg = ompl_adapter.CONFIGS["region"]
    import dataclasses

    r = ompl_adapter.plan(s, s.default_layout, 1.0, seed=0,
                          config=dataclasses.replace(cfg, canonical_goals=True))
    assert r.success and r.joint_path[-1][5] == pytest.approx(float(s.home_qpos[5]))
    line = baselines.joint_line(s, s.default_layout, canonical_goals=True)
    assert line.success and line.joint_path[-1][5] == pytest.approx(float(s.home_qpos[5]))
    with pytest.raises(SystemExit) as e:
        planner.main(["--canonical-goals", "--config", "tuned", "--layouts", "1"])
    assert e.value.code == 2
    assert "--canonical-goals needs goal-region configurations, got --config tuned" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        planner.main(["--canonical-goals", "--also", "rrtstar", "--layouts", "1", "--config", "region"])
    assert e.value.code == 2
    assert "got --also rrtstar" in capsys.readouterr().err
