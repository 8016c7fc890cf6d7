"""The reward parameters (:class:`RewardParams`), their validation and shared helpers.

Units: lengths in metres, angles in radians. The meaning of every field, and the choice
made for each value the paper leaves open, is in ``docs/rewards.md``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

Array = jax.Array

# Subtask indices (the paper's L).
APPROACH = 0
AVOID = 1

def _is_concrete(x: Any) -> bool:
    """True for a value validation can read (not a tracer, not a placeholder leaf)."""
    if isinstance(x, jax.core.Tracer):
        return False
    if isinstance(x, (bool, int, float, np.number, np.ndarray, jax.Array, str)):
        return True
    return False  # JAX builds pytrees with sentinel leaves (object(), axis specs)


@struct.dataclass
class RewardParams:
    """Every constant of the reward spec, with the paper's values as defaults.

    Float fields are pytree leaves: they may be arrays (a sweep can ``vmap`` over them) or
    tracers. ``sequence_length`` fixes array shapes and is static. Concrete values are
    validated at construction; an invalid one raises ``ValueError`` naming the field.

    Attributes:
      triplet_margin: alpha of eq. 2, m^2 (paper: 0.095).
      obstacle_sigma: sigma of the Gaussian of eq. 1, m (paper: 1).
      length_scale: l, m: eqs. 1-2 are evaluated on the distances divided by l, so sigma
        and alpha act in units of l. 1 m (the default) gives the printed equations
        exactly. The paper says alpha must be adjusted to the working environment; a
        scene's own l (``ArmScene.length_scale``: the distance from the end effector's
        start to the target in its default layout) is selected with
        ``length_scale="scene"`` in :func:`mjxreward.make` (see docs/rewards.md).
      charge_ee: Q_E of eqs. 4-5 (paper: 1).
      charge_obstacle: Q_O of eq. 5 (paper: 1).
      charge_target: Q_T of eq. 4 (paper: twice Q_O, 2).
      orientation_tau: tau of eq. 7, rad (paper: 0.785).
      danger_radius: d_w of eq. 8, m; must be < ``warning_radius`` (the paper gives no
        value; 0.03 m suits the scenes' 5-6 cm obstacles).
      warning_radius: d_m of eq. 8, m (0.08 m: the start and target of the scenes lie
        outside it, so episodes start in the approach subtask).
      switch_radius: obstacle distance below which avoidance becomes active, m;
        ``None`` means ``warning_radius`` (the spec's default).
      switch_hysteresis: avoidance stays active until D_EO > switch_radius + this, m.
      subtask_max: R_max of eqs. 10-11 (paper: 5).
      goal_tolerance: D_ET below which the target counts as reached, m.
      goal_bonus: r_goal of the sparse reward, paid on the step the target is reached.
        Success ends the episode, so it must outweigh the dense terms an agent could
        keep collecting instead (up to ~6 per step, ~200 discounted at gamma 0.97):
        with 100, PPO learned to creep towards the target for ever (eq. 10 pays the
        sign of the change, not its size); 500 makes arriving worth more.
      collision_penalty: r_collision of the sparse reward, paid on a contact step
        (500: never cheaper than living on with the most negative dense terms).
      eps_distance: floor on D_EO and D_ET inside the Coulomb terms (eqs. 4-5), m.
      eps: floor on |b||c| in eq. 6, and the motion below which the arm counts as still.
      sequence_length: n, the discipline-sequence length (static, >= 1; paper: 9 in
        scene A, 7 in scene B).
      shaping_discount: gamma of the potential-based variants (``*_pbrs``), in (0, 1]:
        it must be the learner's discount for their guarantee, so ``TrainConfig`` sets
        it to ``discounting`` (0.97 by default) and refuses another value.

    >>> import jax, jax.numpy as jnp
    >>> RewardParams().replace(sequence_length=7).sequence_length
    7
    >>> sweep = jax.vmap(lambda a: RewardParams(triplet_margin=a))(jnp.array([0.05, 0.095]))
    >>> sweep.triplet_margin.shape  # one RewardParams, a leading axis on the swept field
    (2,)
    >>> RewardParams(triplet_margin=-1.0)
    Traceback (most recent call last):
    ValueError: triplet_margin must be >= 0, got -1.0
    """

    triplet_margin: Any = 0.095
    obstacle_sigma: Any = 1.0
    length_scale: Any = 1.0
    charge_ee: Any = 1.0
    charge_obstacle: Any = 1.0
    charge_target: Any = 2.0
    orientation_tau: Any = 0.785
    danger_radius: Any = 0.03
    warning_radius: Any = 0.08
    switch_radius: Any = None
    switch_hysteresis: Any = 0.0
    subtask_max: Any = 5.0
    goal_tolerance: Any = 0.05
    goal_bonus: Any = 500.0
    collision_penalty: Any = 500.0
    eps_distance: Any = 1e-3
    eps: Any = 1e-6
    shaping_discount: Any = 0.97
    sequence_length: int = struct.field(pytree_node=False, default=9)

    def __post_init__(self):
        validate_params(self)

    @property
    def effective_switch_radius(self):
        """The switch radius, ``warning_radius`` when unset."""
        return self.warning_radius if self.switch_radius is None else self.switch_radius

    def replace(self, **updates) -> "RewardParams":
        """Returns a copy with ``updates`` applied (validated again)."""
        unknown = set(updates) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(
                f"unknown reward parameter(s) {sorted(unknown)}; "
                f"choose from {sorted(f.name for f in dataclasses.fields(self))}"
            )
        return dataclasses.replace(self, **updates)


_POSITIVE = ("obstacle_sigma", "length_scale", "eps_distance", "eps", "goal_tolerance")
_NON_NEGATIVE = (
    "triplet_margin",
    "charge_ee",
    "charge_obstacle",
    "charge_target",
    "danger_radius",
    "warning_radius",
    "switch_hysteresis",
    "subtask_max",
    "goal_bonus",
    "collision_penalty",
)


def validate_params(p: RewardParams) -> None:
    """Raises ``ValueError`` for any concrete invalid value of ``p``; tracers pass."""
    n = p.sequence_length
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"sequence_length must be an integer >= 1, got {n!r}")

    def check(name, ok, allowed):
        value = getattr(p, name)
        if value is None or not _is_concrete(value):
            return
        arr = np.asarray(value)
        if isinstance(value, bool) or not np.issubdtype(arr.dtype, np.number) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
        if not np.all(ok(arr)):
            raise ValueError(f"{name} must be {allowed}, got {value!r}")

    for name in _POSITIVE:
        check(name, lambda a: a > 0, "> 0")
    for name in _NON_NEGATIVE:
        check(name, lambda a: a >= 0, ">= 0")
    check("shaping_discount", lambda a: (a > 0) & (a <= 1), "in (0, 1]")
    for name in ("orientation_tau",):
        check(name, lambda a: np.ones_like(a, bool), "a finite number")
    if p.switch_radius is not None:
        check("switch_radius", lambda a: a > 0, "> 0 (or None for the warning radius)")
    dw, dm = p.danger_radius, p.warning_radius
    if _is_concrete(dw) and _is_concrete(dm):
        if not np.all(np.asarray(dw) < np.asarray(dm)):
            raise ValueError(
                f"danger_radius ({dw!r}) must be smaller than warning_radius ({dm!r})"
            )


# --------------------------------------------------------------------------- helpers


def safe_norm(v: Array, axis: int = -1) -> Array:
    """Euclidean norm along ``axis`` whose gradient is finite (zero) at the zero vector.

    >>> float(safe_norm(jnp.array([3.0, 4.0]))), float(jax.grad(safe_norm)(jnp.zeros(3))[0])
    (5.0, 0.0)
    """
    sq = jnp.sum(v * v, axis=axis)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def unit_vector(v: Array, norm: Array) -> Array:
    """``v / norm`` (``norm``: ``v``'s norm, shape ``v.shape[:-1]``), and the zero vector
    where ``norm`` is 0.

    >>> unit_vector(jnp.array([[3.0, 4.0], [0.0, 0.0]]), jnp.array([5.0, 0.0])).tolist()
    [[0.6000000238418579, 0.800000011920929], [0.0, 0.0]]
    """
    pos = norm > 0
    return jnp.where(pos[..., None], v / jnp.where(pos, norm, 1.0)[..., None], 0.0)
