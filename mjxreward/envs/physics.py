"""MJX's physics batched once per scene, for every batch size and every program.

Every program that steps a batch of arm envs (training, evaluation, a recorded episode, a
test's scanned episode) contains MJX's step and kinematics under ``jax.vmap``. JAX batches
that physics again for each program and each batch size, and lowers it again into each
program: on a CPU this was most of the Python time of building a program (the suite's
profile in docs/cpu.md: ``vmap`` batching and lowering were a third of its CPU).

:func:`batched` wraps an MJX function ``fn(model, data) -> data`` so that under ``vmap``
it calls one exported program: ``jax.vmap(fn)`` traced once with a symbolic batch size
(``jax.export``), kept in memory and, where :mod:`mjxreward._exported`'s store is set, on
disk for the next process. Nested ``vmap`` (seeds of envs) merges the batch axes into one
(the same bits as the flat batch); a call outside ``vmap`` is a batch of one. So every
program of a scene computes its physics with the same exported module, whatever its batch.
(XLA compiles the module for each batch size, and batches of different sizes may round
differently in the last bit, as they did before.)

The exported module is keyed by what it computes: the jaxpr of ``fn`` for one env's
inputs (its text and constants), the libraries' versions and JAX's numerics flags. The
model is an argument, so scenes that differ only in their arrays (an obstacle's position,
a time step) share it; a model whose structure differs (another number of bodies or
solver iterations) gets its own. A ``vmap`` over the model itself (batched model arrays)
falls back to plain ``jax.vmap(fn)``.
"""

from __future__ import annotations

import hashlib
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax import custom_batching

from mjxreward import _exported as store

# key -> Exported; one per model structure and MJX function in a process.
_MODULES: dict[str, object] = {}
# (name, model treedef, data treedef, leaf types) -> (key, output treedef): traced and
# hashed once per process.
_KEYS: dict[tuple, tuple] = {}


def _spec(x) -> jax.ShapeDtypeStruct:
    return jax.ShapeDtypeStruct(jnp.shape(x), jnp.result_type(x))


def module_key(fn: Callable, name: str, model_specs, data_specs) -> tuple[str, object]:
    """The key of ``fn``'s batched module for one env's inputs (pytrees of
    ``ShapeDtypeStruct``), and ``fn``'s output treedef.

    >>> import jax.numpy as jnp
    >>> s = jax.ShapeDtypeStruct((3,), jnp.float32)
    >>> k1, _ = module_key(lambda m, d: m * d, "scale", s, s)
    >>> k2, _ = module_key(lambda m, d: m + d, "scale", s, s)
    >>> len(k1), k1 == module_key(lambda m, d: m * d, "scale", s, s)[0], k1 == k2
    (64, True, False)
    """
    traced = jax.jit(fn).trace(model_specs, data_specs)
    closed = traced.jaxpr
    h = hashlib.sha256()
    h.update(f"{name}\0{store.library_versions()}\0{jax.config.jax_enable_x64}\0"
             f"{jax.config.jax_default_matmul_precision}\0{jax.default_backend()}\0".encode())
    h.update(str(closed.jaxpr).encode())
    for c in closed.consts:
        a = np.asarray(c)
        h.update(f"{a.shape}{a.dtype}".encode() + a.tobytes())
    return h.hexdigest(), jax.tree.structure(traced.out_info)


def _module(fn: Callable, name: str, model, data_one):
    """``(Exported, output treedef)`` of ``jax.vmap(fn, in_axes=(None, 0))`` for ``model``
    (arrays or tracers) and one env's ``data_one`` (a pytree of ``ShapeDtypeStruct``)."""
    m_leaves, m_tree = jax.tree.flatten(model)
    d_leaves, d_tree = jax.tree.flatten(data_one)
    m_specs = [_spec(x) for x in m_leaves]
    d_specs = [_spec(x) for x in d_leaves]
    sig = (name, m_tree, d_tree, tuple((s.shape, str(s.dtype)) for s in (*m_specs, *d_specs)))
    if sig not in _KEYS:
        _KEYS[sig] = module_key(fn, name, m_tree.unflatten(m_specs), d_tree.unflatten(d_specs))
    key, out_tree = _KEYS[sig]
    if key in _MODULES:
        return _MODULES[key], out_tree
    folder = store.store_dir()
    path = folder / f"physics-{name}-{key}.jaxexp" if folder is not None else None
    exp = store.read(path)
    if exp is None:
        b, = jax.export.symbolic_shape("b")

        def flat(m_leaves, d_leaves):
            out = jax.vmap(fn, in_axes=(None, 0))(m_tree.unflatten(m_leaves), d_tree.unflatten(d_leaves))
            return jax.tree.leaves(out)

        exp = jax.export.export(jax.jit(flat))(
            m_specs, [jax.ShapeDtypeStruct((b, *s.shape), s.dtype) for s in d_specs])
        blob = exp.serialize()
        exp = store.text_kept(jax.export.deserialize(blob))  # the module run is always the stored form
        store.write(path, exp, blob)
    _MODULES[key] = exp
    return exp, out_tree


