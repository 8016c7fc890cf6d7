"""Tests of ``mjxreward.rewards`` against the spec (``docs/rewards.md``).

Three layers:
* hand-computed cases for every equation (the arithmetic is in the comments);
* Hypothesis: random inputs (batches of them), JAX float32 against the independent
  float64 reference ``tests/reference_rewards.py``;
* properties: discipline ring buffer vs brute force, jit/vmap/scan agreement, finiteness
  of values and gradients at adversarial inputs, registry, validation, no recompiles.

Every jitted function is built once at module level (fixed shapes; parameters are a
pytree argument, so new values do not recompile).

Tolerances. The library computes in float32; the reference gets the very same float32
inputs (and float32-rounded parameters) in float64, so every difference is float32
rounding inside the library. We use rtol = 1e-5 plus an absolute tolerance sized to the
rounding of the terms that cancel: a difference like D_EO^2 - D_ET^2 - alpha, or
tau - phi, crosses zero, where a relative tolerance alone is meaningless; its absolute
float32 error is a few ulps (eps32 = 1.2e-7) of the largest summand. For the angle phi the
float32 error of the field b is amplified by its conditioning (near-cancelling attraction
and repulsion, or nearly coincident points); that factor is computed from the reference
and scales phi's absolute tolerance.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import reference_rewards as ref
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from jax import lax

import mjxreward.rewards as R

EPS32 = float(np.finfo(np.float32).eps)
SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
K = 2  # obstacles in the random tests
B = 32  # batch of the random tests: each Hypothesis example checks B inputs


# ============================================================ helpers
def ref_params(p: R.RewardParams) -> dict:
    """The reference's parameter dict: each float rounded to float32 as the library sees it."""
    out = {}
    for f in dataclasses.fields(p):
        v = getattr(p, f.name)
        if f.name == "sequence_length":
            out[f.name] = int(v)
        elif v is None:
            out[f.name] = None
        else:
            out[f.name] = float(np.float32(v))
    return out


def f64(x):
    return np.asarray(x, dtype=np.float64)


def assert_close(actual, expected, atol, rtol=1e-5, what=""):
    actual, expected = f64(actual), f64(expected)
    assert actual.shape == expected.shape, (what, actual.shape, expected.shape)
    assert np.all(np.isfinite(actual)), (what, actual)
    tol = f64(atol) + rtol * np.abs(expected)
    err = np.abs(actual - expected)
    bad = err > tol
    if np.any(bad):
        i = np.argwhere(bad)[0]
        raise AssertionError(
            f"{what}: {int(bad.sum())} mismatches; first at {tuple(i)}: got {actual[tuple(i)]!r}, "
            f"reference {expected[tuple(i)]!r}, tol {np.broadcast_to(tol, bad.shape)[tuple(i)]!r}"
        )


def position_atol(distances, target_distance, p):
    """Absolute float32 error of R_location: ulps of the K Gaussians and of the triplet summands."""
    nd = ref.nearest(distances)
    t = float(target_distance)
    return 1e-6 * (1 + len(np.reshape(distances, -1))) + 8 * EPS32 * (nd * nd + t * t + p["triplet_margin"])


def phi_atol(ee, target, obstacles, distances, motion, p):
    """Absolute float32 error bound of phi: ~eps32 x the conditioning of the direction of b.

    Each summand v of b carries a relative float32 error of ~(1 + amp) eps32, amp being the
    cancellation in the point difference it points along; the direction of b = sum v is then
    off by ~sum |v| (1 + amp) eps32 / |b|. Where the eq. 6 floor max(|b||c|, eps) is close
    to active, or |c| is at the still-threshold, the tolerance is opened (hand tests cover it).
    """
    e, t = f64(ee), f64(target)
    # float32 range: a difference vector shorter than ~1e-19 m has |v|^2 below the smallest
    # normal float32, so the library's unit vector is 0 there (float64's is not): open up.
    diffs = [np.linalg.norm(t - e)] + [np.linalg.norm(e - o) for o in f64(obstacles)]
    if any(0 < x < 1e-18 for x in diffs):
        return 10.0
    a, rs = ref.coulomb_terms(ee, target, obstacles, distances, p)
    num = 0.0
    if np.linalg.norm(t - e) > 0:
        num += np.linalg.norm(a) * (2 + (np.linalg.norm(t) + np.linalg.norm(e)) / np.linalg.norm(t - e))
    for k, r in enumerate(rs):
        o = f64(obstacles)[k]
        if np.linalg.norm(e - o) > 0:
            num += np.linalg.norm(r) * (2 + (np.linalg.norm(o) + np.linalg.norm(e)) / np.linalg.norm(e - o))
    b = ref.desired_direction(ee, target, obstacles, distances, p)
    nb, nc = np.linalg.norm(b), np.linalg.norm(f64(motion))
    eps = p["eps"]
    if nc < eps:
        return 1e-6 if nc < 0.9 * eps else 10.0
    if nb * nc < 4 * eps:
        return 10.0
    cond = num / nb
    return 2e-6 + 8 * EPS32 * cond


def f32(lo, hi):
    # no subnormals: XLA on CPU flushes them to zero (not a property of the spec)
    return st.floats(float(np.float32(lo)), float(np.float32(hi)), width=32, allow_subnormal=False)


@st.composite
def params_st(draw, n=None):
    dw = draw(f32(0.0, 0.3))
    dm = dw + draw(f32(0.01, 0.5))
    return R.RewardParams(
        triplet_margin=draw(f32(0.0, 0.5)),
        obstacle_sigma=draw(f32(0.1, 2.0)),
        charge_ee=draw(f32(0.1, 3.0)),
        charge_obstacle=draw(f32(0.1, 3.0)),
        charge_target=draw(f32(0.1, 6.0)),
        orientation_tau=draw(f32(0.0, 3.0)),
        danger_radius=dw,
        warning_radius=dm,
        switch_radius=draw(f32(0.01, 0.6)),
        switch_hysteresis=draw(f32(0.0, 0.2)),
        subtask_max=draw(f32(0.5, 10.0)),
        goal_tolerance=draw(f32(0.01, 0.2)),
        goal_bonus=draw(f32(0.0, 200.0)),
        collision_penalty=draw(f32(0.0, 200.0)),
        eps_distance=draw(st.sampled_from([1e-3, 1e-2, 0.05])),
        eps=1e-6,
        sequence_length=9 if n is None else n,
    )


def f32_arrays(shape, lo, hi):
    return hnp.arrays(np.float32, shape, elements=f32(lo, hi))


def motion_arrays(shape):
    """Motions with some exactly-zero rows (the arm did not move)."""
    return st.tuples(f32_arrays(shape, -0.1, 0.1), hnp.arrays(np.bool_, shape[:-1])).map(
        lambda mz: np.where(mz[1][..., None], np.float32(0), mz[0]).astype(np.float32)
    )


# ============================================================ jitted entry points (compiled once)
j_position = jax.jit(R.position_reward)
j_orientation = jax.jit(R.orientation_reward)
j_azimuth = jax.jit(R.azimuth_reward)
j_weights = jax.jit(R.azimuth_weights)
j_subtask_update = jax.jit(R.subtask_update)
j_sparse = jax.jit(R.sparse_reward)


# The hand-computed cases below were worked out with these values (the library's defaults
# when they were written); test_defaults_are_documented pins the current defaults.
HAND = dict(danger_radius=0.05, warning_radius=0.15, goal_bonus=100.0, collision_penalty=100.0)


def P(**kw):
    return R.RewardParams(**{**HAND, **kw})


def test_defaults_are_documented():
    p = R.RewardParams()
    assert (p.triplet_margin, p.obstacle_sigma, p.orientation_tau) == (0.095, 1.0, 0.785)
    assert (p.charge_ee, p.charge_obstacle, p.charge_target, p.subtask_max) == (1.0, 1.0, 2.0, 5.0)
    assert (p.danger_radius, p.warning_radius, p.effective_switch_radius) == (0.03, 0.08, 0.08)
    assert (p.goal_bonus, p.collision_penalty, p.sequence_length) == (500.0, 500.0, 9)


def e_position(d, t, p=None):
    return float(R.position_reward(jnp.asarray(d, jnp.float32), jnp.asarray(t, jnp.float32), p or P()))


def e_orientation(e, t, o, d, c, p=None):
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return float(R.orientation_reward(f(e), f(t), f(o), f(d), f(c), p or P()))


# ============================================================ eqs. 1-3 by hand
SQ = 1 / math.sqrt(2 * math.pi)  # 0.3989422804


