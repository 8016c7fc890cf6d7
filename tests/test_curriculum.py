"""The workspace layout curriculum (mjxreward.envs.curriculum): its ranges, its rule and its
refusals. The end-to-end run (the level rising in training, killed and resumed in a fresh
process) is in tests/test_workspace_env.py."""

import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mjxreward.envs import load_scene, make
from mjxreward.envs import workspace as W
from mjxreward.envs.curriculum import Curriculum, parse_curriculum
from mjxreward.envs.scene import TARGET_HALF_RANGE

SCENE = load_scene("A", W.WORKSPACE_XML)


def _polar(target):
    d = np.asarray(target, np.float64) - np.asarray(SCENE.shoulder_pos, np.float64)
    return np.linalg.norm(d, axis=-1), np.arctan2(d[..., 1], d[..., 0]), np.asarray(target)[..., 2]


def test_level_0_is_the_local_range_around_the_default_target_and_level_1_the_workspace():
    r0, phi0, z0 = (float(v) for v in _polar(SCENE.default_layout.target))
    rho0 = np.hypot(*(np.asarray(SCENE.default_layout.target) - SCENE.shoulder_pos)[:2])
    (shell, azimuth, height), most = W.level_ranges(SCENE, 0.0)
    np.testing.assert_allclose(shell, (r0 - TARGET_HALF_RANGE[0], r0 + TARGET_HALF_RANGE[0]), atol=1e-6)
    np.testing.assert_allclose(azimuth, (phi0 - TARGET_HALF_RANGE[1] / rho0, phi0 + TARGET_HALF_RANGE[1] / rho0), atol=1e-6)
    np.testing.assert_allclose(height, (z0 - TARGET_HALF_RANGE[2], z0 + TARGET_HALF_RANGE[2]), atol=1e-6)
    # A half-range is cut where the full range ends: the height at the lowest target.
    low = types.SimpleNamespace(shoulder_pos=SCENE.shoulder_pos, default_layout=types.SimpleNamespace(
        target=np.array([0.6, 0.3, W.HEIGHT[0] + 0.01])))
    (_, _, height), _ = W.level_ranges(low, 0.0)
    np.testing.assert_allclose(height, (W.HEIGHT[0], W.HEIGHT[0] + 0.01 + TARGET_HALF_RANGE[2]), atol=1e-6)
    assert int(most) == 1
    (shell, azimuth, height), most = W.level_ranges(SCENE, 1.0)
    for got, want in ((shell, W.SHELL), (azimuth, W.AZIMUTH), (height, W.HEIGHT)):
        np.testing.assert_allclose(got, want, atol=1e-6)
    assert int(most) == 3 and int(W.level_ranges(SCENE, 0.5)[1]) == 2


@settings(max_examples=30, deadline=None)
@given(st.floats(0, 1), st.floats(0, 1))
def test_a_higher_level_widens_every_range(a, b):
    lo, hi = sorted((a, b))
    (narrow, most_lo), (wide, most_hi) = W.level_ranges(SCENE, lo), W.level_ranges(SCENE, hi)
    for (n_lo, n_hi), (w_lo, w_hi) in zip(narrow, wide):
        assert float(w_lo) <= float(n_lo) + 1e-6 and float(n_hi) <= float(w_hi) + 1e-6
    assert int(most_lo) <= int(most_hi)


def test_draws_at_level_0_stay_in_its_ranges_and_use_one_obstacle():
    keys = jax.random.split(jax.random.PRNGKey(0), 256)
    lay = jax.jit(jax.vmap(lambda k: W.sample_workspace_layout(SCENE, k, level=jnp.float32(0.0))))(keys)
    ok = np.asarray(lay.found)
    assert ok.mean() > 0.9
    r, phi, z = _polar(np.asarray(lay.target)[ok])
    (shell, azimuth, height), _ = W.level_ranges(SCENE, 0.0)
    for v, (lo, hi) in ((r, shell), (phi, azimuth), (z, height)):
        assert float(lo) - 1e-5 <= v.min() and v.max() <= float(hi) + 1e-5
    assert np.asarray(lay.active)[ok].sum(-1).tolist() == [1] * int(ok.sum())


def _info(level, episodes, successes):
    n = len(episodes)
    return {"curriculum_level": jnp.full(n, level, jnp.float32),
            "curriculum_episodes": jnp.asarray(episodes, jnp.float32),
            "curriculum_successes": jnp.asarray(successes, jnp.float32),
            "curriculum_live": jnp.ones(n, jnp.float32)}


