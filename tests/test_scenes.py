"""Scenes: the MJCF files load, the arm matches the UR5e, layouts are valid and checked."""

import jax
import mujoco
import numpy as np
import pytest

from mjxreward.envs import scene as S
from mjxreward.rewards import RewardParams


@pytest.fixture(scope="module", params=["A", "B"])
def arm_scene(request):
    return S.load_scene(request.param)


def _names(m, objtype, n):
    return [mujoco.mj_id2name(m, objtype, i) for i in range(n)]


def test_both_scenes_load_and_validate(arm_scene):
    m = arm_scene.model
    assert (m.nq, m.nv, m.nu) == (6, 6, 6)
    assert arm_scene.num_obstacles == {"A": 1, "B": 2}[arm_scene.name]
    assert m.nmocap == 1 + arm_scene.num_obstacles
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.nmesh == 0  # capsules/cylinders only


def test_arm_has_ur5e_kinematics_masses_and_limits(arm_scene):
    m = arm_scene.model
    body = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
    assert m.body_pos[body("shoulder_link"), 2] == pytest.approx(0.1625)
    assert m.body_pos[body("forearm_link"), 0] == pytest.approx(0.425)
    assert m.body_pos[body("wrist_1_link"), 0] == pytest.approx(0.3922)
    lateral = sum(m.body_pos[body(n), 1] for n in ("upper_arm_link", "forearm_link", "wrist_2_link"))
    assert lateral == pytest.approx(0.1333)
    assert -m.body_pos[body("wrist_3_link"), 2] == pytest.approx(0.0997)
    assert np.linalg.norm(m.site_pos[arm_scene.ee_site]) == pytest.approx(0.0996)
    masses = [m.body_mass[body(n)] for n in ("shoulder_link", "upper_arm_link", "forearm_link",
                                              "wrist_1_link", "wrist_2_link", "wrist_3_link")]
    np.testing.assert_allclose(masses, [3.761, 8.058, 2.846, 1.37, 1.3, 0.365])
    np.testing.assert_allclose(arm_scene.ctrl_limit, [150, 150, 150, 28, 28, 28])
    np.testing.assert_allclose(m.jnt_actfrcrange[:, 1], [150, 150, 150, 28, 28, 28])
    np.testing.assert_allclose(m.jnt_range[:, 1], [2 * np.pi] * 2 + [np.pi] + [2 * np.pi] * 3, rtol=1e-4)
    assert np.all(m.jnt_limited) and np.all(m.dof_damping > 0)
    assert np.all(m.body_gravcomp[m.jnt_bodyid] == 1) and np.all(m.jnt_actgravcomp)


