"""The Brax env: API, batching, real physics, rewards equal to the library's, bad input."""

import re

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from scipy.optimize import least_squares

from mjxreward import rewards as R
from mjxreward.envs.arm import ENV_DEFAULTS, make

BATCH = 4


# ------------------------------------------------------------------ fixtures


@pytest.fixture(scope="module")
def env_a():
    env = make("A", "sa")
    return env, jax.jit(env.step)


@pytest.fixture(scope="module", params=["A", "B"])
def batched(request):
    env = make(request.param, "sa")
    return env, jax.jit(jax.vmap(env.reset))


def _ik(env, point):
    """Joint pose (tool down) putting the ee at ``point`` (native MuJoCo, least squares)."""
    m, sc = env.mj_model, env.scene
    d = mujoco.MjData(m)

    def pose(x):
        return np.array([x[0], x[1], x[2], -(x[1] + x[2]), 0.0, 0.0])

    def err(x):
        d.qpos[:] = pose(x)
        mujoco.mj_kinematics(m, d)
        return d.site_xpos[sc.ee_site] - point

    sol = least_squares(err, sc.home_qpos[:3])
    assert np.linalg.norm(sol.fun) < 1e-4
    return pose(sol.x).astype(np.float32)


def _drive(env, step, waypoints, steps_per_waypoint):
    """PD torques tracking straight joint-space segments through ``waypoints``."""
    kp = np.array([400, 400, 400, 40, 40, 40.0])
    state = env.reset(jax.random.PRNGKey(0))
    prev = env.scene.home_qpos
    for wp in waypoints:
        for i in range(steps_per_waypoint):
            q_des = prev + min(1.0, (i + 1) / (0.7 * steps_per_waypoint)) * (wp - prev)
            q = np.asarray(state.pipeline_state.qpos)
            state = step(state, jnp.asarray(kp * (q_des - q) / env.scene.ctrl_limit, jnp.float32))
            if float(state.done):
                return state
        prev = wp
    return state


# ------------------------------------------------------------------ API


@pytest.mark.parametrize("scene", ["A", "b"])
@pytest.mark.parametrize("reward", sorted(R.REWARDS))
def test_make_every_scene_and_reward(scene, reward):
    env = make(scene, reward)
    assert env.observation_size == 21 + 4 * env.num_obstacles
    assert env.action_size == 6 and env.backend == "mjx"
    assert env.params.sequence_length == {"A": 9, "B": 7}[scene.upper()]
    state = env.reset(jax.random.PRNGKey(0))  # eager: no compile per variant
    assert state.obs.shape == (env.observation_size,)
    expected = {"success", "collision", "distance", "obstacle_distance", "path_length", "subtask"}
    expected |= {f"reward_{t}" for t in R.reward_terms(reward)}
    assert set(state.metrics) == expected


@pytest.mark.xdist_group("env")
def test_reset_step_and_scanned_episode_batched(batched):
    """A batch through reset, then through steps scanned in one jitted program (the MJX step
    compiled once per scene: the single step and the episode are the same program)."""
    env, reset = batched
    keys = jax.random.split(jax.random.PRNGKey(0), BATCH)
    state = reset(keys)
    assert state.obs.shape == (BATCH, env.observation_size)

    def episode(state, actions):
        def body(s, a):
            s = jax.vmap(env.step)(s, a)
            return s, (s.reward, s.done, s.obs)

        return jax.lax.scan(body, state, actions)

    run = jax.jit(episode)
    wild = jax.random.uniform(jax.random.PRNGKey(1), (200, BATCH, 6), minval=-1, maxval=1)
    for actions in (wild, 0.05 * jax.random.normal(jax.random.PRNGKey(2), (200, BATCH, 6))):
        final, (rew, done, obs) = run(state, actions)
        assert rew.shape == (200, BATCH) and obs.shape == (200, BATCH, env.observation_size)
        for leaf in jax.tree.leaves((final.obs, final.metrics, rew, done, obs)):
            assert np.all(np.isfinite(np.asarray(leaf)))
        assert set(final.metrics) == set(state.metrics)
        assert jax.tree.structure(final.info) == jax.tree.structure(state.info)
    assert run._cache_size() == 1  # new values, same shapes: no recompilation


