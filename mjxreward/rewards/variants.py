"""The sparse baseline, the paper's six reward variants and their potential-based forms
(:data:`REWARDS`).

Each variant is ``fn(RewardInput, RewardParams) -> (total, new_carry, terms)``.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax.numpy as jnp

from mjxreward.rewards.azimuth import azimuth_weights, orientation_reward, position_reward
from mjxreward.rewards.params import AVOID, Array, RewardParams, safe_norm
from mjxreward.rewards.shaping import azimuth_potential, shaping, subtask_potential
from mjxreward.rewards.subtask import (RewardCarry, discipline_update, obstacle_avoidance_reward,
                                       subtask_update, target_approaching_reward)

def sparse_reward(reached, collided, params: RewardParams) -> Array:
    """The paper's baseline: +goal_bonus on reaching, -collision_penalty on contact.

    Args:
      reached: (...) bool, D_ET < goal_tolerance this step.
      collided: (...) bool, any arm contact with an obstacle or the floor this step.
      params: the reward parameters.

    Returns:
      (...) the sparse reward.

    >>> import jax.numpy as jnp
    >>> float(sparse_reward(jnp.array(True), jnp.array(False), RewardParams()))
    500.0
    """
    reached = jnp.asarray(reached, jnp.float32)
    collided = jnp.asarray(collided, jnp.float32)
    return params.goal_bonus * reached - params.collision_penalty * collided


# ------------------------------------------------------------- the named variants


class RewardInput(NamedTuple):
    """Everything one control step's reward needs (a pytree; batch dims lead).

    Attributes:
      ee_pos: (..., 3) end effector E after the step, m.
      target_pos: (..., 3) target T, m.
      obstacle_pos: (..., K, 3) obstacle centres, m.
      obstacle_distances: (..., K) surface distances D_EO after the step, m.
      motion: (..., 3) E(t) - E(t-1), m.
      reached: (...) bool, the target was reached this step.
      collided: (...) bool, a contact happened this step.
      carry: the :class:`RewardCarry` from the previous step (or the reset).
    """

    ee_pos: Array
    target_pos: Array
    obstacle_pos: Array
    obstacle_distances: Array
    motion: Array
    reached: Array
    collided: Array
    carry: RewardCarry


def _sparse_terms(x: RewardInput, params):
    return {"sparse": sparse_reward(x.reached, x.collided, params)}


def _advance_subtask(x: RewardInput, params, update_sequences: bool):
    """New active subtask, and (optionally) both sequences advanced one step."""
    d_eo = jnp.maximum(jnp.min(x.obstacle_distances, axis=-1), 0.0)  # D_EO is clipped at 0 (spec)
    active = subtask_update(x.carry.active, d_eo, params)
    if not update_sequences:
        return RewardCarry(active, x.carry.approach, x.carry.avoid)
    d_et = safe_norm(x.target_pos - x.ee_pos)
    approach = discipline_update(x.carry.approach, d_et)
    avoid = discipline_update(x.carry.avoid, d_eo)
    return RewardCarry(active, approach, avoid)


def _dense_terms(x: RewardInput, params, position: bool, orientation: bool, azimuth: bool):
    terms = {}
    d_et = safe_norm(x.target_pos - x.ee_pos)
    if position or azimuth:
        terms["position"] = position_reward(x.obstacle_distances, d_et, params)
    if orientation or azimuth:
        terms["orientation"] = orientation_reward(
            x.ee_pos, x.target_pos, x.obstacle_pos, x.obstacle_distances, x.motion, params
        )
    if azimuth:
        lam_l, lam_o = azimuth_weights(jnp.min(x.obstacle_distances, axis=-1), params)
        terms["lambda_location"] = lam_l
        terms["lambda_orientation"] = lam_o
        terms["azimuth"] = lam_l * terms["position"] + lam_o * terms["orientation"]
    return terms


def _make_variant(name: str, position=False, orientation=False, azimuth=False, subtask=False):
    def reward_fn(x: RewardInput, params: RewardParams):
        terms = _sparse_terms(x, params)
        terms.update(_dense_terms(x, params, position, orientation, azimuth))
        carry = _advance_subtask(x, params, update_sequences=subtask)
        total = terms["sparse"]
        if azimuth:
            total = total + terms["azimuth"]
        elif position:
            total = total + terms["position"]
        elif orientation:
            total = total + terms["orientation"]
        if subtask:
            terms["approach"] = target_approaching_reward(carry.approach, params)
            terms["avoid"] = obstacle_avoidance_reward(carry.avoid, params)
            terms["subtask"] = jnp.where(carry.active == AVOID, terms["avoid"], terms["approach"])
            total = total + terms["subtask"]
        return total, carry, terms

    terms = ["sparse"]
    if position or azimuth:
        terms.append("position")
    if orientation or azimuth:
        terms.append("orientation")
    if azimuth:
        terms += ["lambda_location", "lambda_orientation", "azimuth"]
    if subtask:
        terms += ["approach", "avoid", "subtask"]
    reward_fn.terms = tuple(terms)
    reward_fn.__name__ = f"{name}_reward_step"
    reward_fn.__doc__ = (
        f"The {name!r} variant: ``(RewardInput, RewardParams) -> (total, carry, terms)``."
    )
    return reward_fn


def _make_pbrs_variant(name: str, azimuth=False, subtask=False):
    """``sparse + F``, F the potential-based form (:mod:`mjxreward.rewards.shaping`) of the
    azimuth and/or subtask terms; the sequences always advance (they hold the previous
    step's distances)."""

    def reward_fn(x: RewardInput, params: RewardParams):
        terms = _sparse_terms(x, params)
        carry = _advance_subtask(x, params, update_sequences=True)
        d_et = safe_norm(x.target_pos - x.ee_pos)
        d_eo = jnp.maximum(jnp.min(x.obstacle_distances, axis=-1), 0.0)
        terminal = jnp.logical_or(x.reached, x.collided)
        phi = phi_next = jnp.zeros_like(d_et)
        if azimuth:
            phi = phi + azimuth_potential(x.carry.approach.prev_distance,
                                          x.carry.avoid.prev_distance, params)
            phi_next = phi_next + azimuth_potential(d_et, d_eo, params)
        if subtask:
            phi = phi + subtask_potential(x.carry, params)
            phi_next = phi_next + subtask_potential(carry, params)
        terms["potential"] = phi_next
        terms["shaping"] = shaping(phi, phi_next, terminal, params.shaping_discount)
        return terms["sparse"] + terms["shaping"], carry, terms

    reward_fn.terms = ("sparse", "potential", "shaping")
    reward_fn.__name__ = f"{name}_reward_step"
    reward_fn.__doc__ = (
        f"The {name!r} variant: ``(RewardInput, RewardParams) -> (total, carry, terms)``."
    )
    return reward_fn


RewardFn = Callable[[RewardInput, RewardParams], tuple]

#: The paper's six named variants and three potential-based forms; each is
#: ``fn(inputs, params) -> (total, new_carry, terms)``. Every dense variant adds the
#: sparse terminal terms, so all solve the same task.
REWARDS: dict[str, RewardFn] = {
    "sparse": _make_variant("sparse"),
    "position": _make_variant("position", position=True),
    "orientation": _make_variant("orientation", orientation=True),
    "azimuth": _make_variant("azimuth", azimuth=True),
    "subtask": _make_variant("subtask", subtask=True),
    "sa": _make_variant("sa", azimuth=True, subtask=True),
    # Potential-based forms (not the paper's): the same terms as potentials, so the
    # shaping telescopes and the sparse task's optimal policy is kept.
    "azimuth_pbrs": _make_pbrs_variant("azimuth_pbrs", azimuth=True),
    "subtask_pbrs": _make_pbrs_variant("subtask_pbrs", subtask=True),
    "sa_pbrs": _make_pbrs_variant("sa_pbrs", azimuth=True, subtask=True),
}

#: The potential-based variants: their ``shaping_discount`` must be the learner's gamma.
PBRS_REWARDS = ("azimuth_pbrs", "subtask_pbrs", "sa_pbrs")


def get_reward(name: str) -> RewardFn:
    """The registered variant called ``name`` (case-insensitive).

    >>> get_reward("SA") is REWARDS["sa"]
    True
    """
    key = str(name).lower()
    if key not in REWARDS:
        raise ValueError(f"unknown reward {name!r}; choose one of {sorted(REWARDS)}")
    return REWARDS[key]


def reward_terms(name: str) -> tuple[str, ...]:
    """The names of the terms the variant ``name`` reports, in a fixed order.

    >>> reward_terms("sa")
    ('sparse', 'position', 'orientation', 'lambda_location', 'lambda_orientation', 'azimuth', 'approach', 'avoid', 'subtask')
    """
    return get_reward(name).terms