def test_position_one_obstacle():
    # D_EO = 0.5, D_ET = 0.2, sigma = 1, alpha = 0.095:
    # f_obstacle = -0.398942 * exp(-0.25/2) = -0.398942 * 0.882497 = -0.352065
    # f_triplet = max(0, 0.25 - 0.04 - 0.095) = 0.115;  R = 0.115 - 0.352065 = -0.237065
    assert e_position([0.5], 0.2) == pytest.approx(-0.2370653268, abs=1e-6)


def test_position_two_obstacles_triplet_uses_nearest():
    # D_EO = (0.5, 0.3), D_ET = 0.1.
    # f_obstacle = -0.398942 (exp(-0.125) + exp(-0.045)) = -0.398942 (0.882497 + 0.955997) = -0.733453
    # triplet on the nearest (0.3): max(0, 0.09 - 0.01 - 0.095) = max(0, -0.015) = 0
    # (on the farther one it would be 0.25 - 0.01 - 0.095 = 0.145)
    assert e_position([0.5, 0.3], 0.1) == pytest.approx(-0.7334531422, abs=1e-6)
    assert e_position([0.3, 0.5], 0.1) == pytest.approx(-0.7334531422, abs=1e-6)
    # D_EO = (1.0, 0.6), D_ET = 0.2: f_obs = -0.398942 (exp(-0.5) + exp(-0.18)) = -0.398942 (0.606531+0.835270)
    # = -0.575208; triplet on 0.6: 0.36 - 0.04 - 0.095 = 0.225; R = -0.350208
    expect = -SQ * (math.exp(-0.5) + math.exp(-0.18)) + 0.225
    assert e_position([1.0, 0.6], 0.2) == pytest.approx(expect, abs=1e-6)


def test_position_obstacle_touched_and_penetrated():
    # D_EO = 0: f_obstacle = -1/sqrt(2 pi) = -0.398942; triplet = max(0, 0 - 0.09 - 0.095) = 0
    assert e_position([0.0], 0.3) == pytest.approx(-SQ, abs=1e-6)
    # D_EO = -0.2 (penetration) is clipped to 0: the same value, not exp(-0.02) or a triplet of 0.04
    assert e_position([-0.2], 0.3) == pytest.approx(-SQ, abs=1e-6)
    # two obstacles, one touched: -0.398942 (1 + exp(-0.5)) = -0.398942 * 1.606531 = -0.640913
    assert e_position([1.0, -0.1], 0.0) == pytest.approx(-SQ * (1 + math.exp(-0.5)), abs=1e-6)


def test_position_target_at_distance_zero():
    # D_ET = 0, D_EO = 1: f_obs = -0.398942 exp(-0.5) = -0.241971; triplet = 1 - 0 - 0.095 = 0.905
    # R = 0.663029
    assert e_position([1.0], 0.0) == pytest.approx(0.6630292755, abs=1e-6)


def test_position_sigma_and_margin():
    # sigma = 0.5: exp(-0.25 / (2 * 0.25)) = exp(-0.5): f_obs = -0.241971
    # alpha = 0.2, D_ET = 0.1: triplet = 0.25 - 0.01 - 0.2 = 0.04;  R = -0.201971
    p = P(obstacle_sigma=0.5, triplet_margin=0.2)
    assert e_position([0.5], 0.1, p) == pytest.approx(-0.2419707245 + 0.04, abs=1e-6)


def test_position_length_scale_by_hand():
    # l = 0.4 m, D_EO = 0.6 m, D_ET = 0.2 m: in units of l, D_EO = 1.5 and D_ET = 0.5.
    # f_obstacle = -0.398942 exp(-2.25 / 2) = -0.398942 * 0.324652 = -0.129518
    # f_triplet = max(0, 2.25 - 0.25 - 0.095) = 1.905;  R = 1.775482
    p = P(length_scale=0.4)
    assert e_position([0.6], 0.2, p) == pytest.approx(-SQ * math.exp(-1.125) + 1.905, abs=1e-5)
    assert e_position([0.6], 0.2, p) == pytest.approx(1.775482, abs=1e-5)
    # Scaling every length by the same factor as l changes nothing (eqs. 1-2 in units of l).
    assert e_position([0.3, 0.8], 0.1, P(length_scale=0.5)) == pytest.approx(
        e_position([0.6, 1.6], 0.2, P(length_scale=1.0)), abs=1e-6)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-0.125, 2.0, width=32), min_size=1, max_size=3),
       st.floats(0.0, 2.0, width=32))
def test_length_scale_one_is_the_printed_equations_exactly(d, t):
    # l = 1 m divides by 1.0: bit-identical to the printed eqs. 1-2 (the default).
    a = e_position(d, t, P())
    b = e_position(d, t, P(length_scale=1.0))
    assert a == b
    assert R.RewardParams().length_scale == 1.0


def test_length_scale_is_validated():
    with pytest.raises(ValueError, match="length_scale must be > 0, got 0.0"):
        R.RewardParams(length_scale=0.0)


# ============================================================ eqs. 4-7 by hand
E0 = [0.0, 0.0, 0.0]


def test_orientation_phi_zero_pi_and_still():
    # E = 0, T = (2,0,0): a = Q_E Q_T / D_ET^2 * x = 2/4 x = (0.5, 0, 0)
    # O = (-1,0,0), D_EO = 0.9: r = 1/0.81 * (E-O)/|E-O| = (1.234568, 0, 0): b = (1.734568, 0, 0)
    t, o, d = [2.0, 0, 0], [[-1.0, 0, 0]], [0.9]
    # c along b: phi = 0 -> R = tau = 0.785
    assert e_orientation(E0, t, o, d, [0.01, 0, 0]) == pytest.approx(0.785, abs=1e-6)
    # c against b: phi = pi -> R = 0.785 - 3.141593 = -2.356593
    assert e_orientation(E0, t, o, d, [-0.01, 0, 0]) == pytest.approx(-2.3565926536, abs=1e-6)
    # no motion: phi = pi/2 -> R = 0.785 - 1.570796 = -0.785796
    assert e_orientation(E0, t, o, d, [0.0, 0, 0]) == pytest.approx(-0.7857963268, abs=1e-6)
    # |c| < eps counts as still too
    assert e_orientation(E0, t, o, d, [1e-8, 0, 0]) == pytest.approx(-0.7857963268, abs=1e-6)
    # perpendicular motion: pi/2; at 45 degrees: pi/4 -> R = 0.785 - 0.785398 = -0.000398
    assert e_orientation(E0, t, o, d, [0, 0, 0.3]) == pytest.approx(-0.7857963268, abs=1e-6)
    assert e_orientation(E0, t, o, d, [0.01, 0.01, 0]) == pytest.approx(-0.0003981634, abs=1e-6)


def test_orientation_repulsion_points_from_obstacle_to_ee():
    # E = 0, T = (1,0,0): a = 2/1 x = (2,0,0). O = (0,-1,0), D_EO = 0.5:
    # r = 1/0.25 (E-O)/|E-O| = 4 (0,1,0): b = (2, 4, 0), |b| = sqrt(20)
    t, o, d = [1.0, 0, 0], [[0.0, -1.0, 0]], [0.5]
    # c = x: cos = 2/sqrt(20) = 0.447214, phi = 1.107149, R = 0.785 - 1.107149 = -0.322149
    assert e_orientation(E0, t, o, d, [0.1, 0, 0]) == pytest.approx(-0.3221487178, abs=1e-6)
    # c = y: cos = 4/sqrt(20) = 0.894427, phi = 0.463648, R = 0.321352
    # (with the printed EO direction b = (2,-4,0): phi = 2.677945, R = -1.892945)
    assert e_orientation(E0, t, o, d, [0, 0.1, 0]) == pytest.approx(0.3213523910, abs=1e-6)


def test_orientation_obstacles_superpose():
    # a = (2,0,0); O1 = (0,-1,0), O2 = (0,1,0), both D_EO = 0.5: r1 = (0,4,0), r2 = (0,-4,0) cancel
    # b = (2,0,0): motion along x gives phi = 0, R = 0.785; along y: pi/2
    t, o, d = [1.0, 0, 0], [[0.0, -1.0, 0], [0.0, 1.0, 0]], [0.5, 0.5]
    assert e_orientation(E0, t, o, d, [0.1, 0, 0]) == pytest.approx(0.785, abs=1e-6)
    assert e_orientation(E0, t, o, d, [0, 0.1, 0]) == pytest.approx(0.785 - math.pi / 2, abs=1e-6)
    # different distances: r1 = (0, 1/0.25, 0) = (0,4,0), r2 = (0, -1/1, 0): b = (2, 3, 0)
    # c = y: cos = 3/sqrt(13) = 0.832050, phi = 0.588003, R = 0.196997
    got = e_orientation(E0, t, o, [0.5, 1.0], [0, 0.1, 0])
    assert got == pytest.approx(0.785 - math.acos(3 / math.sqrt(13)), abs=1e-6)


