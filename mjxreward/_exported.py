"""Exported programs kept on disk: where they are kept, what code they were traced from,
and whether another process can run one.

Two kinds of entry share one folder: the runner's whole training and evaluation programs
(:mod:`mjxreward.runner.traced`) and each scene's batched MJX physics
(:mod:`mjxreward.envs.physics`). Both are ``jax.export`` serialisations, written whole or
not at all, so processes running side by side (xdist workers, experiment workers) may
share the folder.

The folder: ``MJXREWARD_TRACE_STORE=DIR``, else ``mjxreward-traced`` inside JAX's
compilation cache directory when one is set (the Makefile and the test suite set one);
``MJXREWARD_TRACE_STORE=0`` turns the store off (programs are still exported and compiled
from their exported form, only not kept).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.metadata
import importlib.resources
import os
import pathlib
import re
import sys
import tempfile

import jax

#: Libraries whose code is traced into a program (their versions are in every key).
TRACED_LIBRARIES = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "brax", "flax", "optax", "numpy")


def library_versions() -> str:
    """The traced libraries' versions and Python's, as one string for a key.

    >>> "jax=" in library_versions() and "mujoco=" in library_versions()
    True
    """
    parts = []
    for name in TRACED_LIBRARIES:
        try:
            parts.append(f"{name}={importlib.metadata.version(name)}")
        except importlib.metadata.PackageNotFoundError:
            parts.append(f"{name}=-")
    return ";".join([*parts, sys.version])


@functools.cache
def source_fingerprint() -> str:
    """SHA-256 of the package's Python sources and scene files, the traced libraries'
    versions and Python's: what a stored program was traced from.

    >>> len(source_fingerprint()), source_fingerprint() == source_fingerprint()
    (64, True)
    """
    h = hashlib.sha256()
    roots = [pathlib.Path(__file__).resolve().parent,
             pathlib.Path(str(importlib.resources.files("mjxreward.scenes")))]
    for root in roots:
        for path in sorted(root.rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts and path.suffix in (".py", ".xml"):
                h.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
    h.update(library_versions().encode())
    return h.hexdigest()


def store_dir() -> pathlib.Path | None:
    """Where exported programs are kept (see the module's docstring), or None.

    >>> import os
    >>> os.environ["MJXREWARD_TRACE_STORE"] = "0"
    >>> store_dir() is None
    True
    >>> del os.environ["MJXREWARD_TRACE_STORE"]
    """
    chosen = os.environ.get("MJXREWARD_TRACE_STORE")
    if chosen is not None:
        return None if chosen in ("", "0") else pathlib.Path(chosen)
    cache = _compilation_cache_dir()
    return pathlib.Path(cache) / "mjxreward-traced" if cache else None


def _compilation_cache_dir() -> str | None:
    return jax.config.jax_compilation_cache_dir


def read(path: pathlib.Path | None):
    """The ``jax.export.Exported`` stored at ``path``, or None (no store, no entry, or an
    unreadable one, which the caller traces again and overwrites)."""
    if path is None or not path.exists():
        return None
    try:
        exp = jax.export.deserialize(bytearray(path.read_bytes()))
    except Exception:
        return None
    prepare_custom_calls()
    return text_kept(exp)


def text_kept(exp):
    """``exp`` (a ``jax.export.Exported``), its StableHLO text computed once.

    JAX asks an exported module for its text (``exp.mlir_module()``) at every call site it
    lowers, and converts the serialised module each time: for a scene's physics, called
    by every program of the scene, that was about 50 of the 406 CPU seconds the suite
    spent lowering (docs/cpu.md, "Refining the physics' shapes once").

    >>> import jax, jax.numpy as jnp
    >>> exp = text_kept(jax.export.export(jax.jit(jnp.sin))(jax.ShapeDtypeStruct((2,), jnp.float32)))
    >>> exp.mlir_module() is exp.mlir_module(), "sine" in exp.mlir_module()
    (True, True)
    """
    object.__setattr__(exp, "mlir_module", functools.cache(exp.mlir_module))  # frozen dataclass
    return exp


def static(exp):
    """``exp`` (a ``jax.export.Exported`` with static input shapes) with the shapes of the
    modules it calls refined to static ones, as JAX refines them before compiling it.

    A program that calls a module exported for a symbolic batch size (a scene's physics,
    :mod:`mjxreward.envs.physics`) is refined by JAX before every compile: about a second
    for a training program, in every process that compiles it. Refined once here and
    stored so, it is compiled as it is. The pass is JAX's own, on the same module, so the
    program is the one JAX would compile. ``exp`` itself where it needs no refining or
    this JAX has no such pass.

    >>> import jax, jax.numpy as jnp
    >>> b, = jax.export.symbolic_shape("b")
    >>> inner = jax.export.export(jax.jit(jnp.sin))(jax.ShapeDtypeStruct((b,), jnp.float32))
    >>> outer = jax.export.export(jax.jit(inner.call))(jax.ShapeDtypeStruct((3,), jnp.float32))
    >>> outer.uses_global_constants, static(outer).uses_global_constants
    (True, False)
    >>> x = jnp.arange(3.0)
    >>> bool(jnp.array_equal(static(outer).call(x), outer.call(x)))
    True
    """
    if not exp.uses_global_constants or not all(
            all(isinstance(d, int) for d in a.shape) for a in exp.in_avals):
        return exp
    try:
        from jax._src.export import _export
        from jax._src.interpreters import mlir
        from jax._src.lib.mlir import ir
    except ImportError:  # pragma: no cover - another JAX
        return exp
    with mlir.make_ir_context():
        module = ir.Module.parse(exp.mlir_module())
    module = mlir.refine_polymorphic_shapes(module)
    with module.context:
        module.operation.attributes["jax.uses_shape_polymorphism"] = ir.BoolAttr.get(False)
        blob = _export._module_to_bytecode(module)
    return dataclasses.replace(exp, mlir_module_serialized=blob, uses_global_constants=False)


def write(path: pathlib.Path | None, exp, blob: bytes | bytearray) -> None:
    """Keeps ``exp`` (serialised as ``blob``) at ``path``, whole or not at all (another
    process may be reading), when another process could run it (:func:`loadable`)."""
    if path is None or not loadable(exp):
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".jaxexp")
        with os.fdopen(fd, "wb") as f:
            f.write(bytes(blob))
        os.replace(tmp, path)
    except OSError:  # a read-only or full store only costs the next process a trace
        pass


#: XLA's and JAX's own custom calls, which need nothing from this process: sharding
#: annotations, and the shape assertions of a module exported for a symbolic batch size
#: (the scenes' physics), which JAX checks and removes when it fixes the module's shapes.
_OWN_CUSTOM_CALLS = ("Sharding", "SPMDFullToShardShape", "SPMDShardToFullShape", "shape_assertion")


def loadable(exp) -> bool:
    """Whether another process can run ``exp`` from the store: every routine it calls
    outside XLA is one that :func:`prepare_custom_calls` readies (LAPACK's)."""
    targets = set(re.findall(r"custom_call @([\w.]+)", exp.mlir_module()))
    return all(t.startswith("lapack_") or t in _OWN_CUSTOM_CALLS for t in targets)


@functools.cache
def prepare_custom_calls() -> None:
    """Readies the LAPACK routines a stored program may call (MJX's constraint solver uses
    Cholesky factorisations): JAX loads them into XLA's CPU client only when it lowers a
    linear-algebra operation, which a process that loads its program never does, and an
    unloaded routine crashes the process when the program runs. Lowering one tiny
    Cholesky factorisation loads them all."""
    jax.jit(jax.lax.linalg.cholesky).lower(jax.ShapeDtypeStruct((1, 1), "float32"))