def test_collision_filter_only_arm_against_floor_and_obstacles(arm_scene):
    m = arm_scene.model
    arm = set(arm_scene.arm_geoms.tolist())
    others = set(arm_scene.obstacle_geoms.tolist()) | {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")}
    for g1 in range(m.ngeom):
        for g2 in range(g1 + 1, m.ngeom):
            collide = (m.geom_contype[g1] & m.geom_conaffinity[g2]) or (m.geom_contype[g2] & m.geom_conaffinity[g1])
            expected = (g1 in arm and g2 in others) or (g2 in arm and g1 in others)
            assert bool(collide) == expected, (g1, g2)
    assert len(arm) == 5 and np.all(m.geom_condim[list(arm)] == 1)


def test_gravity_compensation_holds_the_arm_native(arm_scene):
    m = arm_scene.model
    d = mujoco.MjData(m)
    d.qpos[:] = arm_scene.home_qpos
    for _ in range(200):  # 2 s
        mujoco.mj_step(m, d)
    assert np.abs(d.qpos - arm_scene.home_qpos).max() < 1e-6
    assert d.ncon == 0


def test_default_layout_is_valid_and_obstacles_in_the_way(arm_scene):
    layout = arm_scene.default_layout
    assert not any(bool(v) for v in arm_scene.layout_violations(layout).values())
    start, target = arm_scene.home_ee, layout.target
    assert 0.3 <= np.linalg.norm(target - start) <= 0.5
    path = start + np.linspace(0, 1, 401)[:, None] * (target - start)
    for centre, radius in zip(layout.obstacles, arm_scene.obstacle_radii):
        # the straight path enters every obstacle's danger zone (scene B: passes through
        # both; scene A: 0.02 m from the surface, see scenes/scene_a.xml)...
        assert np.min(np.linalg.norm(path - centre, axis=-1)) < radius + RewardParams().danger_radius
        # ...and the start and target are clear of it
        assert np.linalg.norm(start - centre) - radius > 0.08
        assert np.linalg.norm(target - centre) - radius > 0.08


def test_sampled_layouts_are_valid_and_in_range(arm_scene):
    keys = jax.random.split(jax.random.PRNGKey(0), 512)
    layouts = jax.jit(jax.vmap(arm_scene.sample_layout))(keys)
    bad = jax.vmap(arm_scene.layout_violations)(layouts)
    assert not any(bool(v.any()) for v in bad.values())
    base = arm_scene.default_layout
    dt = np.abs(np.asarray(layouts.target) - base.target)
    do = np.abs(np.asarray(layouts.obstacles) - base.obstacles)
    assert np.all(dt <= np.array(S.TARGET_HALF_RANGE) + 1e-6)
    assert np.all(do <= np.array(S.OBSTACLE_HALF_RANGE) + 1e-6)
    changed = np.any(dt > 1e-6, axis=-1)
    assert changed.mean() > 0.95  # the default-layout fallback is rare


def test_start_clearance_counts_each_capsule_over_its_whole_length():
    """The start-clearance rule measures an obstacle's gap to each link's capsule in the
    home pose: near either end of the upper arm it is on the arm, beside its middle but
    clear of the capsule it is not (its bounding sphere, the old rule, covered that spot)."""
    sc = S.load_scene("A")
    d = mujoco.MjData(sc.model)
    d.qpos[:] = sc.home_qpos
    mujoco.mj_kinematics(sc.model, d)
    a, b, rad = sc.start_segments
    np.testing.assert_allclose(np.linalg.norm(b - a, axis=1), 2 * sc.arm_half, rtol=1e-6)
    np.testing.assert_array_equal(rad, sc.arm_radius)
    k = int(np.argmax(sc.arm_half))  # the longest link
    g = sc.arm_geoms[k]
    centre = d.geom_xpos[g]
    axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
    side = -np.cross(axis, [0.0, 0.0, 1.0])  # away from the other links in this pose
    side /= np.linalg.norm(side)
    r = float(sc.obstacle_radii[0])

    def on_arm(p):
        lay = S.Layout(sc.default_layout.target, np.asarray(p, np.float32)[None])
        return bool(sc.layout_violations(lay)["obstacle_on_arm"])

    near = float(rad[k]) + r + S.START_CLEARANCE  # the clearance boundary, from the axis
    for along in (-0.95, 0.0, 0.95):  # 5 mm inside the boundary, anywhere along the link
        assert on_arm(centre + along * sc.arm_half[k] * axis + (near - 0.005) * side), along
    for along in (0.0, 0.95):  # 5 mm outside it (at -0.95 the next link is within reach)
        assert not on_arm(centre + along * sc.arm_half[k] * axis + (near + 0.005) * side), along
    # Beside the middle, 5 mm clear of the capsule, but well inside the bounding sphere's
    # clearance, which the old rule used (the link as a sphere of radius geom_rbound).
    middle = centre + (near + 0.005) * side
    assert np.linalg.norm(middle - centre) < float(sc.model.geom_rbound[g]) - 0.1
    assert not on_arm(middle)


def test_check_layout_rejects_bad_layouts():
    sc = S.load_scene("A")
    centre = sc.default_layout.obstacles[0]
    with pytest.raises(ValueError, match="inside or within"):
        sc.check_layout(target=centre + [0.01, 0, 0])
    with pytest.raises(ValueError, match="out of reach"):
        sc.check_layout(target=[1.5, 0.0, 0.3])
    with pytest.raises(ValueError, match="overlap the arm"):
        sc.check_layout(obstacles=[sc.home_ee])
    with pytest.raises(ValueError, match=r"obstacles must be 1"):
        sc.check_layout(obstacles=[[0.4, 0.3, 0.1], [0.5, 0.3, 0.1]])
    with pytest.raises(ValueError, match="target must be 3"):
        sc.check_layout(target=[0.5, 0.3])
    ok = sc.check_layout(target=[0.6, 0.35, 0.15])
    np.testing.assert_allclose(ok.target, [0.6, 0.35, 0.15])


def test_unknown_scene_and_bad_files(tmp_path):
    assert S.resolve_scene("a") is S.SCENES["A"]
    with pytest.raises(ValueError, match=r"unknown scene 'C'.*\['A', 'B'\]"):
        S.resolve_scene("C")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><geom type='sphere' size='0.1'></worldbody></mujoco>")
    with pytest.raises(ValueError, match="cannot load MJCF"):
        S.load_model(str(bad))
    with pytest.raises(ValueError, match="does not exist"):
        S.load_model(str(tmp_path / "missing.xml"))
    no_arm = tmp_path / "no_arm.xml"
    no_arm.write_text("<mujoco><worldbody><geom type='sphere' size='0.1'/></worldbody></mujoco>")
    with pytest.raises(ValueError, match="invalid scene.*joints must be.*no site named 'ee'"):
        S.load_model(str(no_arm))