@pytest.mark.xdist_group("env")
def test_envs_of_one_scene_share_one_trace_of_the_physics(env_a, monkeypatch):
    """MJX's step is traced once per model structure in a process, not once per env or per
    program (mjxreward.envs.physics): the first program traces it twice (the key of its
    batched module, then the module itself), a second env of the scene (another reward)
    lowers its step without running MJX's Python again, and so does a program whose empty
    fields of ``Data`` carry a mesh (the runner's training and evaluation programs differ
    so). (A fresh module cache and no store, so the count does not depend on the tests
    before.)"""
    from jax.sharding import Mesh, NamedSharding, PartitionSpec
    from mujoco import mjx

    from mjxreward.envs import arm, physics

    traces = []

    def counted(model, data):
        traces.append(1)
        return mjx.step(model, data)

    monkeypatch.setenv("MJXREWARD_TRACE_STORE", "0")
    monkeypatch.setattr(physics, "_MODULES", {})
    monkeypatch.setattr(physics, "_KEYS", {})
    monkeypatch.setattr(arm, "_mjx_step", arm._plain_empties(physics.batched(counted, "step")))
    action = jnp.zeros(env_a[0].action_size)
    for env in (env_a[0], make("A", "position")):
        jax.jit(env.step).lower(jax.eval_shape(env.reset, jax.random.PRNGKey(0)), action)
        assert len(traces) == 2
    plain = jax.eval_shape(env_a[0].reset, jax.random.PRNGKey(0))
    on_mesh = NamedSharding(Mesh(np.array(jax.devices()[:1]), ("env",)), PartitionSpec())
    marked = jax.tree.map(lambda a: jax.ShapeDtypeStruct(
        a.shape, a.dtype, sharding=on_mesh if a.size == 0 else None), plain)
    assert any(a.size == 0 for a in jax.tree.leaves(plain))  # else this checks nothing
    jax.jit(env_a[0].step).lower(marked, action)
    assert len(traces) == 2 and len(physics._MODULES) == 2  # the step's and the kinematics'


@pytest.mark.xdist_group("env")
def test_observation_layout(env_a):
    env, step = env_a
    compiled = step._cache_size()
    # float32, as a policy's actions are: jnp.full(6, 0.2) is weakly typed, and jit compiled
    # the whole MJX step a second time for it when the next test stepped with zeros.
    push = jnp.full(6, 0.2, jnp.float32)
    state = step(env.reset(jax.random.PRNGKey(0)), push)
    # An eager reset's state and the step's own output share one compiled step
    # (mjxreward.envs.scene.commit_eager): stepping on from here compiles nothing new.
    step(state, push)
    step(state, jnp.zeros(6))
    assert step._cache_size() <= max(compiled, 1)
    obs, d = np.asarray(state.obs), state.pipeline_state
    ee, target = np.asarray(d.site_xpos[env.scene.ee_site]), env.layout.target
    np.testing.assert_allclose(obs[0:6], d.qpos, atol=1e-6)
    np.testing.assert_allclose(obs[6:12], d.qvel, atol=1e-5)
    np.testing.assert_allclose(obs[12:15], ee, atol=1e-6)
    np.testing.assert_allclose(obs[15:18], target - ee, atol=1e-6)
    np.testing.assert_allclose(obs[18], np.linalg.norm(target - ee), atol=1e-6)
    o = env.layout.obstacles[0]
    np.testing.assert_allclose(obs[19:22], o - ee, atol=1e-6)
    np.testing.assert_allclose(obs[22], np.linalg.norm(o - ee) - env.scene.obstacle_radii[0], atol=1e-6)
    assert obs[23:25].sum() == 1.0 and obs[23 + int(state.metrics["subtask"])] == 1.0


# ------------------------------------------------------------------ physics


@pytest.mark.xdist_group("env")
def test_gravity_compensation_holds_still_in_mjx(env_a):
    env, step = env_a
    state = env.reset(jax.random.PRNGKey(0))
    for _ in range(50):  # 2 s
        state = step(state, jnp.zeros(6))
    assert np.abs(np.asarray(state.pipeline_state.qpos) - env.scene.home_qpos).max() < 1e-4
    assert float(state.done) == 0.0