def _broadcast(tree, batched_flags, size: int):
    return jax.tree.map(lambda x, b: x if b else jnp.broadcast_to(x, (size, *jnp.shape(x))),
                        tree, batched_flags)


def batched(fn: Callable, name: str) -> Callable:
    """``fn(model, data) -> data`` (an MJX function, e.g. ``mjx.step``) whose batches run
    one exported module per model structure (see the module's docstring).

    Args:
      fn: a function of an MJX ``Model`` and ``Data`` returning ``Data``.
      name: its name in the store's file names (``"step"``, ``"kinematics"``).

    Returns:
      a function with ``fn``'s signature and results (to float32 rounding: the batched
      module is another compilation of ``fn``'s operations), under ``jit``, ``vmap`` (any
      number of levels), ``scan`` and ``while_loop``. It cannot be differentiated.

    >>> import jax, jax.numpy as jnp
    >>> from mujoco import mjx
    >>> from mjxreward.envs import make
    >>> env = make("A", "sa")
    >>> kin = batched(mjx.kinematics, "kinematics")
    >>> d = env.reset(jax.random.PRNGKey(0)).pipeline_state
    >>> four = jax.tree.map(lambda x: jnp.stack([x] * 4), d)
    >>> flat = jax.vmap(kin, in_axes=(None, 0))(env.mjx_model, four)
    >>> pairs = jax.tree.map(lambda x: x.reshape((2, 2, *x.shape[1:])), four)
    >>> nested = jax.vmap(jax.vmap(kin, in_axes=(None, 0)), in_axes=(None, 0))(env.mjx_model, pairs)
    >>> nested.site_xpos.shape[:2], bool(jnp.array_equal(nested.site_xpos.reshape(flat.site_xpos.shape), flat.site_xpos))
    ((2, 2), True)
    """

    @custom_batching.custom_vmap
    def many(model, data):  # every leaf of data has the batch axis first
        exp, out_tree = _module(fn, name, model,
                                jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype), data))
        return out_tree.unflatten(exp.call(jax.tree.leaves(model), jax.tree.leaves(data)))

    @many.def_vmap
    def _many_rule(axis_size, in_batched, model, data):
        m_batched, d_batched = in_batched
        if any(jax.tree.leaves(m_batched)):  # each model steps its own batch of envs
            return _per_model(jax.vmap(fn, in_axes=(None, 0)), axis_size, m_batched, d_batched,
                              model, data)
        data = _broadcast(data, d_batched, axis_size)
        merged = jax.tree.map(lambda x: x.reshape((axis_size * x.shape[1], *x.shape[2:])), data)
        out = many(model, merged)
        out = jax.tree.map(lambda x: x.reshape((axis_size, x.shape[0] // axis_size, *x.shape[1:])), out)
        return out, jax.tree.map(lambda _: True, out)

    @custom_batching.custom_vmap
    def one(model, data):
        out = many(model, jax.tree.map(lambda x: x[None], data))
        return jax.tree.map(lambda x: x[0], out)

    @one.def_vmap
    def _one_rule(axis_size, in_batched, model, data):
        m_batched, d_batched = in_batched
        if any(jax.tree.leaves(m_batched)):
            return _per_model(fn, axis_size, m_batched, d_batched, model, data)
        out = many(model, _broadcast(data, d_batched, axis_size))
        return out, jax.tree.map(lambda _: True, out)

    def _per_model(per_element, axis_size, m_batched, d_batched, model, data):
        axes = jax.tree.map(lambda b: 0 if b else None, (m_batched, d_batched))
        out = jax.vmap(jax.jit(per_element), in_axes=axes, axis_size=axis_size)(model, data)
        return out, jax.tree.map(lambda _: True, out)

    return one