def test_orientation_coincident_points_finite():
    # E = T: the unit vector of T-E is 0, so a = 0 (D_ET floored at eps_distance, no 1/0):
    # b = r = 4 (0,1,0) from O = (0,-1,0), D_EO = 0.5; c = y: phi = 0, R = 0.785
    assert e_orientation(E0, E0, [[0.0, -1.0, 0]], [0.5], [0, 0.1, 0]) == pytest.approx(0.785, abs=1e-6)
    # E = O (and D_EO = -0.1 clipped, floored): r = 0, b = a = (2,0,0); c = x: R = 0.785
    assert e_orientation(E0, [1.0, 0, 0], [E0], [-0.1], [0.1, 0, 0]) == pytest.approx(0.785, abs=1e-6)
    # E = T = O: b = 0, |b||c| = 0 < eps, cos = 0/eps = 0: phi = pi/2, R = -0.785796
    assert e_orientation(E0, E0, [E0], [0.0], [0.1, 0, 0]) == pytest.approx(-0.7857963268, abs=1e-6)


def test_orientation_distance_floors():
    # D_ET floor: E = 0, T = (0.0005,0,0) -> D_ET = 5e-4 floored to eps_distance = 1e-3:
    # |a| = 2 / 1e-6 = 2e6 along x. O = (0,-1,0), D_EO = 1, Q_O = 2e6: r = (0, 2e6, 0).
    # b = (2e6, 2e6, 0); c = x: phi = pi/4, R = -0.000398 (unfloored: |a| = 8e6, phi = 0.244979)
    p = P(charge_obstacle=2e6)
    got = e_orientation(E0, [0.0005, 0, 0], [[0.0, -1.0, 0]], [1.0], [0.1, 0, 0], p)
    assert got == pytest.approx(0.785 - math.pi / 4, abs=1e-5)
    # D_EO floor: a = (2,0,0) from T = (1,0,0); O = (0,-0.0003,0), D_EO = 2e-4 -> floored to 1e-3,
    # Q_O = 2e-6: |r| = 2e-6 / 1e-6 = 2 along +y; b = (2, 2, 0): phi = pi/4
    # (unfloored: |r| = 2e-6 / 4e-8 = 50, phi = 1.530818)
    p = P(charge_obstacle=2e-6)
    for d in (2e-4, 0.0, -0.05):  # D_EO clipped at 0 then floored: the same
        got = e_orientation(E0, [1.0, 0, 0], [[0.0, -0.0003, 0]], [d], [0.1, 0, 0], p)
        assert got == pytest.approx(0.785 - math.pi / 4, abs=1e-5)


def test_orientation_cosine_floor_eps():
    # The spec's max(|b||c|, eps): E = 0, T = (1000,0,0): |a| = 2/1e6 = 2e-6 along x;
    # O = (-1e4,0,0), D_EO = 1e4: r = 1e-8 along x. b = (2.01e-6, 0, 0); c = (0.1,0,0):
    # |b||c| = 2.01e-7 < eps = 1e-6, so cos = b.c / eps = 0.201, phi = 1.368418, R = -0.583418
    got = e_orientation(E0, [1000.0, 0, 0], [[-1e4, 0, 0]], [1e4], [0.1, 0, 0])
    assert got == pytest.approx(0.785 - math.acos(0.201), abs=2e-5)


def test_orientation_tau_and_charges():
    # tau = 1.0, Q_E = 2, Q_T = 1, Q_O = 3: E = 0, T = (1,0,0): a = 2*1/1 x = (2,0,0);
    # O = (0,-1,0), D_EO = 1: r = 2*3/1 y = (0,6,0); b = (2,6,0); c = y: cos = 6/sqrt(40) = 0.948683,
    # phi = 0.321751, R = 1 - 0.321751 = 0.678249
    p = P(orientation_tau=1.0, charge_ee=2.0, charge_target=1.0, charge_obstacle=3.0)
    got = e_orientation(E0, [1.0, 0, 0], [[0.0, -1.0, 0]], [1.0], [0, 0.1, 0], p)
    assert got == pytest.approx(1.0 - math.acos(6 / math.sqrt(40)), abs=1e-6)


# ============================================================ eqs. 8-9 by hand
def weights(d, p=None, eager=False):
    d = jnp.asarray(d, jnp.float32)
    lam_l, lam_o = R.azimuth_weights(d, p or P()) if eager else j_weights(d, p or P())
    return float(lam_l), float(lam_o)


@pytest.mark.parametrize(
    "d, expect",
    [
        (0.0, (0.0, 1.0)),  # danger
        (0.04, (0.0, 1.0)),  # danger
        (0.05, (0.0, 1.0)),  # d = d_w: warning formula (0.05-0.05)/0.1 = 0 -> (0, 1)
        (0.075, (0.25, 0.75)),  # (0.075-0.05)/0.1 = 0.25, (0.15-0.075)/0.1 = 0.75
        (0.1, (0.5, 0.5)),
        (0.15, (1.0, 0.0)),  # d = d_m: safety
        (0.3, (1.0, 0.0)),  # safety
    ],
)
def test_azimuth_weights_zones(d, expect):
    got = weights(d)
    assert got == pytest.approx(expect, abs=1e-6)
    assert sum(got) == pytest.approx(1.0, abs=1e-6)


def test_azimuth_weights_continuity_at_radii():
    # dyadic radii so the boundaries are exact in float32: d_w = 0.125, d_m = 0.375
    p = P(danger_radius=0.125, warning_radius=0.375)
    h = 2.0**-20  # ~1e-6
    for d in (0.125 - h, 0.125, 0.125 + h):  # lam_loc = (d - 0.125)/0.25 ~ 0 on both sides
        lam_l, lam_o = weights(d, p)
        assert lam_l == pytest.approx(0.0, abs=1e-5) and lam_o == pytest.approx(1.0, abs=1e-5)
    for d in (0.375 - h, 0.375, 0.375 + h):  # lam_loc = (0.375-0.125)/0.25 ~ 1 on both sides
        lam_l, lam_o = weights(d, p)
        assert lam_l == pytest.approx(1.0, abs=1e-5) and lam_o == pytest.approx(0.0, abs=1e-5)
    # exactly: just above d_w the warning formula: (h)/0.25 = 4h
    assert weights(0.125 + h, p)[0] == pytest.approx(4 * h, abs=1e-9)
    assert weights(0.375 - h, p)[1] == pytest.approx(4 * h, abs=1e-9)
    assert weights(0.25, p) == pytest.approx((0.5, 0.5), abs=1e-7)


def test_azimuth_reward_warning_zone_by_hand():
    # E = 0, T = (1,0,0), O = (0,-1,0) with nearest D_EO = 0.075 (a far second one at 0.5):
    # weights (0.25, 0.75) from the nearest.
    # R_location = -0.398942 (exp(-0.075^2/2) + exp(-0.5^2/2)) + max(0, 0.075^2 - 1 - 0.095) [= 0]
    #            = -0.398942 (0.997191 + 0.882497) = -0.749886
    # b = (2,0,0) + (0, 1/0.075^2, 0) + 1/0.25 * (E - O2)/|E - O2| with O2 = (0,0,5) -> (0,0,-4);
    # c = (0, 0, 0) -> phi = pi/2 (no motion): R_orientation = 0.785 - 1.570796 = -0.785796
    # R_azimuth = 0.25 (-0.749886) + 0.75 (-0.785796) = -0.187472 - 0.589347 = -0.776819
    o = [[0.0, -1.0, 0], [0.0, 0, 5.0]]
    d = [0.075, 0.5]
    r_loc = -SQ * (math.exp(-0.075**2 / 2) + math.exp(-0.125))
    r_ori = 0.785 - math.pi / 2
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    got = float(R.azimuth_reward(f(E0), f([1.0, 0, 0]), f(o), f(d), f([0, 0, 0]), P()))
    assert got == pytest.approx(0.25 * r_loc + 0.75 * r_ori, abs=1e-6)
    assert 0.25 * r_loc + 0.75 * r_ori == pytest.approx(-0.776819, abs=1e-6)
    # danger zone (D_EO = 0.01): pure R_orientation; c = (0,0,1): b.c = -4, |b| large ->
    # compare to the orientation function itself and to the reference
    d = [0.01, 0.5]
    got = float(R.azimuth_reward(f(E0), f([1.0, 0, 0]), f(o), f(d), f([0, 0, 0.1]), P()))
    want = ref.orientation(E0, [1.0, 0, 0], o, d, [0, 0, 0.1], ref_params(P()))
    assert got == pytest.approx(want, abs=1e-6)
    # safety zone (D_EO = 0.2 and 0.5): pure R_location = -0.398942 (exp(-0.02) + exp(-0.125)) = -0.743131
    d = [0.2, 0.5]
    got = float(R.azimuth_reward(f(E0), f([1.0, 0, 0]), f(o), f(d), f([0, 0, 0.1]), P()))
    assert got == pytest.approx(-SQ * (math.exp(-0.02) + math.exp(-0.125)), abs=1e-6)


