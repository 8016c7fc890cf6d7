"""Traced training programs kept on disk, so that a process does not trace again what
another process of the same code already traced.

Tracing, batching and lowering a scene's training program (MJX's physics under ``vmap``)
takes 10–20 s of Python on a CPU, and the persistent compilation cache keeps only the
compiled result, so every new process paid it again: a resumed run, an experiment's cell
worker, a Ray or SLURM task. :func:`compile_state_program` builds each program of
:class:`~mjxreward.runner.program.CompiledProgram` through ``jax.export``: the traced
program (StableHLO) is serialised, and the program that runs is always the one compiled
from that serialised form, whether it was traced in this process or read from the store.
So a run compiles the same module either way, and the persistent compilation cache serves
it to every process.

The store (``<dir>/<key>.jaxexp``) is used when a directory is known:
``MJXREWARD_TRACE_STORE=DIR``, else ``mjxreward-traced`` inside JAX's compilation cache
directory when one is set (the Makefile and the test suite set one);
``MJXREWARD_TRACE_STORE=0`` turns it off (:mod:`mjxreward._exported`, which the scenes'
batched physics shares). A key covers everything a program is made of:
the program's class and configuration (:func:`~mjxreward.runner.program.env_key`, the
evaluation episodes), its inputs' shapes, dtypes and shardings, the devices, JAX's
numerics flags, every source file and scene of the package and the versions of the
libraries that trace it. Programs of an agent or scene defined outside the package are
compiled the same way but never stored: their source is not in the key.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any, Callable

import jax

from mjxreward import _exported as store


def _signature(leaves) -> list:
    def sharding(s):
        mesh = getattr(s, "mesh", None)
        if mesh is None:
            return repr(s)
        return [str(s.spec), list(mesh.axis_names), [int(n) for n in mesh.devices.shape],
                [[d.platform, d.id, d.process_index] for d in mesh.devices.flat]]

    return [[list(x.shape), str(x.dtype), sharding(getattr(x, "sharding", None))] for x in leaves]


def store_key(parts: tuple, abstract_leaves) -> str:
    """The file name (without suffix) of a program made of ``parts`` (strings and numbers:
    what built it) for inputs ``abstract_leaves`` (``ShapeDtypeStruct`` with shardings).

    >>> a = [jax.ShapeDtypeStruct((2, 3), "float32")]
    >>> store_key(("step", 1), a) == store_key(("step", 1), a) != store_key(("step", 2), a)
    True
    """
    flags = [jax.config.jax_enable_x64, str(jax.config.jax_default_matmul_precision)]
    text = json.dumps([store.source_fingerprint(), [str(p) for p in parts], _signature(abstract_leaves),
                       flags, [d.platform for d in jax.devices()], jax.process_count()])
    return hashlib.sha256(text.encode()).hexdigest()


class StateProgram:
    """A compiled program of one stacked training state: ``state -> (state, metrics)``
    (``returns_state``) or ``state -> metrics``.

    Attributes:
      metric_names: the metrics it returns, in order (strings).
      loaded: whether its traced form came from the store rather than a trace here.
      exported: whether it went through ``jax.export`` (False: a plain ``jax.jit``
        compile, for a program ``jax.export`` refused).
    """

    def __init__(self, compiled, treedef, returns_state: bool, metric_names, loaded: bool,
                 exported: bool):
        self._compiled, self._treedef, self._returns_state = compiled, treedef, returns_state
        self.metric_names, self.loaded, self.exported = tuple(metric_names), loaded, exported
        # A size-0 leaf (MJX's empty fields) may come placed otherwise than the program asks,
        # e.g. replicated from the init program on several devices; it holds nothing, so it
        # is placed as asked at each call. The other leaves come as asked.
        self._empty = ()
        if exported:
            shardings = compiled.input_shardings[0]
            self._empty = tuple((i, shardings[i]) for i, a in enumerate(compiled.in_avals[0])
                                if a.size == 0)

    def __call__(self, state):
        if not self.exported:
            return self._compiled(state)
        leaves = self._treedef.flatten_up_to(state)
        for i, s in self._empty:
            if leaves[i].sharding != s:
                leaves[i] = jax.device_put(leaves[i], s)
        out = self._compiled(*leaves)
        if self._returns_state:
            leaves, metrics = out
            return self._treedef.unflatten(leaves), metrics
        return out

    def as_text(self) -> str:
        """The compiled program's HLO text (``jax.stages.Compiled.as_text``)."""
        return self._compiled.as_text()


def compile_state_program(fn: Callable, abstract_state: Any, state_sharding: Any,
                          metrics_sharding: Any, returns_state: bool,
                          key: tuple | None) -> StateProgram:
    """``fn`` (``state -> (state, metrics)`` when ``returns_state``, else ``state ->
    metrics``, metrics a dict) compiled for ``abstract_state``, through ``jax.export``.

    Args:
      fn: the traceable program; the state it returns has the structure it was given.
      abstract_state: the state's pytree of ``ShapeDtypeStruct`` (with shardings).
      state_sharding: the state's shardings (a pytree like it); it is donated when
        ``returns_state``.
      metrics_sharding: the sharding of every metric.
      returns_state: whether ``fn`` returns the next state with its metrics.
      key: what the program is made of (see :func:`store_key`), or None: never stored.

    Returns:
      a :class:`StateProgram`. A program that ``jax.export`` cannot take (it raises) is
      compiled by ``jax.jit`` alone, as before.
    """
    from jax import export

    leaves, treedef = jax.tree.flatten(abstract_state)
    shardings = tuple(treedef.flatten_up_to(state_sharding))
    donate = tuple(range(len(leaves))) if returns_state else ()
    folder = store.store_dir() if key is not None else None
    path = folder / f"{store_key(key, leaves)}.jaxexp" if folder is not None else None

    exp = store.read(path)
    loaded = exp is not None
    if exp is None:
        def flat(*xs):
            out = fn(treedef.unflatten(xs))
            if not returns_state:
                return out
            new_state, metrics = out
            new_leaves, new_tree = jax.tree.flatten(new_state)
            if new_tree != treedef:
                raise TypeError(f"the program changed the state's structure: {new_tree} != {treedef}")
            return list(new_leaves), metrics

        out_shardings = ([*shardings], metrics_sharding) if returns_state else metrics_sharding
        try:
            exp = export.export(jax.jit(flat, in_shardings=shardings, out_shardings=out_shardings,
                                        donate_argnums=donate))(*leaves)
            blob = store.static(exp).serialize()
        except Exception:
            return _plain(fn, abstract_state, state_sharding, metrics_sharding, returns_state)
        exp = store.text_kept(export.deserialize(blob))  # the program compiled is always the stored form's
        store.write(path, exp, blob)
    compiled = jax.jit(exp.call, donate_argnums=donate).lower(*leaves).compile()
    outs = jax.tree.unflatten(exp.out_tree, list(exp.out_avals))
    metrics = outs[1] if returns_state else outs
    return StateProgram(compiled, treedef, returns_state, metrics.keys(), loaded, exported=True)


def _plain(fn, abstract_state, state_sharding, metrics_sharding, returns_state) -> StateProgram:
    out_shardings = (state_sharding, metrics_sharding) if returns_state else metrics_sharding
    lowered = jax.jit(fn, in_shardings=(state_sharding,), out_shardings=out_shardings,
                      donate_argnums=0 if returns_state else ()).lower(abstract_state)
    info = lowered.out_info[1] if returns_state else lowered.out_info
    return StateProgram(lowered.compile(), None, returns_state, info.keys(), False, exported=False)
