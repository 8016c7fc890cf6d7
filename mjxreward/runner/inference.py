"""A deterministic policy as a value: its parameters are data, its forward pass is static.

A trained policy used to reach the evaluation programs as a closure, so XLA folded its
weights into the program as constants: every seed, checkpoint and run compiled a program of
its own, and no compilation cache could serve the next one. A :class:`Policy` is a pytree
whose leaves are the parameters; passed to a jitted function as an argument, its weights
are the program's inputs, and one compiled program serves every policy of the same shape
(the persistent compilation cache then finds it in another process too).
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, Callable, Hashable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct


@struct.dataclass
class Policy:
    """``apply(params, obs) -> action``, deterministic, with ``params`` as pytree leaves.

    Attributes:
      params: the parameters (for a trained policy, ``(normalizer, policy params)``).
      apply: the pure forward pass, ``(params, (..., obs_size)) -> (..., action_size)``
        actions in [-1, 1]; static (part of the tree structure), so policies that share
        it share compiled programs.

    Calling a policy runs its forward pass, jitted:

    >>> import jax.numpy as jnp
    >>> p = Policy(params=jnp.full((2,), 0.5), apply=lambda w, obs: jnp.tanh(obs[..., :2] * w))
    >>> p(jnp.ones((3, 4))).shape
    (3, 2)
    >>> [leaf.shape for leaf in jax.tree.leaves(p)]  # the weights are the only leaves
    [(2,)]
    """

    params: Any
    apply: Callable = struct.field(pytree_node=False)

    def __call__(self, obs: jax.Array) -> jax.Array:
        return _forward(self, obs)


@jax.jit
def _forward(policy: Policy, obs: jax.Array) -> jax.Array:
    return policy.apply(policy.params, obs)


class _Closed:
    """The forward pass of a plain ``obs -> action`` callable (no parameters). Equal for
    the same callable, so wrapping it twice gives policies of one tree structure."""

    def __init__(self, fn: Callable):
        self.fn = fn

    def __call__(self, params, obs):
        return self.fn(obs)

    def __eq__(self, other):
        return isinstance(other, _Closed) and other.fn is self.fn

    def __hash__(self):
        return hash(id(self.fn))


def as_policy(policy: Policy | Callable) -> Policy:
    """``policy`` itself if it is a :class:`Policy`; any other ``obs -> action`` callable
    as a policy without parameters (it is then closed over, as before).

    Raises:
      TypeError: ``policy`` is not callable.

    >>> import jax.numpy as jnp
    >>> as_policy(jnp.tanh).params
    ()
    >>> as_policy(jnp.tanh) == as_policy(jnp.tanh)
    True
    >>> as_policy("run")
    Traceback (most recent call last):
    TypeError: a policy must be callable (obs -> action), got 'run'
    """
    if isinstance(policy, Policy):
        return policy
    if not callable(policy):
        raise TypeError(f"a policy must be callable (obs -> action), got {policy!r}")
    return Policy(params=(), apply=_Closed(policy))


def shapes_key(tree: Any) -> tuple:
    """What a jitted function's trace depends on in ``tree``: its structure (a policy's
    forward pass included) and each leaf's shape and dtype (as JAX sees it).

    >>> shapes_key((np.zeros((2, 3)), jnp.ones(4, jnp.int32)))[1]
    (((2, 3), 'float32'), ((4,), 'int32'))
    """
    return (jax.tree.structure(tree),
            tuple((np.shape(a), str(jnp.result_type(a))) for a in jax.tree.leaves(tree)))


class ProgramCache:
    """The last ``size`` programs built, by key: what the evaluation functions keep per
    process so that another seed or checkpoint of a configuration reuses its compiled
    program, without holding every program a long session ever built.

    >>> cache = ProgramCache(size=2)
    >>> built = []
    >>> for key in ("a", "b", "a", "c", "b"):
    ...     _ = cache.get(key, lambda: built.append(key) or key.upper())
    >>> built  # "a" was kept for its second use; "b" was dropped when "c" came
    ['a', 'b', 'c', 'b']
    """

    def __init__(self, size: int = 8):
        if size < 1:
            raise ValueError(f"a program cache holds at least 1 program, got size={size}")
        self.size = size
        self._programs: OrderedDict = OrderedDict()

    def get(self, key: Hashable, build: Callable[[], Any]) -> Any:
        """The program of ``key``, built by ``build()`` the first time (or after it was
        dropped)."""
        if key in self._programs:
            self._programs.move_to_end(key)
        else:
            self._programs[key] = build()
            while len(self._programs) > self.size:
                self._programs.popitem(last=False)
        return self._programs[key]

    def __len__(self) -> int:
        return len(self._programs)