# ============================================================ eqs. 10-11 by hand
def run_seq(n, initial, stream):
    s = R.discipline_init(n, jnp.float32(initial))
    out = []
    for d in stream:
        s = R.discipline_update(s, jnp.float32(d))
        out.append(s)
    return s, out


def test_discipline_small_sequence_by_hand():
    p = P()  # R_max = 5
    s = R.discipline_init(4, jnp.float32(1.0))
    # m = 0: both rewards 0
    assert float(R.target_approaching_reward(s, p)) == 0.0
    assert float(R.obstacle_avoidance_reward(s, p)) == 0.0
    # stream from 1.0: 0.9 (1), 0.8 (1), 0.85 (0), 0.85 (0: equal is not smaller), 0.7 (1),
    # 0.6 (1), 0.5 (1), 0.4 (1)
    stream = [0.9, 0.8, 0.85, 0.85, 0.7, 0.6, 0.5, 0.4]
    _, seqs = run_seq(4, 1.0, stream)
    # after k updates: window (last min(k,4) bits), P, m, eq10 = 5 (P - Q)/m, eq11 = 5 (m - 2|P-Q|)/m
    table = [
        ([1], 1, 1, 5.0, -5.0),  # P=1,Q=0: 5*1/1; 5*(1-2)/1
        ([1, 1], 2, 2, 5.0, -5.0),  # 5*2/2; 5*(2-4)/2
        ([1, 1, 0], 2, 3, 5 / 3, 5 / 3),  # 5*1/3; 5*(3-2)/3
        ([1, 1, 0, 0], 2, 4, 0.0, 5.0),  # 5*0/4; 5*(4-0)/4
        ([1, 0, 0, 1], 2, 4, 0.0, 5.0),  # the first 1 fell out of the window
        ([0, 0, 1, 1], 2, 4, 0.0, 5.0),
        ([0, 1, 1, 1], 3, 4, 2.5, 0.0),  # 5*2/4; 5*(4-4)/4
        ([1, 1, 1, 1], 4, 4, 5.0, -5.0),  # 5*4/4; 5*(4-8)/4
    ]
    for k, (seq, (window, P_, m, r10, r11)) in enumerate(zip(seqs, table)):
        assert int(seq.count) == P_ and int(seq.filled) == m, k
        assert int(seq.index) == (k + 1) % 4
        assert float(R.target_approaching_reward(seq, p)) == pytest.approx(r10, abs=1e-6), k
        assert float(R.obstacle_avoidance_reward(seq, p)) == pytest.approx(r11, abs=1e-6), k
    # the ring after 8 updates: slot i holds bit i+4 of the stream
    assert [int(b) for b in seqs[-1].bits] == [1, 1, 1, 1]
    assert [int(b) for b in seqs[4].bits] == [1, 1, 0, 0]  # 5th bit (1) overwrote slot 0
    # R_max scales: 2.5 * 10/5
    assert float(R.target_approaching_reward(seqs[6], P(subtask_max=10.0))) == pytest.approx(5.0)


def test_discipline_n1():
    # n = 1: only the last bit counts: eq10 = +-5, eq11 = 5 (1 - 2) = -5 always after a step
    _, seqs = run_seq(1, 1.0, [0.5, 0.6, 0.6, 0.1])
    assert [int(s.count) for s in seqs] == [1, 0, 0, 1]
    assert [float(R.target_approaching_reward(s, P())) for s in seqs] == [5.0, -5.0, -5.0, 5.0]
    assert [float(R.obstacle_avoidance_reward(s, P())) for s in seqs] == [-5.0] * 4
    assert all(int(s.index) == 0 for s in seqs)


def test_subtask_reward_selects_active():
    # approach: bits 1,1,0 -> eq10 = 5/3 ; avoid (from 0.2): 0.3 (0), 0.4 (0), 0.1 (1) -> P=1,m=3:
    # eq11 = 5 (3 - 2*|1-2|)/3 = 5/3 ... use 0.3, 0.4, 0.5 instead: P=0: eq11 = 5 (3 - 6)/3 = -5
    app, _ = run_seq(4, 1.0, [0.9, 0.8, 0.85])
    avo, _ = run_seq(4, 0.2, [0.3, 0.4, 0.5])
    assert float(R.subtask_reward(app, avo, jnp.int32(0), P())) == pytest.approx(5 / 3, abs=1e-6)
    assert float(R.subtask_reward(app, avo, jnp.int32(1), P())) == pytest.approx(-5.0, abs=1e-6)


def test_subtask_switching_hysteresis():
    # dyadic radii (exact in float32): switch at d_m = 0.25 (switch_radius None), release above 0.375
    p = P(danger_radius=0.125, warning_radius=0.25, switch_hysteresis=0.125)
    stream = [0.5, 0.25, 0.2, 0.3, 0.375, 0.376, 0.3, 0.24, 0.375, 0.5]
    # 0.5: 0 | 0.25: not < 0.25 -> 0 | 0.2 -> 1 | 0.3: not > 0.375 -> 1 | 0.375: not > -> 1
    # 0.376 > 0.375 -> 0 | 0.3: not < 0.25 -> 0 | 0.24 -> 1 | 0.375 -> 1 | 0.5 -> 0
    expect = [0, 0, 1, 1, 1, 0, 0, 1, 1, 0]
    active, got = jnp.int32(0), []
    for d in stream:
        active = j_subtask_update(active, jnp.float32(d), p)
        got.append(int(active))
    assert got == expect
    # zero hysteresis: active stays at exactly the radius, inactive does not switch at it
    p0 = P(danger_radius=0.125, warning_radius=0.25)
    assert int(R.subtask_update(jnp.int32(1), jnp.float32(0.25), p0)) == 1
    assert int(R.subtask_update(jnp.int32(0), jnp.float32(0.25), p0)) == 0
    assert int(R.subtask_update(jnp.int32(1), jnp.float32(0.2500001), p0)) == 0
    # an explicit switch radius overrides the warning radius
    ps = P(danger_radius=0.125, warning_radius=0.25, switch_radius=0.5)
    assert int(R.subtask_update(jnp.int32(0), jnp.float32(0.375), ps)) == 1
    assert int(R.subtask_update(jnp.int32(1), jnp.float32(0.5), ps)) == 1
    assert int(R.subtask_update(jnp.int32(1), jnp.float32(0.625), ps)) == 0
    # the carry at reset starts from the rule: 0.1 < 0.15 -> avoid; 0.2 -> approach
    assert int(R.reward_carry_init(jnp.float32(0.5), jnp.float32(0.1), P()).active) == 1
    assert int(R.reward_carry_init(jnp.float32(0.5), jnp.float32(0.2), P()).active) == 0


def test_sparse_reward():
    p = P(goal_bonus=10.0, collision_penalty=3.0)
    T, F = jnp.bool_(True), jnp.bool_(False)
    assert float(j_sparse(T, F, P())) == 100.0  # +r_goal
    assert float(j_sparse(F, T, P())) == -100.0  # -r_collision
    assert float(j_sparse(T, T, P())) == 0.0  # 100 - 100
    assert float(j_sparse(F, F, P())) == 0.0
    assert float(j_sparse(T, T, p)) == 7.0  # 10 - 3
    assert float(j_sparse(F, T, p)) == -3.0
    got = np.asarray(j_sparse(jnp.array([True, False, True]), jnp.array([False, True, True]), p))
    np.testing.assert_array_equal(got, [10.0, -3.0, 7.0])


# ============================================================ Hypothesis vs reference
@settings(max_examples=120, **SETTINGS)
@given(p=params_st(), d=f32_arrays((B, K), -0.2, 3.0), t=f32_arrays((B,), 0.0, 3.0))
def test_position_matches_reference(p, d, t):
    rp = ref_params(p)
    got = j_position(jnp.asarray(d), jnp.asarray(t), p)
    want = ref.batched(lambda di, ti: ref.position(di, ti, rp), d, t, core_ndims=(1, 0))
    atol = ref.batched(lambda di, ti: position_atol(di, ti, rp), d, t, core_ndims=(1, 0))
    assert_close(got, want, atol, what="position")