@pytest.mark.xdist_group("env")
def test_driving_into_the_obstacle_collides_and_terminates(env_a):
    env, step = env_a
    state = _drive(env, step, [_ik(env, env.layout.obstacles[0])], 40)
    assert float(state.done) == 1.0
    assert float(state.metrics["collision"]) == 1.0 and float(state.metrics["success"]) == 0.0
    assert float(state.metrics["reward_sparse"]) == -env.params.collision_penalty


@pytest.mark.xdist_group("env")
def test_scripted_path_over_the_obstacle_reaches_the_target(env_a):
    env, step = env_a
    over = _ik(env, np.array([0.45, 0.29, 0.33]))  # above the obstacle
    state = _drive(env, step, [over, _ik(env, env.layout.target)], 25)
    assert float(state.done) == 1.0
    assert float(state.metrics["success"]) == 1.0 and float(state.metrics["collision"]) == 0.0
    assert float(state.metrics["distance"]) < env.params.goal_tolerance
    assert float(state.metrics["reward_sparse"]) == env.params.goal_bonus
    assert float(state.metrics["path_length"]) > np.linalg.norm(env.layout.target - env.scene.home_ee)


@pytest.mark.xdist_group("env")
def test_a_control_step_follows_native_mujoco(env_a):
    """The env's physics (MJX's step through the scene's exported batched module,
    mjxreward.envs.physics) against native MuJoCo's ``mj_step`` (float64) on the same model:
    20 control steps of random torques, the joints and the hand to 10 micrometres."""
    env, step = env_a
    m = env.mj_model
    d = mujoco.MjData(m)
    state = env.reset(jax.random.PRNGKey(0))
    d.qpos[:] = np.asarray(state.pipeline_state.qpos)
    d.mocap_pos[:] = np.asarray(state.pipeline_state.mocap_pos)
    rng = np.random.default_rng(0)
    for _ in range(20):
        action = rng.uniform(-0.3, 0.3, 6).astype(np.float32)
        state = step(state, jnp.asarray(action))
        d.ctrl[:] = np.clip(action, -1.0, 1.0) * np.asarray(env.scene.ctrl_limit)
        for _ in range(env.n_substeps):
            mujoco.mj_step(m, d)
    mujoco.mj_kinematics(m, d)  # where the last substep ends, as the env's state holds it
    assert float(state.done) == 0.0 and np.abs(d.qpos - env.scene.home_qpos).max() > 0.05  # it moved
    np.testing.assert_allclose(np.asarray(state.pipeline_state.qpos), d.qpos, atol=1e-5)  # rad
    np.testing.assert_allclose(np.asarray(state.pipeline_state.site_xpos[env.scene.ee_site]),
                               d.site_xpos[env.scene.ee_site], atol=1e-5)  # m


# ------------------------------------------------------------------ rewards


# The paper's six. The potential-based forms take the same path through the env
# (RewardInput in, total out); tests/test_rewards.py checks them. The physics of a control
# step is the scene's, not the reward's (ArmEnv.physics; the test below checks it), so it is
# compiled once for all six and each reward compiles only what it adds (ArmEnv.settle):
# an MJX step compiled per reward took 6-10 s each at the suite's -O0 on this 2-core AMD
# EPYC (2026-12-24, jax 0.9.2); stepping eagerly compiles the substeps' scan at every step.
@pytest.fixture(scope="module")
def physics_a(env_a):
    return jax.jit(env_a[0].physics)


@pytest.mark.xdist_group("env")
def test_the_physics_of_a_step_is_the_scenes_for_every_reward(env_a):
    """Envs of scene A with each reward trace their physics to one program, constants
    included (the model, torque limits, substeps): what lets the test below compile it once.
    That a step is this physics, then ``settle``, it checks on the "sa" reward."""
    ref = env_a[0]
    state = jax.eval_shape(ref.reset, jax.random.PRNGKey(0))
    action = jnp.zeros(ref.action_size)

    def traced(env):
        return jax.make_jaxpr(env.physics)(state.pipeline_state, action)

    def text_of(jaxpr):
        # The batched physics' call names the model's structure, whose static arrays print
        # as objects at an address: the structures are compared below, by value.
        return re.sub(r" at 0x[0-9a-f]+", "", str(jaxpr))

    want = traced(ref)
    text = text_of(want.jaxpr)  # printing a step's jaxpr takes about a second
    assert len(want.consts) > 10  # the model's arrays are in the comparison
    for reward in sorted(set(R.REWARDS) - set(R.PBRS_REWARDS) - {"sa"}):  # the test below's
        env = make("A", reward)
        got = traced(env)
        assert text_of(got.jaxpr) == text, reward
        assert jax.tree.structure(env.mjx_model) == jax.tree.structure(ref.mjx_model), reward
        assert len(got.consts) == len(want.consts), reward
        for a, b in zip(got.consts, want.consts):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=reward)
    # Other physics is another program: the comparison can fail.
    assert text_of(traced(make("A", "sa", control_dt=2 * ENV_DEFAULTS["control_dt"])).jaxpr) != text


