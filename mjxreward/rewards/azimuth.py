"""The azimuth reward of Xie et al. (2019), eqs. 1-9: position term (Gaussian obstacle
field + triplet term), orientation term (Coulomb-law desired direction), zone weights.

Pure ``jnp``; shapes ``(...)`` are any batch shape, ``K`` the number of obstacles.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from mjxreward.rewards.params import Array, RewardParams, safe_norm, unit_vector

# ---------------------------------------------------------- eqs. 1-3: position reward


def position_reward(obstacle_distances: Array, target_distance: Array, params: RewardParams):
    """Position reward R_location, eqs. 1-3.

    ``f_obstacle = -(1/sqrt(2 pi)) exp(-D_EO^2 / (2 sigma^2))`` summed over obstacles,
    plus the triplet term ``max(0, D_EO^2 - D_ET^2 - alpha)`` on the nearest obstacle,
    with both distances in units of ``params.length_scale`` (1 m: the printed equations).

    Args:
      obstacle_distances: (..., K) surface distances D_EO, m (negative values are
        clipped to 0: touching).
      target_distance: (...) D_ET, m.
      params: the reward parameters.

    Returns:
      (...) R_location.

    >>> import jax.numpy as jnp
    >>> float(position_reward(jnp.array([0.0]), jnp.array(0.0), RewardParams()))
    -0.398942...
    >>> # D_EO = 0.6 m, D_ET = 0.2 m at l = 0.4 m: -exp(-1.125)/sqrt(2 pi) + (2.25 - 0.25 - 0.095)
    >>> round(float(position_reward(jnp.array([0.6]), jnp.array(0.2), RewardParams(length_scale=0.4))), 5)
    1.77548
    """
    ell = params.length_scale
    d = jnp.maximum(jnp.asarray(obstacle_distances), 0.0) / ell
    d_et = jnp.asarray(target_distance) / ell
    sigma = params.obstacle_sigma
    f_obstacle = -jnp.sum(jnp.exp(-(d * d) / (2.0 * sigma * sigma)), axis=-1) / math.sqrt(
        2.0 * math.pi
    )
    nearest = jnp.min(d, axis=-1)
    f_triplet = jnp.maximum(0.0, nearest * nearest - d_et * d_et - params.triplet_margin)
    return f_obstacle + f_triplet


# ------------------------------------------------------- eqs. 4-7: orientation reward


def desired_direction(ee_pos, target_pos, obstacle_pos, obstacle_distances, params):
    """Coulomb field b = a + sum_k r_k of eqs. 4-5 at the end effector.

    Args:
      ee_pos: (..., 3) E. target_pos: (..., 3) T. obstacle_pos: (..., K, 3) obstacle
      centres O_k. obstacle_distances: (..., K) surface distances D_EO, m.
      params: the reward parameters.

    Returns:
      (..., 3) the field b (attraction to T plus repulsion from each O_k).
    """
    e = jnp.asarray(ee_pos)
    to_target = jnp.asarray(target_pos) - e
    d_et = safe_norm(to_target)
    floor = params.eps_distance
    attract = (params.charge_ee * params.charge_target / jnp.maximum(d_et, floor) ** 2)[
        ..., None
    ] * unit_vector(to_target, d_et)
    away = e[..., None, :] - jnp.asarray(obstacle_pos)  # (..., K, 3), from O to E
    d_eo = jnp.maximum(jnp.asarray(obstacle_distances), floor)
    repel = (params.charge_ee * params.charge_obstacle / d_eo**2)[..., None] * unit_vector(
        away, safe_norm(away)
    )
    return attract + jnp.sum(repel, axis=-2)


def motion_angle(b: Array, c: Array, params: RewardParams) -> Array:
    """Angle phi between the desired direction b and the motion c, eq. 6, rad.

    ``phi = arccos(clip(b.c / max(|b||c|, eps), -1, 1))``, and pi/2 when |c| < eps.
    Computed as ``atan2(|b x c|, b.c)`` where |b||c| >= eps (same value, accurate near
    0 and pi, finite gradients).

    Args:
      b: (..., 3) desired direction. c: (..., 3) end-effector motion, m.
      params: the reward parameters.

    Returns:
      (...) phi in [0, pi].
    """
    b = jnp.asarray(b)
    c = jnp.asarray(c)
    eps = params.eps
    dot = jnp.sum(b * c, axis=-1)
    nb, nc = safe_norm(b), safe_norm(c)
    scale = nb * nc
    regular = scale >= eps
    phi_regular = jnp.arctan2(safe_norm(jnp.cross(b, c)), jnp.where(regular, dot, 1.0))
    # |b||c| < eps: the spec divides by eps instead; |cos| < 1 here, so arccos is smooth.
    cos_small = jnp.clip(jnp.where(regular, 0.0, dot) / eps, -1.0, 1.0)
    phi = jnp.where(regular, phi_regular, jnp.arccos(cos_small))
    return jnp.where(nc < eps, 0.5 * math.pi, phi)


def orientation_reward(ee_pos, target_pos, obstacle_pos, obstacle_distances, motion, params):
    """Orientation reward R_orientation = tau - phi, eqs. 4-7 (Coulomb's law).

    Args:
      ee_pos: (..., 3) end-effector position E, m.
      target_pos: (..., 3) target T, m.
      obstacle_pos: (..., K, 3) obstacle centres, m.
      obstacle_distances: (..., K) surface distances D_EO, m.
      motion: (..., 3) end-effector displacement over the last control step, m.
      params: the reward parameters.

    Returns:
      (...) R_orientation, in [tau - pi, tau].

    >>> import jax.numpy as jnp
    >>> p = RewardParams()
    >>> e, t = jnp.zeros(3), jnp.array([1.0, 0, 0])
    >>> o, d = jnp.array([[0.0, 5, 0]]), jnp.array([4.9])
    >>> round(float(orientation_reward(e, t, o, d, jnp.array([0.01, 0, 0]), p)), 3)
    0.764
    """
    b = desired_direction(ee_pos, target_pos, obstacle_pos, obstacle_distances, params)
    return params.orientation_tau - motion_angle(b, motion, params)


# ------------------------------------------------------------ eqs. 8-9: azimuth reward


def azimuth_weights(nearest_obstacle_distance: Array, params: RewardParams):
    """Zone weights (lambda_location, lambda_orientation) of eq. 8.

    Danger (D < d_w): (0, 1); warning (d_w <= D < d_m): linear blend; safety
    (D >= d_m): (1, 0). Continuous at both radii.

    Args:
      nearest_obstacle_distance: (...) surface distance to the nearest obstacle, m.
      params: the reward parameters.

    Returns:
      A pair of (...) arrays that sum to 1.

    >>> import jax.numpy as jnp
    >>> p = RewardParams(danger_radius=0.05, warning_radius=0.15)
    >>> lam_l, lam_o = azimuth_weights(jnp.array(0.1), p)  # (0.1 - 0.05) / 0.1
    >>> round(float(lam_l), 6), round(float(lam_o), 6)
    (0.5, 0.5)
    """
    d = jnp.asarray(nearest_obstacle_distance)
    dw, dm = params.danger_radius, params.warning_radius
    lam_loc = jnp.clip((d - dw) / (dm - dw), 0.0, 1.0)
    return lam_loc, 1.0 - lam_loc


def azimuth_reward(ee_pos, target_pos, obstacle_pos, obstacle_distances, motion, params):
    """Azimuth reward, eq. 9: lambda_location R_location + lambda_orientation R_orientation.

    The zone is set by the nearest obstacle; arguments as in :func:`orientation_reward`.

    Returns:
      (...) R_azimuth.

    >>> import jax.numpy as jnp
    >>> p = RewardParams()
    >>> e, t = jnp.zeros(3), jnp.array([0.3, 0, 0])
    >>> o, d = jnp.array([[0.0, 2, 0]]), jnp.array([1.9])  # safety zone: R_location
    >>> float(azimuth_reward(e, t, o, d, jnp.zeros(3), p)) == float(
    ...     position_reward(d, jnp.array(0.3), p))
    True
    """
    d_et = safe_norm(jnp.asarray(target_pos) - jnp.asarray(ee_pos))
    r_loc = position_reward(obstacle_distances, d_et, params)
    r_ori = orientation_reward(ee_pos, target_pos, obstacle_pos, obstacle_distances, motion, params)
    lam_loc, lam_ori = azimuth_weights(jnp.min(jnp.asarray(obstacle_distances), axis=-1), params)
    return lam_loc * r_loc + lam_ori * r_ori