def _orientation_case(shape):
    return dict(
        e=f32_arrays(shape + (3,), -2.0, 2.0),
        t=f32_arrays(shape + (3,), -2.0, 2.0),
        o=f32_arrays(shape + (K, 3), -2.0, 2.0),
        d=f32_arrays(shape + (K,), -0.2, 3.0),
        c=motion_arrays(shape + (3,)),
    )


def _ref_orientation_and_tol(e, t, o, d, c, rp):
    core = (1, 1, 2, 1, 1)
    want = ref.batched(lambda *a: ref.orientation(*a, rp), e, t, o, d, c, core_ndims=core)
    phi = rp["orientation_tau"] - want
    # tau - phi crosses 0: the relative part is taken on the summands (tau + phi)
    atol = ref.batched(lambda *a: phi_atol(*a, rp), e, t, o, d, c, core_ndims=core)
    return want, atol + 1e-5 * (np.abs(phi) + rp["orientation_tau"])


@settings(max_examples=120, **SETTINGS)
@given(p=params_st(), **_orientation_case((B,)))
def test_orientation_matches_reference(p, e, t, o, d, c):
    rp = ref_params(p)
    got = j_orientation(*map(jnp.asarray, (e, t, o, d, c)), p)
    want, atol = _ref_orientation_and_tol(e, t, o, d, c, rp)
    assert_close(got, want, atol, rtol=0.0, what="orientation")


def _ref_azimuth_and_tol(e, t, o, d, c, rp):
    core = (1, 1, 2, 1, 1)
    want = ref.batched(lambda *a: ref.azimuth(*a, rp), e, t, o, d, c, core_ndims=core)
    r_ori, tol_ori = _ref_orientation_and_tol(e, t, o, d, c, rp)
    d_et = np.linalg.norm(f64(t) - f64(e), axis=-1)
    r_loc = ref.batched(lambda di, ti: ref.position(di, ti, rp), d, d_et, core_ndims=(1, 0))
    tol_loc = ref.batched(lambda di, ti: position_atol(di, ti, rp), d, d_et, core_ndims=(1, 0))
    tol_loc = tol_loc + 1e-5 * np.abs(r_loc) + 4 * EPS32 * np.abs(r_loc)  # + the float32 D_ET
    lam = ref.batched(lambda di: ref.azimuth_weights(ref.nearest(di), rp)[0], d, core_ndims=(1,))
    span = rp["warning_radius"] - rp["danger_radius"]
    tol_lam = 1e-6 * (1 + ref.batched(lambda di: ref.nearest(di), d, core_ndims=(1,)) / span)
    return want, lam * tol_loc + (1 - lam) * tol_ori + tol_lam * np.abs(r_loc - r_ori)


@settings(max_examples=120, **SETTINGS)
@given(p=params_st(), **_orientation_case((B,)))
def test_azimuth_matches_reference(p, e, t, o, d, c):
    rp = ref_params(p)
    args = tuple(map(jnp.asarray, (e, t, o, d, c)))
    got = j_azimuth(*args, p)
    want, atol = _ref_azimuth_and_tol(e, t, o, d, c, rp)
    assert_close(got, want, atol, rtol=0.0, what="azimuth")
    lam_l, lam_o = j_weights(jnp.min(jnp.asarray(d), axis=-1), p)
    w = ref.batched(lambda di: ref.azimuth_weights(ref.nearest(di), rp)[0], d, core_ndims=(1,))
    w_o = ref.batched(lambda di: ref.azimuth_weights(ref.nearest(di), rp)[1], d, core_ndims=(1,))
    span = rp["warning_radius"] - rp["danger_radius"]
    assert_close(lam_l, w, 1e-6 * (1 + 3.0 / span), what="lambda_location")
    assert_close(lam_o, w_o, 1e-6 * (1 + 3.0 / span), what="lambda_orientation")
    np.testing.assert_allclose(np.asarray(lam_l) + np.asarray(lam_o), 1.0, atol=1e-6)


BATCH_SHAPES = [(), (5,), (2, 3)]


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
@settings(max_examples=40, **SETTINGS)
@given(data=st.data())
def test_batch_shapes_match_reference(shape, data):
    p = data.draw(params_st())
    rp = ref_params(p)
    case = {k: data.draw(v) for k, v in _orientation_case(shape).items()}
    e, t, o, d, c = (case[k] for k in "etodc")
    args = tuple(map(jnp.asarray, (e, t, o, d, c)))
    # reshape to a batch of at least one element for the reference helpers
    flat = [np.reshape(a, (-1,) + a.shape[len(shape):]) for a in (e, t, o, d, c)]
    want_o, tol_o = _ref_orientation_and_tol(*flat, rp)
    got_o = j_orientation(*args, p)
    assert got_o.shape == shape
    assert_close(np.reshape(got_o, -1), want_o, tol_o, rtol=0.0, what=f"orientation {shape}")
    want_a, tol_a = _ref_azimuth_and_tol(*flat, rp)
    got_a = j_azimuth(*args, p)
    assert got_a.shape == shape
    assert_close(np.reshape(got_a, -1), want_a, tol_a, rtol=0.0, what=f"azimuth {shape}")
    d_et = np.linalg.norm(f64(flat[1]) - f64(flat[0]), axis=-1).astype(np.float32)
    got_p = j_position(args[3], jnp.asarray(d_et.reshape(shape)), p)
    want_p = ref.batched(lambda di, ti: ref.position(di, ti, rp), flat[3], d_et, core_ndims=(1, 0))
    tol_p = ref.batched(lambda di, ti: position_atol(di, ti, rp), flat[3], d_et, core_ndims=(1, 0))
    assert got_p.shape == shape
    assert_close(np.reshape(got_p, -1), want_p, tol_p, what=f"position {shape}")


@settings(max_examples=150, **SETTINGS)
@given(p=params_st(), active=hnp.arrays(np.int32, (B,), elements=st.integers(0, 1)),
       d=f32_arrays((B,), -0.1, 1.0))
def test_subtask_update_matches_reference(p, active, d):
    rp = ref_params(p)
    got = np.asarray(j_subtask_update(jnp.asarray(active), jnp.asarray(d), p))
    want = [ref.subtask_update(a, di, rp) for a, di in zip(active, d)]
    np.testing.assert_array_equal(got, want)


# ============================================================ discipline sequence properties
_DISC_SCAN: dict = {}
_DISC_VSCAN: dict = {}


def _disc_run(n):
    def run(initial, stream, p):
        def body(s, d):
            s = R.discipline_update(s, d)
            out = (s.bits, s.index, s.count, s.filled, s.prev_distance,
                   R.target_approaching_reward(s, p), R.obstacle_avoidance_reward(s, p))
            return s, out

        return lax.scan(body, R.discipline_init(n, initial), stream)

    return run


def disc_scan(n):
    if n not in _DISC_SCAN:
        _DISC_SCAN[n] = jax.jit(_disc_run(n))
    return _DISC_SCAN[n]


def disc_vscan(n):
    if n not in _DISC_VSCAN:
        _DISC_VSCAN[n] = jax.jit(jax.vmap(_disc_run(n), in_axes=(0, 0, None)))
    return _DISC_VSCAN[n]


_STEP_JIT = jax.jit(R.discipline_update)

# distances from a small set (ties: an equal distance is a 0 node) plus arbitrary floats
distance_st = st.one_of(st.sampled_from([0.0, 0.5, 1.0, 1.5]), f32(-1.0, 3.0))


@settings(max_examples=200, **SETTINGS)
@given(n=st.integers(1, 20), data=st.data(), rmax=f32(0.5, 10.0))
def test_discipline_ring_buffer_equals_brute_force(n, data, rmax):
    stream = data.draw(st.lists(distance_st, min_size=3 * n, max_size=3 * n))
    initial = data.draw(distance_st)
    p = P(subtask_max=rmax, sequence_length=n)
    rp = ref_params(p)
    stream32 = np.asarray(stream, np.float32)
    _, (bits, index, count, filled, prev, r10, r11) = disc_scan(n)(jnp.float32(initial), jnp.asarray(stream32), p)
    bits, index, count, filled, prev, r10, r11 = map(np.asarray, (bits, index, count, filled, prev, r10, r11))
    all_bits = ref.brute_force_bits(stream32, np.float32(initial))
    for k in range(1, 3 * n + 1):
        P_, m = ref.brute_force_pm(all_bits[:k], n)
        i = k - 1
        assert int(filled[i]) == m == min(k, n)
        assert int(count[i]) == P_ and 0 <= int(count[i]) <= m
        assert int(index[i]) == k % n and 0 <= int(index[i]) < n  # wraps
        assert int(np.sum(bits[i])) == P_  # unfilled slots hold 0
        # the ring order: slot (index - 1 - j) mod n holds the j-th newest node
        for j in range(m):
            assert int(bits[i][(int(index[i]) - 1 - j) % n]) == all_bits[k - 1 - j]
        assert float(prev[i]) == float(stream32[i])
        assert float(r10[i]) == pytest.approx(ref.approach_value(P_, m, rp), abs=1e-5)
        assert float(r11[i]) == pytest.approx(ref.avoid_value(P_, m, rp), abs=1e-5)