@pytest.mark.xdist_group("env")
@pytest.mark.parametrize("reward", sorted(set(R.REWARDS) - set(R.PBRS_REWARDS)))
def test_env_reward_equals_library(reward, env_a, physics_a):
    env = env_a[0] if reward == "sa" else make("A", reward)
    settle = jax.jit(env.settle)

    def step(state, action):
        return settle(state, *physics_a(state.pipeline_state, action))

    p = env.params
    fn = R.get_reward(reward)
    state = env.reset(jax.random.PRNGKey(0))
    r_o = env.scene.obstacle_radii[0]

    def positions(obs):
        ee = obs[12:15]
        return ee, ee + obs[15:18], (ee + obs[19:22])[None], obs[22:23]

    ee, target, obstacles, d_eo = positions(np.asarray(state.obs))
    carry = R.reward_carry_init(jnp.linalg.norm(target - ee), jnp.min(d_eo), p)
    rng = np.random.default_rng(0)
    for t in range(8):
        action = jnp.asarray(rng.uniform(-0.4, 0.4, 6), jnp.float32)
        if reward == "sa":  # the composed step is the env's step
            whole = env_a[1](state, action)
        state = step(state, action)
        if reward == "sa":
            for a, b in zip(jax.tree.leaves(whole), jax.tree.leaves(state)):
                np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-5)  # float32 rounding
        obs = np.asarray(state.obs)
        new_ee, target, obstacles, d_eo = positions(obs)
        np.testing.assert_allclose(d_eo, np.maximum(np.linalg.norm(obstacles - new_ee, axis=-1) - r_o, 0), atol=1e-5)
        inputs = R.RewardInput(
            jnp.asarray(new_ee), jnp.asarray(target), jnp.asarray(obstacles), jnp.asarray(d_eo),
            jnp.asarray(new_ee - ee), jnp.asarray(obs[18] < p.goal_tolerance),
            jnp.asarray(state.metrics["collision"] > 0), carry,
        )
        total, carry, terms = fn(inputs, p)
        np.testing.assert_allclose(float(state.reward), float(total), rtol=1e-4, atol=1e-4)
        for name in R.reward_terms(reward):
            np.testing.assert_allclose(float(state.metrics[f"reward_{name}"]), float(terms[name]),
                                       rtol=1e-4, atol=1e-4, err_msg=name)
        assert int(state.metrics["subtask"]) == int(carry.active)
        np.testing.assert_array_equal(np.asarray(state.info["reward_carry"].approach.bits), np.asarray(carry.approach.bits))
        ee = new_ee
        if float(state.done):
            break


@pytest.fixture(scope="module")
def autoreset_a():
    """Scene A with a fresh layout per episode under Brax's training wrappers (episodes of 3
    control steps, 2 envs), one physics step per control step: one compiled wrapped step
    for both tests below."""
    from brax.envs.wrappers.training import wrap

    env = make("A", "sa", randomize=True, control_dt=0.04, physics_dt=0.04)
    wrapped = wrap(env, episode_length=3)
    return env, jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), 2)), jax.jit(wrapped.step)


@pytest.mark.xdist_group("env")
def test_carry_and_path_reset_under_brax_autoreset(autoreset_a):
    _, state, step = autoreset_a
    filled, paths = [], []
    for _ in range(7):
        state = step(state, jnp.full((2, 6), 0.3, jnp.float32))
        filled.append(np.asarray(state.info["reward_carry"].approach.filled))
        paths.append(np.asarray(state.metrics["path_length"]))
    # episodes of 3 steps: the discipline sequences restart after every auto-reset
    np.testing.assert_array_equal(np.stack(filled)[:, 0], [1, 2, 3, 1, 2, 3, 1])
    paths = np.stack(paths)[:, 0]
    # path length restarts too: the arm starts from home whatever the episode's layout
    np.testing.assert_allclose(paths[3], paths[0], rtol=1e-4)
    assert paths[2] > paths[1] > paths[0] > 0


