"""Multi-process runs and host copies of (possibly cross-process) arrays."""

from __future__ import annotations

import jax
import numpy as np


def initialize_distributed(coordinator: str, num_processes: int, process_id: int,
                           cpu_collectives: str | None = "gloo") -> None:
    """Multi-process runs: JAX's own ``jax.distributed.initialize`` (call before anything
    touches a device). On CPU, cross-process collectives need an implementation
    (``gloo``)."""
    if cpu_collectives:
        jax.config.update("jax_cpu_collectives_implementation", cpu_collectives)
    jax.distributed.initialize(coordinator, num_processes, process_id)


def to_host(tree):
    """NumPy copies of every leaf; arrays spread over processes are gathered first.

    >>> import jax.numpy as jnp
    >>> to_host({"x": jnp.arange(3)})["x"].tolist()
    [0, 1, 2]
    """
    leaves = jax.tree.leaves(tree)
    if any(isinstance(x, jax.Array) and not x.is_fully_addressable for x in leaves):
        from jax.experimental import multihost_utils

        return jax.tree.map(np.asarray, multihost_utils.process_allgather(tree, tiled=True))
    return jax.tree.map(np.asarray, jax.device_get(tree))
