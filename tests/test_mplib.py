"""The compiled anchor: the arm as URDF, and mplib's RRT-Connect on the env's goal region."""

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from mjxreward.envs import load_scene
from mjxreward.planners import mplib_adapter
from mjxreward.planners.certify import certify_path
from mjxreward.planners.kinematics import ArmKinematics
from mjxreward.planners.urdf import arm_srdf, arm_urdf

needs_mplib = pytest.mark.skipif(
    not mplib_adapter.available(),
    reason="mplib 0.2.1 needs numpy<2 and runs in its own environment: `make venv-mplib` "
           "(make test builds it when the registry has it)")


def _rot(rpy):
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx  # URDF's fixed-axis roll, pitch, yaw


def _transform(origin) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = _rot([float(v) for v in origin.get("rpy").split()])
    t[:3, 3] = [float(v) for v in origin.get("xyz").split()]
    return t


def _about(axis, angle) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    t = np.eye(4)
    t[:3, :3] = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
    return t


def _urdf_forward(root, q):
    """Every link's world pose by the URDF's own rules, in NumPy: not MuJoCo's kinematics."""
    pose, i = {"base": np.eye(4)}, 0
    for j in root.findall("joint"):
        t = pose[j.find("parent").get("link")] @ _transform(j.find("origin"))
        if j.get("type") == "revolute":
            t = t @ _about([float(v) for v in j.find("axis").get("xyz").split()], q[i])
            i += 1
        pose[j.find("child").get("link")] = t
    return pose


@pytest.mark.parametrize("scene_name", ["A", "B"])
def test_the_urdf_is_the_mjcf_arm(scene_name):
    """At random joint angles the URDF's chain, worked out apart, puts the hand where MuJoCo
    does, and each capsule's cylinder and end spheres where MuJoCo's capsule is; the joint
    limits are the model's, and the SRDF disables every link pair."""
    s = load_scene(scene_name)
    root = ET.fromstring(arm_urdf(s))
    m = s.model
    d = mujoco.MjData(m)
    kin = ArmKinematics(s, s.default_layout)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(kin.lower, kin.upper)
        pose = _urdf_forward(root, q)
        np.testing.assert_allclose(pose["ee"][:3, 3], kin.ee(q), atol=1e-9)
        d.qpos[:6] = q
        mujoco.mj_kinematics(m, d)
        for link in root.findall("link"):
            spheres = [c for c in link.findall("collision") if c.find("geometry/sphere") is not None]
            for c in spheres:
                centre = (pose[link.get("name")] @ np.append(_transform(c.find("origin"))[:3, 3], 1))[:3]
                # the centre is an end of one of MuJoCo's capsule axes on this body
                body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, link.get("name"))
                ends = [d.geom_xpos[g] + sgn * m.geom_size[g, 1] * d.geom_xmat[g].reshape(3, 3)[:, 2]
                        for g in s.arm_geoms if m.geom_bodyid[g] == body for sgn in (-1, 1)]
                assert min(np.linalg.norm(centre - e) for e in ends) < 1e-9
    limits = [(float(j.find("limit").get("lower")), float(j.find("limit").get("upper")))
              for j in root.findall("joint") if j.get("type") == "revolute"]
    np.testing.assert_allclose(limits, np.stack([kin.lower, kin.upper], 1), atol=1e-6)
    assert len(root.findall("link/collision/geometry/cylinder")) == len(s.arm_geoms)
    assert arm_srdf(s).count("<disable_collisions ") == 8 * 7 // 2


def test_without_mplib_the_planner_says_how_to_get_it(monkeypatch):
    monkeypatch.setenv(mplib_adapter.PYTHON_VAR, "/no/such/python")
    assert not mplib_adapter.available()
    with pytest.raises(RuntimeError, match="make venv-mplib"):
        mplib_adapter.MplibPlanner(load_scene("A"))


@needs_mplib
def test_mplib_plans_certified_paths_on_the_region_and_where_the_old_goals_fail():
    """Scene B's default layout, and scene A's target under a 1 cm obstacle (where OMPL's
    old 8-state goal finds no IK solution, tests/test_goals.py): mplib given the region's
    goals returns a path that passes the certified check at margin 0 and ends in the ball."""
    from test_goals import _on_target

    for name, lay in (("B", None), ("A", "on target")):
        s = load_scene(name)
        layout = s.default_layout if lay is None else _on_target(s, 0.01)
        with mplib_adapter.MplibPlanner(s) as planner:
            r = planner.plan(layout, time_limit=2.0)
        assert r.success, (name, r.reason)
        exact = ArmKinematics(s, layout)
        assert certify_path(exact, r.joint_path) == ""
        assert np.linalg.norm(exact.ee(r.joint_path[-1]) - exact.target) < 0.05
        assert 0 < r.seconds and np.isfinite(r.path_length)


@needs_mplib
def test_bench_planner_runs_mplib_on_the_same_queries_into_the_records(tmp_path, capsys):
    from mjxreward.bench import planner
    from mjxreward.bench.records import read_log

    log = tmp_path / "planner.log"
    planner.main(["--scene", "A", "--layouts", "3", "--time-limit", "1", "--config", "region",
                  "--mplib", "--records", str(log)])
    out = capsys.readouterr().out
    assert "compiled anchor mplib-rrtconnect: success" in out
    recs = read_log(log)
    mine = [r for r in recs if r.planner == "mplib-rrtconnect"]
    assert sorted(r.layout for r in mine) == [0, 1, 2]
    assert {r.layout for r in recs if r.planner == "ompl-region"} == {0, 1, 2}
    assert all(r.time > 0 for r in mine) and all(r.solved for r in mine)