@pytest.mark.xdist_group("env")
def test_randomized_layouts_change_per_episode_under_autoreset(autoreset_a):
    env, state, step = autoreset_a
    targets = [np.asarray(state.pipeline_state.mocap_pos[:, env.scene.target_mocap])]
    for _ in range(4):
        state = step(state, jnp.zeros((2, 6), jnp.float32))
        targets.append(np.asarray(state.pipeline_state.mocap_pos[:, env.scene.target_mocap]))
    assert not np.allclose(targets[0][0], targets[0][1])  # per env
    assert np.allclose(targets[0], targets[1]) and np.allclose(targets[0], targets[2])  # fixed within an episode
    assert not np.allclose(targets[0], targets[3])  # new after the auto-reset
    obs_target = np.asarray(state.obs[:, 12:15] + state.obs[:, 15:18])
    np.testing.assert_allclose(obs_target, targets[-1], atol=1e-5)


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    "args, kwargs, match",
    [
        (("C", "sa"), {}, r"unknown scene 'C'; choose one of \['A', 'B'\]"),
        (("A", "dense"), {}, r"unknown reward 'dense'; choose one of \['azimuth'"),
        (("A", "sa"), {"physics_dt": 0.0}, r"physics_dt must be a positive.*0\.0"),
        (("A", "sa"), {"control_dt": -0.02}, r"control_dt must be a positive.*-0\.02"),
        (("A", "sa"), {"control_dt": 0.05, "physics_dt": 0.02}, r"0\.05.*whole multiple.*0\.02"),
        (("A", "sa"), {"episode_length": 0}, r"episode_length must be an integer >= 1"),
        (("A", "sa"), {"target": [0.432, 0.277, 0.12]}, r"target \[.*\] is inside or within"),
        (("A", "sa"), {"colour": "red"}, r"unknown override\(s\) \['colour'\]; allowed: env \[.*'control_dt'"),
        (("A", "sa"), {"sequence_length": 0}, r"sequence_length must be an integer >= 1"),
        (("A", "sa"), {"randomize": "yes"}, r"randomize must be one of \[.none., .local., .workspace.\] \(or True = .local., False = .none.\), got .yes."),
        (("A", "azimuth"), {"length_scale": "auto"}, r"length_scale must be a number > 0 \(m\) or 'scene', got 'auto'"),
    ],
)
def test_bad_input_raises_value_error(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        make(*args, **kwargs)


def test_malformed_user_mjcf(tmp_path):
    bad = tmp_path / "broken.xml"
    bad.write_text("<mujoco><worldbody><body></worldbody>")
    with pytest.raises(ValueError, match=r"cannot load MJCF .*broken\.xml"):
        make("A", "sa", xml_path=str(bad))
    empty = tmp_path / "empty.xml"
    empty.write_text("<mujoco/>")
    with pytest.raises(ValueError, match=r"invalid scene .*empty\.xml: joints must be"):
        make("A", "sa", xml_path=str(empty))


def test_overrides_apply():
    env = make("a", "SA", control_dt=0.05, physics_dt=0.01, episode_length=50, sequence_length=5,
               goal_tolerance=0.03)
    assert env.n_substeps == 5 and env.episode_length == 50
    assert env.params.sequence_length == 5 and env.params.goal_tolerance == 0.03
    assert env.mj_model.opt.timestep == pytest.approx(0.01)
    assert set(ENV_DEFAULTS) >= {"control_dt", "physics_dt", "randomize", "episode_length", "xml_path"}


def test_scene_length_scale_is_the_start_target_distance():
    """The rule of docs/rewards.md: l = |target - end effector at home| of the default layout."""
    for scene in ("A", "B"):
        env = make(scene, "azimuth", length_scale="scene")
        s = env.scene
        want = float(np.linalg.norm(s.default_layout.target - s.home_ee))
        assert env.params.length_scale == pytest.approx(want) and 0.2 < want < 0.6
        assert make(scene, "azimuth").params.length_scale == 1.0  # as printed by default
