"""The subtask-level reward of Xie et al. (2019), eqs. 10-13: the discipline sequence (a
ring buffer of the last ``n`` "did the distance shrink?" bits, ``O(1)`` per step in ``n``),
the approach / avoid rewards and the switch between subtasks.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from mjxreward.rewards.params import AVOID, Array, RewardParams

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
