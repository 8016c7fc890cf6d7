"""The rewards of Xie et al. (2019) as pure, jit-compatible ``jnp`` functions.

Every equation is documented in ``docs/rewards.md``, with each choice the paper leaves
open; equation numbers refer to the paper. No MuJoCo/MJX import here: the functions take
plain arrays, broadcast over any leading batch dimensions, and are safe under ``jit``, ``vmap``, ``grad`` and ``lax.scan``.

Units: lengths in metres, angles in radians. Shapes: ``(...)`` is any batch shape,
``K`` the number of obstacles, ``n`` the discipline-sequence length.

Two carries travel through an episode:

* :class:`DisciplineSequence` -- the ring buffer of the last ``n`` "did the watched
  distance shrink?" bits with its running count of ones (``O(1)`` per step in ``n``).
* :class:`RewardCarry` -- the active subtask ``L`` and one sequence per subtask.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, NamedTuple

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


def _safe_norm(v: Array, axis: int = -1) -> Array:
    """Euclidean norm whose gradient is finite (zero) at the zero vector."""
    sq = jnp.sum(v * v, axis=axis)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def _unit(v: Array, norm: Array) -> Array:
    """v / |v|, and the zero vector for v = 0."""
    pos = norm > 0
    return jnp.where(pos[..., None], v / jnp.where(pos, norm, 1.0)[..., None], 0.0)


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
    d_et = _safe_norm(to_target)
    floor = params.eps_distance
    attract = (params.charge_ee * params.charge_target / jnp.maximum(d_et, floor) ** 2)[
        ..., None
    ] * _unit(to_target, d_et)
    away = e[..., None, :] - jnp.asarray(obstacle_pos)  # (..., K, 3), from O to E
    d_eo = jnp.maximum(jnp.asarray(obstacle_distances), floor)
    repel = (params.charge_ee * params.charge_obstacle / d_eo**2)[..., None] * _unit(
        away, _safe_norm(away)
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
    nb, nc = _safe_norm(b), _safe_norm(c)
    scale = nb * nc
    regular = scale >= eps
    phi_regular = jnp.arctan2(_safe_norm(jnp.cross(b, c)), jnp.where(regular, dot, 1.0))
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
    d_et = _safe_norm(jnp.asarray(target_pos) - jnp.asarray(ee_pos))
    r_loc = position_reward(obstacle_distances, d_et, params)
    r_ori = orientation_reward(ee_pos, target_pos, obstacle_pos, obstacle_distances, motion, params)
    lam_loc, lam_ori = azimuth_weights(jnp.min(jnp.asarray(obstacle_distances), axis=-1), params)
    return lam_loc * r_loc + lam_ori * r_ori


# ------------------------------------------- eqs. 10-11: the discipline sequence


@struct.dataclass
class DisciplineSequence:
    """Ring buffer of the last n "distance shrank" bits (a pytree; batch dims lead).

    The bits are packed 32 to a ``uint32`` word: slot ``s`` is bit ``s % 32`` of word
    ``s // 32``. An update writes one word and reads one word (after the write), so its
    cost does not grow with n: no step sums, copies or reads-then-writes the buffer, and
    the buffer stays small enough to live in cache (an unpacked ``uint8`` buffer of
    4096 envs x 200 slots outgrew the L2 cache and cost ~30% more per step than n = 5;
    reading a slot before writing it made XLA copy the whole buffer each step, 2-3x).

    Attributes:
      words: (..., ceil(n / 32)) uint32, the packed time nodes.
      index: (...) int32, the next slot to write, in [0, n).
      count: (...) int32, P: the number of ones among the filled nodes.
      filled: (...) int32, m = min(updates so far, n).
      prev_distance: (...) float, the watched distance at the previous update, m.
      current: (...) uint32, the word holding slot ``index`` (equal to
        ``words[..., index // 32]``), carried so an update never reads before writing.
      n: the sequence length (static).
    """

    words: Array
    index: Array
    count: Array
    filled: Array
    prev_distance: Array
    current: Array
    n: int = struct.field(pytree_node=False, default=1)

    @property
    def bits(self) -> Array:
        """(..., n) uint8, the time nodes unpacked (slot ``index`` is overwritten next)."""
        k = np.arange(self.n)
        shifted = self.words[..., k // 32] >> jnp.asarray(k % 32, jnp.uint32)
        return (shifted & jnp.uint32(1)).astype(jnp.uint8)


def discipline_init(n: int, distance) -> DisciplineSequence:
    """An empty discipline sequence of length ``n`` watching ``distance``.

    Args:
      n: sequence length (static, >= 1).
      distance: (...) the watched distance at the episode reset, m.

    Returns:
      A :class:`DisciplineSequence` with m = 0 (its rewards are 0 until the first update).

    >>> import jax.numpy as jnp
    >>> s = discipline_init(3, jnp.array(1.0))
    >>> s.bits.tolist(), int(s.count), int(s.filled)
    ([0, 0, 0], 0, 0)
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"sequence length n must be an integer >= 1, got {n!r}")
    distance = jnp.asarray(distance, dtype=jnp.result_type(float))
    batch = distance.shape
    zeros = jnp.zeros(batch, jnp.int32)
    return DisciplineSequence(
        words=jnp.zeros(batch + (-(-int(n) // 32),), jnp.uint32),
        index=zeros,
        count=zeros,
        filled=zeros,
        prev_distance=distance,
        current=jnp.zeros(batch, jnp.uint32),
        n=int(n),
    )


def _update_one(seq: DisciplineSequence, distance: Array) -> DisciplineSequence:
    n = seq.n
    one = jnp.uint32(1)
    bit = (distance < seq.prev_distance).astype(jnp.uint32)
    word = seq.index // 32
    shift = (seq.index % 32).astype(jnp.uint32)
    # The overwritten bit counts only once the ring is full (before that the slot is empty).
    old = jnp.where(seq.filled >= n, (seq.current >> shift) & one, 0).astype(jnp.int32)
    written = (seq.current & ~(one << shift)) | (bit << shift)
    words = jax.lax.dynamic_update_index_in_dim(seq.words, written, word, axis=0)
    index = (seq.index + 1) % n
    next_word = index // 32
    current = jnp.where(
        next_word == word, written, jax.lax.dynamic_index_in_dim(words, next_word, keepdims=False)
    )
    return DisciplineSequence(
        words=words,
        index=index,
        count=seq.count + bit.astype(jnp.int32) - old,
        filled=jnp.minimum(seq.filled + 1, n),
        prev_distance=distance,
        current=current,
        n=n,
    )


def discipline_update(seq: DisciplineSequence, distance) -> DisciplineSequence:
    """Appends the bit "``distance`` < previous distance", O(1) in n.

    The running count P adds the new bit and subtracts the one it overwrites (nothing is
    subtracted until the ring is full); see :class:`DisciplineSequence` for why the
    packed layout keeps the cost flat in n.

    Args:
      seq: the carry, batch shape (...).
      distance: (...) the watched distance now, m.

    Returns:
      The new carry (the input is not modified).

    >>> import jax.numpy as jnp
    >>> s = discipline_init(2, jnp.array(1.0))
    >>> for d in (0.9, 0.8, 0.85):
    ...     s = discipline_update(s, jnp.array(d))
    >>> s.bits.tolist(), int(s.count), int(s.filled), int(s.index)
    ([0, 1], 1, 2, 1)
    """
    distance = jnp.asarray(distance, dtype=seq.prev_distance.dtype)
    fn = _update_one
    for _ in range(distance.ndim):
        fn = jax.vmap(fn)
    return fn(seq, jnp.broadcast_to(distance, seq.prev_distance.shape))


def _p_and_m(seq: DisciplineSequence):
    p = seq.count.astype(jnp.float32)
    m = seq.filled.astype(jnp.float32)
    return p, m, jnp.maximum(m, 1.0)


def target_approaching_reward(seq: DisciplineSequence, params: RewardParams) -> Array:
    """Eq. 10: R_max (P - Q) / m, and 0 while m = 0.

    Args:
      seq: the sequence watching D_ET. params: the reward parameters.

    Returns:
      (...) the reward, in [-R_max, R_max].

    >>> import jax.numpy as jnp
    >>> s = discipline_init(4, jnp.array(1.0))
    >>> for d in (0.9, 0.8, 0.85):  # bits 1, 1, 0: P = 2, Q = 1, m = 3
    ...     s = discipline_update(s, jnp.array(d))
    >>> round(float(target_approaching_reward(s, RewardParams())), 4)  # 5 * 1 / 3
    1.6667
    """
    p, m, m_safe = _p_and_m(seq)
    return jnp.where(m > 0, params.subtask_max * (2.0 * p - m) / m_safe, 0.0)


def obstacle_avoidance_reward(seq: DisciplineSequence, params: RewardParams) -> Array:
    """Eq. 11: R_max (m - 2 |P - Q|) / m, and 0 while m = 0.

    Args:
      seq: the sequence watching D_EO. params: the reward parameters.

    Returns:
      (...) the reward, in [-R_max, R_max].

    >>> import jax.numpy as jnp
    >>> s = discipline_init(4, jnp.array(1.0))
    >>> for d in (0.9, 0.8, 0.85):  # P = 2, Q = 1, m = 3
    ...     s = discipline_update(s, jnp.array(d))
    >>> round(float(obstacle_avoidance_reward(s, RewardParams())), 4)  # 5 * (3 - 2) / 3
    1.6667
    """
    p, m, m_safe = _p_and_m(seq)
    return jnp.where(m > 0, params.subtask_max * (m - 2.0 * jnp.abs(2.0 * p - m)) / m_safe, 0.0)


def subtask_update(active, nearest_obstacle_distance, params: RewardParams) -> Array:
    """The switching rule with hysteresis: which subtask L is active now.

    Avoidance (1) becomes active when D_EO < switch_radius and stays active until
    D_EO > switch_radius + switch_hysteresis; otherwise approaching (0).

    Args:
      active: (...) int, the subtask active at the previous step.
      nearest_obstacle_distance: (...) D_EO to the nearest obstacle, m.
      params: the reward parameters.

    Returns:
      (...) int32, the subtask active now.

    >>> import jax.numpy as jnp
    >>> p = RewardParams(warning_radius=0.15, switch_hysteresis=0.05)  # switch at 0.15, release above 0.2
    >>> [int(subtask_update(jnp.array(a), jnp.array(d), p))
    ...  for a, d in ((0, 0.14), (0, 0.17), (1, 0.17), (1, 0.21))]
    [1, 0, 1, 0]
    """
    d = jnp.asarray(nearest_obstacle_distance)
    r = params.effective_switch_radius
    enter = d < r
    stay = d <= r + params.switch_hysteresis
    return jnp.where(jnp.asarray(active) == AVOID, stay, enter).astype(jnp.int32)


class RewardCarry(NamedTuple):
    """Per-episode reward state: active subtask and both discipline sequences.

    Attributes:
      active: (...) int32, the active subtask L (0 approach, 1 avoid).
      approach: the sequence watching D_ET.
      avoid: the sequence watching the nearest D_EO.
    """

    active: Array
    approach: DisciplineSequence
    avoid: DisciplineSequence


def reward_carry_init(target_distance, nearest_obstacle_distance, params: RewardParams):
    """The carry at an episode reset (both sequences empty, subtask from the rule).

    Args:
      target_distance: (...) D_ET at reset, m.
      nearest_obstacle_distance: (...) nearest D_EO at reset, m.
      params: the reward parameters (``sequence_length`` sets n).

    Returns:
      A :class:`RewardCarry`.

    >>> import jax.numpy as jnp
    >>> c = reward_carry_init(jnp.array(0.5), jnp.array(0.05), RewardParams())
    >>> int(c.active), c.approach.bits.shape
    (1, (9,))
    """
    n = params.sequence_length
    d_eo = jnp.maximum(jnp.asarray(nearest_obstacle_distance, dtype=jnp.result_type(float)), 0.0)
    active = subtask_update(jnp.zeros(d_eo.shape, jnp.int32), d_eo, params)
    return RewardCarry(active, discipline_init(n, target_distance), discipline_init(n, d_eo))


def subtask_reward(approach: DisciplineSequence, avoid: DisciplineSequence, active, params):
    """The subtask-level reward: eq. 10 from ``approach`` or eq. 11 from ``avoid``.

    Args:
      approach: the sequence watching D_ET. avoid: the sequence watching D_EO.
      active: (...) the active subtask L (0 approach, 1 avoid).
      params: the reward parameters.

    Returns:
      (...) R_subtask.

    >>> import jax.numpy as jnp
    >>> s = discipline_update(discipline_init(3, jnp.array(1.0)), jnp.array(0.5))
    >>> float(subtask_reward(s, s, jnp.array(0), RewardParams()))  # P=1, m=1: 5
    5.0
    """
    return jnp.where(
        jnp.asarray(active) == AVOID,
        obstacle_avoidance_reward(avoid, params),
        target_approaching_reward(approach, params),
    )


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
    d_et = _safe_norm(x.target_pos - x.ee_pos)
    approach = discipline_update(x.carry.approach, d_et)
    avoid = discipline_update(x.carry.avoid, d_eo)
    return RewardCarry(active, approach, avoid)


def _dense_terms(x: RewardInput, params, position: bool, orientation: bool, azimuth: bool):
    terms = {}
    d_et = _safe_norm(x.target_pos - x.ee_pos)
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


RewardFn = Callable[[RewardInput, RewardParams], tuple]

#: The six named variants; each is ``fn(inputs, params) -> (total, new_carry, terms)``.
#: Every dense variant adds the sparse terminal terms, so all solve the same task.
REWARDS: dict[str, RewardFn] = {
    "sparse": _make_variant("sparse"),
    "position": _make_variant("position", position=True),
    "orientation": _make_variant("orientation", orientation=True),
    "azimuth": _make_variant("azimuth", azimuth=True),
    "subtask": _make_variant("subtask", subtask=True),
    "sa": _make_variant("sa", azimuth=True, subtask=True),
}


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
