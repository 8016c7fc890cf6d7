"""Potential-based forms of the paper's dense terms (Ng, Harada & Russell, 1999).

A shaping term ``F = gamma * Phi(s') - Phi(s)`` added to the sparse reward leaves the
optimal policy of the sparse task unchanged, whatever ``Phi`` is, as long as ``gamma`` is
the learner's discount and a terminal state has ``Phi = 0``. Over an episode of T steps
the discounted shaping telescopes to ``gamma^T Phi(s_T) - Phi(s_0)``: a fixed amount for
a given start and end, which no policy can farm. The paper's dense terms pay per step
instead, so a policy that stays where they pay well (near the target, not at it) can
collect more than the goal bonus: the "parking" of docs/results.md.

The potentials are built from the paper's terms, as functions of the state alone:

* ``location_potential``: the position term of eqs. 1-2 (Gaussian obstacle field and
  triplet term), on the nearest obstacle;
* ``coulomb_potential``: the potential whose gradient is the Coulomb field ``b`` of eqs.
  4-5 that the orientation term asks the motion to follow, ``Q_E Q_T / D_ET - Q_E Q_O /
  D_EO`` (distances in units of ``length_scale``, floored at ``eps_distance``): moving
  along ``b`` raises it, as the orientation term rewards;
* ``azimuth_potential``: the two blended by the zone weights of eq. 8;
* ``subtask_potential``: eqs. 10-11's payment for the active discipline sequence, a
  function of the episode's reward carry (the sequences are part of the env state, so
  shaping on them keeps the guarantee for the state the policy sees).

The previous state's distances come from the reward carry (each discipline sequence keeps
the last distance it watched), so the forms need no state of their own. Pure ``jnp``.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from mjxreward.rewards.azimuth import azimuth_weights
from mjxreward.rewards.params import AVOID, Array, RewardParams
from mjxreward.rewards.subtask import (RewardCarry, obstacle_avoidance_reward,
                                       target_approaching_reward)


def location_potential(target_distance, nearest_obstacle_distance, params: RewardParams) -> Array:
    """Eqs. 1-2 on the nearest obstacle: ``-exp(-d^2 / 2 sigma^2) / sqrt(2 pi) + max(0,
    d^2 - D_ET^2 - alpha)``, distances in units of ``length_scale``.

    Args:
      target_distance: (...) D_ET, m.
      nearest_obstacle_distance: (...) the nearest D_EO, m (clipped at 0).
      params: the reward parameters.

    >>> import jax.numpy as jnp
    >>> round(float(location_potential(jnp.array(0.2), jnp.array(0.6), RewardParams(length_scale=0.4))), 5)
    1.77548
    """
    ell, sigma = params.length_scale, params.obstacle_sigma
    d = jnp.maximum(jnp.asarray(nearest_obstacle_distance), 0.0) / ell
    d_et = jnp.asarray(target_distance) / ell
    gauss = -jnp.exp(-(d * d) / (2.0 * sigma * sigma)) / math.sqrt(2.0 * math.pi)
    return gauss + jnp.maximum(0.0, d * d - d_et * d_et - params.triplet_margin)


def coulomb_potential(target_distance, nearest_obstacle_distance, params: RewardParams) -> Array:
    """``Q_E Q_T / D_ET - Q_E Q_O / D_EO``, distances over ``length_scale`` and floored at
    ``eps_distance``: its gradient in E points along the field b of eqs. 4-5.

    >>> import jax.numpy as jnp
    >>> float(coulomb_potential(jnp.array(0.5), jnp.array(1.0), RewardParams()))  # 2 / 0.5 - 1 / 1
    3.0
    """
    ell, floor = params.length_scale, params.eps_distance
    d_et = jnp.maximum(jnp.asarray(target_distance), floor) / ell
    d_eo = jnp.maximum(jnp.asarray(nearest_obstacle_distance), floor) / ell
    q = params.charge_ee
    return q * params.charge_target / d_et - q * params.charge_obstacle / d_eo


def azimuth_potential(target_distance, nearest_obstacle_distance, params: RewardParams) -> Array:
    """``lambda_location * location_potential + lambda_orientation * coulomb_potential``,
    with the zone weights of eq. 8 at the nearest obstacle."""
    lam_l, lam_o = azimuth_weights(nearest_obstacle_distance, params)
    return (lam_l * location_potential(target_distance, nearest_obstacle_distance, params)
            + lam_o * coulomb_potential(target_distance, nearest_obstacle_distance, params))


def subtask_potential(carry: RewardCarry, params: RewardParams) -> Array:
    """Eq. 10's (approach) or eq. 11's (avoid) payment for the carry's active sequence."""
    return jnp.where(carry.active == AVOID, obstacle_avoidance_reward(carry.avoid, params),
                     target_approaching_reward(carry.approach, params))


def shaping(phi, phi_next, terminal, discount) -> Array:
    """``F = discount * Phi(s') - Phi(s)``, with ``Phi(s') = 0`` when ``s'`` is terminal.

    >>> import jax.numpy as jnp
    >>> float(shaping(1.0, 2.0, jnp.array(False), 0.5)), float(shaping(1.0, 2.0, jnp.array(True), 0.5))
    (0.0, -1.0)
    """
    return discount * jnp.where(terminal, 0.0, phi_next) - phi
