"""The parts every agent builds alike: its optimiser chain, its observation normaliser and
the finiteness check of its parameters. One definition each, so that the agents cannot
drift apart in how they clip gradients or start their statistics.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax
from brax.training.acme import running_statistics, specs

__all__ = ["all_finite", "init_normalizer", "optimizer"]


def optimizer(learning_rate: float | None, max_grad_norm: float | None) -> optax.GradientTransformation:
    """Adam after global-norm gradient clipping (none when ``max_grad_norm`` is None).

    Args:
      learning_rate: Adam's step size; ``None`` leaves the step out (``scale_by_adam``
        alone), for a caller that scales the update by a per-run rate itself (PPO's
        population over learning rates: ``optax.adam(lr)`` is ``scale_by_adam`` then a
        scale by ``-lr``).
      max_grad_norm: the largest global gradient norm, or None.

    >>> import jax.numpy as jnp
    >>> tx = optimizer(0.1, max_grad_norm=1.0)
    >>> params = {"w": jnp.zeros(2)}
    >>> up, _ = tx.update({"w": jnp.array([30.0, 40.0])}, tx.init(params), params)
    >>> [round(float(u), 3) for u in up["w"]]  # Adam's first step: -lr * sign
    [-0.1, -0.1]
    """
    tx = [optax.scale_by_adam() if learning_rate is None else optax.adam(learning_rate)]
    if max_grad_norm is not None:
        tx.insert(0, optax.clip_by_global_norm(max_grad_norm))
    return optax.chain(*tx)


def init_normalizer(obs_size: int) -> running_statistics.RunningStatisticsState:
    """Brax's running mean/std of ``(obs_size,)`` float32 observations, before any.

    >>> init_normalizer(3).mean.shape
    (3,)
    """
    return running_statistics.init_state(specs.Array((obs_size,), jnp.dtype("float32")))


def all_finite(tree) -> jax.Array:
    """True when every floating-point leaf of ``tree`` is finite (a scalar bool).

    >>> import jax.numpy as jnp
    >>> bool(all_finite({"a": jnp.ones(2), "b": jnp.array([0.0, jnp.nan])}))
    False
    """
    leaves = [x for x in jax.tree.leaves(tree) if jnp.issubdtype(x.dtype, jnp.floating)]
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in leaves]))