@pytest.mark.parametrize("level, episodes, successes, want_level, reset", [
    (0.0, [1, 2], [1, 2], 0.0, False),    # 3 episodes < 4: no decision, counts kept
    (0.0, [2, 2], [2, 1], 0.25, True),    # 3/4 = 0.75 >= 0.75: rise
    (0.0, [2, 3], [2, 1], 0.0, True),     # 3/5 = 0.6 < 0.75: decided, no rise
    (0.9, [4, 4], [4, 4], 1.0, True),     # capped at 1
])
def test_the_rule_by_hand(level, episodes, successes, want_level, reset):
    c = Curriculum(threshold=0.75, step=0.25, min_episodes=4)
    out = jax.jit(c.pace)(_info(level, episodes, successes))
    np.testing.assert_allclose(out["curriculum_level"], [want_level] * 2, atol=1e-7)
    want = [0, 0] if reset else episodes
    np.testing.assert_array_equal(out["curriculum_episodes"], want)


@pytest.mark.parametrize("level, successes, steps, want_level", [
    (0.0, [0, 0], 0, 0.0),        # no steps yet: the floor is 0
    (0.1, [0, 0], 300, 0.3),      # no rise by success; the floor is 300/1000
    (0.5, [0, 0], 300, 0.5),      # the floor is below the level: the level stays
    (0.5, [2, 2], 300, 0.75),     # a rise by success above the floor
    (0.9, [0, 0], 2500, 1.0),     # past ramp_steps: the whole workspace
])
def test_the_floor_by_hand(level, successes, steps, want_level):
    c = Curriculum(threshold=0.75, step=0.25, min_episodes=4, ramp_steps=1000)
    out = jax.jit(c.pace)(_info(level, [2, 2], successes), jnp.float32(steps))
    np.testing.assert_allclose(out["curriculum_level"], [want_level] * 2, atol=1e-6)
    # Without a floor the same env steps change nothing.
    plain = Curriculum(threshold=0.75, step=0.25, min_episodes=4)
    out = plain.pace(_info(level, [2, 2], successes), jnp.float32(steps))
    np.testing.assert_allclose(out["curriculum_level"], [min(level + 0.25, 1.0) if sum(successes) else level] * 2,
                               atol=1e-6)


def test_counting_skips_the_first_step_after_reset_and_counts_outcomes():
    c = Curriculum()
    info = c.init_info()
    info = c.count(info, jnp.bool_(True), jnp.float32(0.0))   # the reset's first step
    assert float(info["curriculum_episodes"]) == 0 and float(info["curriculum_live"]) == 1
    info = c.count(info, jnp.bool_(False), jnp.float32(1.0))  # mid-episode: nothing ended
    info = c.count(info, jnp.bool_(True), jnp.float32(1.0))   # a success ended
    info = c.count(info, jnp.bool_(True), jnp.float32(0.0))   # a failure ended
    assert (float(info["curriculum_episodes"]), float(info["curriculum_successes"])) == (2.0, 1.0)


@pytest.mark.parametrize("value, randomize, message", [
    (True, "none", "curriculum needs randomize='workspace' (it widens the workspace draws), got randomize='none'"),
    ("yes", "workspace", "curriculum must be True, False or a mapping of ['threshold', 'step', 'min_episodes', 'start', 'ramp_steps'], got 'yes'"),
    ({"speed": 1}, "workspace", "unknown curriculum field(s) ['speed']; allowed: ['threshold', 'step', 'min_episodes', 'start', 'ramp_steps']"),
    ({"threshold": 1.5}, "workspace", "curriculum threshold must be a number in [0, 1], got 1.5"),
    ({"step": 0}, "workspace", "curriculum step must be a number in (0, 1], got 0"),
    ({"min_episodes": 2.5}, "workspace", "curriculum min_episodes must be an integer >= 1, got 2.5"),
    ({"ramp_steps": -1}, "workspace", "curriculum ramp_steps must be an integer >= 0 (0: no floor), got -1"),
])
def test_bad_curriculum_is_refused_with_one_line(value, randomize, message):
    with pytest.raises(ValueError) as e:
        parse_curriculum(value, randomize)
    assert str(e.value) == message


def test_make_takes_the_curriculum_and_refuses_it_on_a_fixed_layout():
    env = make("A", "sa", randomize="workspace", curriculum={"threshold": 0.5})
    assert env.curriculum == Curriculum(threshold=0.5)
    assert make("A", "sa", randomize="workspace").curriculum is None
    with pytest.raises(ValueError, match="curriculum needs randomize='workspace'"):
        make("B", "sa", curriculum=True)