@settings(max_examples=12, **SETTINGS)
@given(n=st.integers(1, 20), data=st.data())
def test_discipline_eager_jit_vmap_scan_agree(n, data):
    nb = 3
    streams = np.asarray(
        [data.draw(st.lists(distance_st, min_size=3 * n, max_size=3 * n)) for _ in range(nb)], np.float32
    )
    initials = np.asarray([data.draw(distance_st) for _ in range(nb)], np.float32)
    p = P(sequence_length=n)
    # eager, step by step (batched carry) and the same steps through jit
    s_eager = R.discipline_init(n, jnp.asarray(initials))
    s_jit = R.discipline_init(n, jnp.asarray(initials))
    eager_r = []
    for k in range(3 * n):
        s_eager = R.discipline_update(s_eager, jnp.asarray(streams[:, k]))
        s_jit = _STEP_JIT(s_jit, jnp.asarray(streams[:, k]))
        for a, b in zip(jax.tree.leaves(s_eager), jax.tree.leaves(s_jit)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        eager_r.append(np.asarray(R.target_approaching_reward(s_eager, p)))
    # scan per stream and vmap(scan) over the batch
    final_v, out_v = disc_vscan(n)(jnp.asarray(initials), jnp.asarray(streams), p)
    for b in range(nb):
        final_s, out_s = disc_scan(n)(jnp.float32(initials[b]), jnp.asarray(streams[b]), p)
        for a, e in zip(jax.tree.leaves(final_s), jax.tree.leaves(s_eager)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(e)[b])
        for a, v in zip(out_s, out_v):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(v)[b])
        np.testing.assert_array_equal(np.asarray(out_s[5]), np.asarray(eager_r)[:, b])
    for a, e in zip(jax.tree.leaves(final_v), jax.tree.leaves(s_eager)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(e))
    assert s_eager.bits.shape == (nb, n)


def test_discipline_update_does_not_modify_input():
    s0 = R.discipline_init(3, jnp.float32(1.0))
    s1 = R.discipline_update(s0, jnp.float32(0.5))
    assert int(s0.count) == 0 and int(s0.filled) == 0 and float(s0.prev_distance) == 1.0
    assert int(s1.count) == 1


# ============================================================ registry
NAMES = ("sparse", "position", "orientation", "azimuth", "subtask", "sa")
STEPS = 12
NSEQ = 4  # < STEPS so the ring wraps


def _scan_variant(name):
    fn = R.get_reward(name)

    def run(ee, target, obstacles, dists, motion, reached, collided, p):
        d_et0 = jnp.linalg.norm(target - ee[0], axis=-1)
        carry = R.reward_carry_init(d_et0, jnp.min(dists[0], axis=-1), p)

        def body(c, xs):
            e, d, m, r, col = xs
            total, c2, terms = fn(R.RewardInput(e, target, obstacles, d, m, r, col, c), p)
            return c2, (total, terms, c2.active, c2.approach.count, c2.avoid.count)

        xs = (ee[1:], dists[1:], motion, reached, collided)
        return lax.scan(body, carry, xs)

    return jax.jit(run)


SCAN_VARIANTS = {name: _scan_variant(name) for name in NAMES}


def make_trajectory(seed):
    rng = np.random.default_rng(seed)
    ee = rng.uniform(-1.0, 1.0, (STEPS + 1, B, 3))
    still = rng.random((STEPS + 1, B)) < 0.2  # some steps without motion (ties: 0 nodes)
    # Not the first step: its tie would be between the reset D_ET (computed here, by
    # jnp.linalg.norm) and the library's own norm, which may differ by an ulp.
    still[1] = False
    for k in range(1, STEPS + 1):
        ee[k][still[k]] = ee[k - 1][still[k]]
    ee = ee.astype(np.float32)
    target = rng.uniform(-1.0, 1.0, (B, 3)).astype(np.float32)
    target[0] = ee[0, 0]  # E = T at the start of one episode
    obstacles = rng.uniform(-1.0, 1.0, (B, K, 3)).astype(np.float32)
    dists = rng.uniform(-0.05, 0.6, (STEPS + 1, B, K)).astype(np.float32)
    repeat = rng.random((STEPS + 1, B)) < 0.2
    for k in range(1, STEPS + 1):
        dists[k][repeat[k]] = dists[k - 1][repeat[k]]
    motion = (ee[1:] - ee[:-1]).astype(np.float32)
    reached = rng.random((STEPS, B)) < 0.15
    collided = rng.random((STEPS, B)) < 0.15
    return ee, target, obstacles, dists, motion, reached, collided


def _ref_episode(name, ee, target, obstacles, dists, motion, reached, collided, b, rp):
    d_et0 = np.linalg.norm(f64(target[b]) - f64(ee[0, b]))
    carry = ref.Carry(d_et0, ref.nearest(dists[0, b]), rp)
    out = []
    for k in range(STEPS):
        total, carry, terms = ref.step(name, ee[k + 1, b], target[b], obstacles[b], dists[k + 1, b],
                                       motion[k, b], reached[k, b], collided[k, b], carry, rp)
        out.append((total, terms, carry.active, carry.approach.count, carry.avoid.count))
    return out


def _near_tie(ee, target, b):
    """A D_ET stream whose consecutive values differ by less than float32 can resolve."""
    d = np.linalg.norm(f64(target[b]) - f64(ee[:, b]), axis=-1)
    diff = np.abs(np.diff(d))
    return bool(np.any((diff > 0) & (diff < 1e-5 * (1 + d[1:]))))


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=8, phases=(Phase.explicit, Phase.reuse, Phase.generate), **SETTINGS)
@given(seed=st.integers(0, 2**32 - 1), p=params_st(n=NSEQ))
def test_registry_matches_reference(name, seed, p):
    rp = ref_params(p)
    traj = make_trajectory(seed)
    ee, target, obstacles, dists, motion, reached, collided = traj
    final, (total, terms, active, app_count, avo_count) = SCAN_VARIANTS[name](*map(jnp.asarray, traj), p)
    assert set(terms) == set(R.reward_terms(name))
    # On the host once: indexing a device array element by element dispatches an op each time.
    total, active, app_count, avo_count = map(np.asarray, (total, active, app_count, avo_count))
    terms = {key: np.asarray(value) for key, value in terms.items()}
    for b in range(B):
        if _near_tie(ee, target, b):
            continue
        episode = _ref_episode(name, *traj, b, rp)
        for k, (r_total, r_terms, r_active, r_app, r_avo) in enumerate(episode):
            assert set(r_terms) == set(terms)
            assert int(active[k, b]) == r_active
            if name in ("subtask", "sa"):
                assert int(app_count[k, b]) == r_app and int(avo_count[k, b]) == r_avo
            else:  # sequences untouched by the other variants
                assert int(app_count[k, b]) == 0 and int(avo_count[k, b]) == 0
            args = (ee[k + 1, b][None], target[b][None], obstacles[b][None], dists[k + 1, b][None],
                    motion[k, b][None])
            tol = {"sparse": 0.0, "approach": 1e-5, "avoid": 1e-5, "subtask": 1e-5,
                   "lambda_location": 1e-5, "lambda_orientation": 1e-5}
            if "orientation" in r_terms:
                tol["orientation"] = _ref_orientation_and_tol(*args, rp)[1][0]
            if "position" in r_terms:
                d_et = np.linalg.norm(f64(target[b]) - f64(ee[k + 1, b]))
                tol["position"] = position_atol(dists[k + 1, b], d_et, rp) + 1e-5 * abs(r_terms["position"])
            if "azimuth" in r_terms:
                tol["azimuth"] = _ref_azimuth_and_tol(*args, rp)[1][0] + 1e-5
            for key, r_val in r_terms.items():
                got = float(terms[key][k, b])
                assert abs(got - r_val) <= tol[key] + 1e-6 * abs(r_val), (name, key, k, b, got, r_val)
            # total = sparse + the variant's dense term(s)
            dense = [key for key in ("position", "orientation", "azimuth", "subtask") if key in r_terms]
            if "azimuth" in dense:
                dense.remove("position")
                dense.remove("orientation")
            expect = r_terms["sparse"] + sum(r_terms[key] for key in dense)
            assert expect == pytest.approx(r_total, abs=1e-12)
            ttol = sum(tol[key] for key in dense) + 1e-5 * (1 + abs(r_total))
            assert abs(float(total[k, b]) - r_total) <= ttol, (name, k, b, float(total[k, b]), r_total)
            # the total is the sum of the reported terms
            got_sum = float(terms["sparse"][k, b]) + sum(float(terms[key][k, b]) for key in dense)
            assert float(total[k, b]) == pytest.approx(got_sum, abs=1e-4)


