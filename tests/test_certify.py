"""The certified path check (mjxreward/planners/certify.py): its reach bound holds, it
refuses a contact that a 50-states-per-radian check misses, it matches the exact rule on
free and colliding segments, and it checks the joint limits."""

import numpy as np
import pytest

from mjxreward.envs import load_scene
from mjxreward.envs.workspace import WorkspaceLayout
from mjxreward.planners import hybrid as H
from mjxreward.planners.certify import certify_path, certify_segment
from mjxreward.planners.kinematics import ArmKinematics


@pytest.fixture(scope="module")
def scene():
    return load_scene("A")


def _capsule_ends(kin, q):
    kin.ee(q)  # sets the configuration
    return np.concatenate(kin.capsule_axes())


def test_no_capsule_point_moves_faster_than_the_reach_bound(scene):
    """Random configurations and joint steps: every capsule axis end moves at most
    reach . |dq| (the bound is for any capsule point; axis ends are where it is tightest
    but for the radius)."""
    kin = ArmKinematics(scene, scene.default_layout)
    reach = kin.joint_reach()
    assert reach.shape == (6,) and np.all(reach > 0) and np.all(np.diff(reach[:3]) <= 1e-9)
    rng = np.random.default_rng(0)
    tight = 0.0
    for _ in range(300):
        q = rng.uniform(kin.lower, kin.upper)
        dq = rng.normal(size=6) * rng.uniform(1e-4, 0.05)
        moved = np.linalg.norm(_capsule_ends(kin, q + dq) - _capsule_ends(kin, q), axis=-1).max()
        bound = reach @ np.abs(dq)
        assert moved <= bound * (1 + 1e-9), (moved, bound)
        tight = max(tight, moved / bound)
    assert tight > 0.3  # a bound, not a vacuous one


def test_a_contact_between_two_dense_states_is_refused(scene):
    """A base rotation of 0.2 rad (10 states at 50 per radian) and a 5 mm obstacle placed,
    by bisection, so that the arm penetrates it by 0.1 mm half-way between two of those
    states and clears it at each of them: the dense check passes the segment, the certified
    check refuses it, and the refused state is really in collision."""
    q0 = scene.home_qpos[:6].astype(np.float64)
    qb = q0 + np.array([0.2, 0, 0, 0, 0, 0])
    dense = H.dense_path(np.stack([q0, qb]))
    assert len(dense) == 11
    mid = (dense[4] + dense[5]) / 2
    probe = ArmKinematics(scene, scene.default_layout)
    tip = _capsule_ends(probe, mid)
    tip = tip[np.argmax(np.linalg.norm(tip[:, :2], axis=-1))]  # the end farthest from the base axis
    out = np.array([tip[0], tip[1], 0.0]) / np.linalg.norm(tip[:2])  # radially outward

    def kin_at(offset):  # a 5 mm sphere: a small obstacle is the one sampling misses most
        lay = WorkspaceLayout(scene.default_layout.target, (tip + offset * out)[None],
                              np.array([0.005]), np.array([True]), True)
        return ArmKinematics(scene, lay)

    lo, hi = 0.0, 0.3  # clearance at mid grows with the offset: find it at -0.1 mm
    for _ in range(60):
        x = (lo + hi) / 2
        lo, hi = (x, hi) if kin_at(x).clearance(mid) < -1e-4 else (lo, x)
    kin = kin_at(hi)
    assert kin.clearance(mid) < 0 and kin.in_collision(mid)
    assert not any(kin.in_collision(q) for q in dense), [kin.clearance(q) for q in dense]
    free, states = certify_segment(kin, q0, qb)
    assert not free and states > 2
    assert "certified" in certify_path(kin, np.stack([q0, qb]))
    assert "collides" in H.verify(kin, np.stack([q0, qb]), kin.ee(qb))


def test_free_segments_are_certified_and_colliding_ones_refused(scene):
    """On random short segments of the default layout: a segment the check certifies has
    no colliding state on a fine grid (1,000 per radian); one with a colliding end is
    refused."""
    kin = ArmKinematics(scene, scene.default_layout)
    rng = np.random.default_rng(1)
    certified = refused = 0
    for _ in range(40):
        qa = rng.uniform(kin.lower, kin.upper)
        qb = np.clip(qa + rng.normal(size=6) * 0.3, kin.lower, kin.upper)
        free, _ = certify_segment(kin, qa, qb)
        grid = H.dense_path(np.stack([qa, qb]), density=1000)
        hits = [kin.in_collision(q) for q in grid]
        if free:
            certified += 1
            assert not any(hits)
        else:
            refused += 1
        if hits[0] or hits[-1]:
            assert not free
    assert certified and refused  # both kinds were drawn


def test_joint_limits_are_checked(scene):
    kin = ArmKinematics(scene, scene.default_layout)
    q = scene.home_qpos[:6].astype(np.float64)
    over = q.copy()
    over[1] = kin.upper[1] + 0.01
    assert certify_path(kin, np.stack([q, over])) == "the path leaves the joint limits"
    assert H.verify(kin, np.stack([q, over]), kin.ee(q)) == "the proposal leaves the joint limits"
    assert certify_path(kin, q[None]) == ""


def test_the_numpy_checker_gives_the_same_clearance(scene):
    """The MuJoCo and NumPy checkers' clearances agree (both are the env's exact rule)."""
    rng = np.random.default_rng(2)
    a = ArmKinematics(scene, scene.default_layout, checker="mujoco")
    b = ArmKinematics(scene, scene.default_layout, checker="numpy")
    for _ in range(50):
        q = rng.uniform(a.lower, a.upper)
        assert a.clearance(q) == pytest.approx(b.clearance(q), abs=1e-6)
        assert (a.clearance(q) < 0) == a.in_collision(q)