def test_reward_terms_and_lookup():
    assert set(R.REWARDS) == set(NAMES) | set(R.PBRS_REWARDS)
    expected_terms = {
        "sparse": {"sparse"},
        "position": {"sparse", "position"},
        "orientation": {"sparse", "orientation"},
        "azimuth": {"sparse", "position", "orientation", "lambda_location", "lambda_orientation", "azimuth"},
        "subtask": {"sparse", "approach", "avoid", "subtask"},
    }
    expected_terms["sa"] = expected_terms["azimuth"] | expected_terms["subtask"]
    for name in NAMES:
        assert set(R.reward_terms(name)) == expected_terms[name]
        assert R.get_reward(name) is R.REWARDS[name]
        assert R.get_reward(name.upper()) is R.REWARDS[name]
    with pytest.raises(ValueError) as info:
        R.get_reward("nope")
    for name in NAMES:
        assert repr(name) in str(info.value) or name in str(info.value)
    with pytest.raises(ValueError):
        R.reward_terms("nope")


# ============================================================ finiteness at adversarial inputs
def adversarial_batch():
    big, tiny = 1e15, 1e-20
    rows = [
        # (E, T, [O1, O2], [d1, d2], c)
        ([0, 0, 0], [0, 0, 0], [[0, 0, 0], [0, 0, 0]], [0.0, 0.0], [0, 0, 0]),  # E = T = O, still
        ([0, 0, 0], [0, 0, 0], [[0, 0, 0], [1, 0, 0]], [-0.5, 0.0], [0.1, 0, 0]),  # E = T = O1
        ([1, 2, 3], [1, 2, 3], [[0, 0, 0], [5, 5, 5]], [0.3, 1.0], [0, 0.1, 0]),  # E = T
        ([1, 2, 3], [0, 0, 0], [[1, 2, 3], [1, 2, 3]], [0.0, 0.0], [0, 0.1, 0]),  # E = O1 = O2
        ([0, 0, 0], [1, 0, 0], [[0, -1, 0], [0, 1, 0]], [0.5, 0.5], [0, 1e-7, 0]),  # tiny motion
        ([0, 0, 0], [1, 0, 0], [[-1, 0, 0], [0, 0, 0]], [1.0, 0.05], [1, 0, 0]),  # at d_w
        ([0, 0, 0], [1, 0, 0], [[-1, 0, 0], [0, 0, 0]], [1.0, 0.15], [1, 0, 0]),  # at d_m
        ([big, big, big], [-big, 0, big], [[big, -big, 0], [0, 0, 0]], [big, big], [big, 0, 0]),  # huge
        ([tiny, 0, 0], [0, tiny, 0], [[0, 0, tiny], [-tiny, 0, 0]], [tiny, -tiny], [tiny, tiny, 0]),  # tiny
        ([0, 0, 0], [tiny, 0, 0], [[0, 0, 0], [0, 0, 0]], [0.0, 0.0], [1, 1, 1]),  # E ~ T, E = O
        ([0, 0, 0], [1e3, 0, 0], [[-1e4, 0, 0], [-1e4, 0, 0]], [1e4, 1e4], [0.1, 0, 0]),  # tiny b
        ([0, 0, 0], [1e-3, 0, 0], [[-1e-3, 0, 0], [0, 0, 1e-3]], [1e-9, 1e-9], [-1e-3, 0, 0]),  # all close
    ]
    cols = list(zip(*rows))
    e, t, o, d, c = (np.asarray(x, np.float32) for x in cols)
    n = len(rows)
    reached = np.arange(n) % 2 == 0
    collided = np.arange(n) % 3 == 0
    return e, t, o, d, c, reached, collided


def _total_of(name):
    fn = R.get_reward(name)

    def total(e, t, o, d, c, reached, collided, p):
        carry = R.reward_carry_init(jnp.linalg.norm(t - e, axis=-1), jnp.min(d, axis=-1), p)
        out, c2, terms = fn(R.RewardInput(e, t, o, d, c, reached, collided, carry), p)
        out2, _, terms2 = fn(R.RewardInput(e + c, t, o, d * 0.5, c, reached, collided, c2), p)
        return jnp.sum(out + out2), (out, out2, terms, terms2)

    return total


GRADS = {name: jax.jit(jax.grad(_total_of(name), argnums=(0, 1, 2, 3, 4), has_aux=True)) for name in NAMES}


@pytest.mark.parametrize("name", NAMES)
def test_adversarial_inputs_finite_values_and_grads(name):
    e, t, o, d, c, reached, collided = adversarial_batch()
    grads, (out, out2, terms, terms2) = GRADS[name](*map(jnp.asarray, (e, t, o, d, c, reached, collided)), P())
    for x in (out, out2, *terms.values(), *terms2.values()):
        assert np.all(np.isfinite(np.asarray(x))), (name, x)
    for g in grads:
        assert np.all(np.isfinite(np.asarray(g))), (name, g)
    # the components on their own, and their gradients
    args = tuple(map(jnp.asarray, (e, t, o, d, c)))
    for f in (R.orientation_reward, R.azimuth_reward):
        assert np.all(np.isfinite(np.asarray(f(*args, P()))))
    assert np.all(np.isfinite(np.asarray(R.position_reward(args[3], jnp.linalg.norm(args[1] - args[0], axis=-1), P()))))
    # orientation stays in [tau - pi, tau]
    r_o = np.asarray(R.orientation_reward(*args, P()))
    assert np.all(r_o <= 0.785 + 1e-6) and np.all(r_o >= 0.785 - math.pi - 1e-6)


def test_adversarial_orientation_gradient_finite():
    e, t, o, d, c, *_ = adversarial_batch()
    g = jax.jit(jax.grad(lambda *a: jnp.sum(R.orientation_reward(*a, P())), argnums=(0, 1, 2, 3, 4)))
    for x in g(*map(jnp.asarray, (e, t, o, d, c))):
        assert np.all(np.isfinite(np.asarray(x)))


# ============================================================ parameters
@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(sequence_length=0), "sequence_length"),
        (dict(sequence_length=-3), "sequence_length"),
        (dict(danger_radius=0.15), "danger_radius"),  # d_w = d_m
        (dict(danger_radius=0.2), "danger_radius"),  # d_w > d_m
        (dict(danger_radius=-0.01), "danger_radius"),
        (dict(warning_radius=-0.1), "warning_radius"),
        (dict(obstacle_sigma=-1.0), "obstacle_sigma"),
        (dict(obstacle_sigma=0.0), "obstacle_sigma"),
        (dict(switch_hysteresis=-0.01), "switch_hysteresis"),
        (dict(switch_radius=-0.1), "switch_radius"),
        (dict(obstacle_sigma="abc"), "obstacle_sigma"),
        (dict(triplet_margin="x"), "triplet_margin"),
        (dict(goal_bonus=float("nan")), "goal_bonus"),
    ],
)
def test_params_validation(kwargs, field):
    with pytest.raises(ValueError, match=field):
        R.RewardParams(**kwargs)
    with pytest.raises(ValueError, match=field):
        P().replace(**kwargs)


def test_params_defaults_are_the_papers():
    p = R.RewardParams()
    assert (p.triplet_margin, p.obstacle_sigma, p.orientation_tau, p.subtask_max) == (0.095, 1.0, 0.785, 5.0)
    assert p.charge_target == 2 * p.charge_obstacle
    assert p.sequence_length == 9 and p.switch_hysteresis == 0.0
    assert p.danger_radius < p.warning_radius


_VMAP_SIGMA = jax.jit(
    jax.vmap(lambda s, d, t: R.position_reward(d, t, R.RewardParams(obstacle_sigma=s)), in_axes=(0, None, None))
)


def test_vmap_over_batched_params_field():
    sigmas = np.asarray([0.25, 0.5, 1.0, 2.0], np.float32)
    d, t = jnp.asarray([0.5, 1.0], jnp.float32), jnp.float32(0.3)
    got = np.asarray(_VMAP_SIGMA(jnp.asarray(sigmas), d, t))
    want = [ref.position([0.5, 1.0], 0.3, ref.make_params(obstacle_sigma=float(s))) for s in sigmas]
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    assert len(set(np.round(got, 5))) == 4  # sigma matters
    # a RewardParams whose field is an array, vmapped as a pytree over every variant
    pb = R.RewardParams(obstacle_sigma=jnp.asarray(sigmas))
    pb = jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x, jnp.float32), (4,)), pb)
    e, t, o, dd, c, reached, collided = adversarial_batch()
    x = tuple(jnp.asarray(a[6]) for a in (e, t, o, dd, c, reached, collided))
    for name in ("position", "azimuth", "sa"):
        fn = R.get_reward(name)

        def one(p, x=x, fn=fn):
            carry = R.reward_carry_init(jnp.linalg.norm(x[1] - x[0]), jnp.min(x[3]), p)
            return fn(R.RewardInput(*x, carry), p)[0]

        got = np.asarray(jax.vmap(one)(pb))
        want = [float(one(R.RewardParams(obstacle_sigma=float(s)))) for s in sigmas]
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


# ============================================================ no recompiles
def test_jitted_reward_compiles_once():
    traces = []

    def counted(x, p):
        traces.append(1)
        return R.get_reward("sa")(x, p)

    f = jax.jit(counted)
    e, t, o, d, c, reached, collided = (jnp.asarray(a[:4]) for a in adversarial_batch())

    def inp(scale):
        carry = R.reward_carry_init(jnp.linalg.norm(t - e, axis=-1), jnp.min(d, axis=-1), R.RewardParams())
        return R.RewardInput(e * scale, t, o, d * scale, c, reached, collided, carry)

    out1 = f(inp(1.0), R.RewardParams())
    out2 = f(inp(2.0), R.RewardParams(obstacle_sigma=0.5, triplet_margin=0.2, subtask_max=3.0))
    jax.block_until_ready((out1, out2))
    assert len(traces) == 1
    assert f._cache_size() == 1
    assert not np.allclose(np.asarray(out1[0]), np.asarray(out2[0]))
    # the module-level jitted functions, called with new values, did not retrace either
    before = j_position._cache_size()
    j_position(jnp.asarray([0.1, 0.2], jnp.float32), jnp.float32(0.3), R.RewardParams())
    j_position(jnp.asarray([0.7, 0.9], jnp.float32), jnp.float32(0.1), R.RewardParams(obstacle_sigma=2.0))
    assert j_position._cache_size() <= before + 1


@pytest.mark.parametrize("n", [31, 32, 33, 70, 200])
def test_packed_ring_across_word_boundaries(n):
    """Sequences longer than one 32-bit word: rewards, count and unpacked bits equal brute
    force over 3 n + 5 steps (the ring wraps across several words)."""
    rng = np.random.default_rng(n)
    stream = rng.uniform(0.0, 1.0, 3 * n + 5).astype(np.float32)
    p = P(sequence_length=n)
    all_bits = ref.brute_force_bits(stream, np.float32(2.0))

    def body(s, d):
        s = R.discipline_update(s, d)
        return s, (s.count, s.filled, R.target_approaching_reward(s, p), R.obstacle_avoidance_reward(s, p))

    final, (count, filled, r10, r11) = jax.jit(lambda st, xs: jax.lax.scan(body, st, xs))(
        R.discipline_init(n, jnp.float32(2.0)), jnp.asarray(stream))
    count, filled, r10, r11 = map(np.asarray, (count, filled, r10, r11))
    assert final.words.shape == (-(-n // 32),) and final.words.dtype == jnp.uint32
    for k in range(1, len(stream) + 1):
        P_, m = ref.brute_force_pm(all_bits[:k], n)
        assert (int(count[k - 1]), int(filled[k - 1])) == (P_, m)
        assert float(r10[k - 1]) == pytest.approx(ref.approach_value(P_, m, ref_params(p)), abs=1e-5)
        assert float(r11[k - 1]) == pytest.approx(ref.avoid_value(P_, m, ref_params(p)), abs=1e-5)
    bits = np.asarray(final.bits)
    idx = int(final.index)
    newest_first = [bits[(idx - 1 - j) % n] for j in range(n)]
    assert newest_first == list(all_bits[::-1][:n])


# ------------------------------------------------------------ potential-based forms


def _pbrs_episode(name, seed, steps, end_terminal, params):
    """Discounted shaping summed over a random 2-obstacle episode, and its two ends."""
    rng = np.random.default_rng(seed)
    target = jnp.asarray(rng.uniform(-0.5, 0.5, 3), jnp.float32)
    centres = jnp.asarray(rng.uniform(-0.5, 0.5, (2, 3)), jnp.float32)
    ee = jnp.asarray(rng.uniform(-0.5, 0.5, 3), jnp.float32)

    def dists(e):
        return jnp.linalg.norm(e - centres, axis=-1) - 0.05

    d0 = dists(ee)
    carry = R.reward_carry_init(jnp.linalg.norm(target - ee), jnp.min(d0), params)
    phi0 = (R.azimuth_potential(jnp.linalg.norm(target - ee), jnp.maximum(jnp.min(d0), 0.0), params)
            * (name != "subtask_pbrs") + R.subtask_potential(carry, params) * (name != "azimuth_pbrs"))
    step = jax.jit(R.get_reward(name))
    total = 0.0
    for t in range(steps):
        new = ee + jnp.asarray(rng.normal(0, 0.03, 3), jnp.float32)
        terminal = end_terminal and t == steps - 1
        x = R.RewardInput(new, target, centres, dists(new), new - ee, jnp.array(terminal),
                          jnp.array(False), carry)
        _, carry, terms = step(x, params)
        total += params.shaping_discount ** t * float(terms["shaping"])
        ee = new
    phi_t = 0.0 if end_terminal else float(terms["potential"])
    return total, float(phi0), phi_t


@settings(max_examples=20, deadline=None)
@given(name=st.sampled_from(R.PBRS_REWARDS), seed=st.integers(0, 2**31 - 1),
       steps=st.integers(1, 12), end_terminal=st.booleans(),
       gamma=st.sampled_from([0.9, 0.97, 1.0]))
def test_potential_based_shaping_telescopes_over_any_episode(name, seed, steps, end_terminal, gamma):
    p = R.RewardParams(shaping_discount=gamma, sequence_length=3, length_scale=0.4)
    total, phi0, phi_t = _pbrs_episode(name, seed, steps, end_terminal, p)
    want = gamma ** steps * phi_t - phi0
    assert total == pytest.approx(want, rel=1e-4, abs=1e-3 * (1 + abs(phi0)))


def test_potential_based_variants_pay_the_sparse_terms_and_no_more_on_a_constant_state():
    # Standing still at a fixed state with gamma = 1: the shaping is exactly 0 each step
    # (the sequences' payment still moves as they fill, so use the azimuth form).
    p = R.RewardParams(shaping_discount=1.0)
    e = jnp.array([0.1, 0.0, 0.3])
    t, o = jnp.array([0.4, 0.1, 0.3]), jnp.array([[0.2, 0.3, 0.3]])
    d = jnp.linalg.norm(e - o, axis=-1) - 0.05
    carry = R.reward_carry_init(jnp.linalg.norm(t - e), jnp.min(d), p)
    x = R.RewardInput(e, t, o, d, jnp.zeros(3), jnp.array(False), jnp.array(False), carry)
    total, _, terms = R.get_reward("azimuth_pbrs")(x, p)
    assert float(terms["shaping"]) == pytest.approx(0.0, abs=1e-6) and float(total) == pytest.approx(0.0, abs=1e-6)
    # Reaching pays the goal bonus, plus F with Phi(terminal) = 0: -Phi(s).
    reached = x._replace(reached=jnp.array(True))
    total, _, terms = R.get_reward("azimuth_pbrs")(reached, p)
    phi = R.azimuth_potential(jnp.linalg.norm(t - e), jnp.min(d), p)
    assert float(total) == pytest.approx(p.goal_bonus - float(phi), rel=1e-6)
    assert R.reward_terms("sa_pbrs") == ("sparse", "potential", "shaping")
    with pytest.raises(ValueError, match=r"shaping_discount must be in \(0, 1\]"):
        R.RewardParams(shaping_discount=1.5)
