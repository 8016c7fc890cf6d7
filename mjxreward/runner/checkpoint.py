"""Orbax checkpoints of the full training state, refused when corrupted or mismatched.

A checkpoint step directory holds three items, written atomically by orbax (to a
temporary directory renamed on success, so a crash mid-save leaves the previous
checkpoints intact and no half-written step visible):

* ``state`` -- the whole :class:`mjxreward.agents.ppo.TrainState` of every seed: network
  parameters, optimiser state, observation normaliser, RNG keys, iteration counter and the
  environment batch (so a resumed run is bit-identical to an uninterrupted one);
* ``policy`` -- just the normaliser and policy parameters (what :func:`load_policy`
  needs, readable without rebuilding the environment);
* ``meta`` -- JSON: the run's *fingerprint* (scene, reward, algorithm, network, every
  setting that changes the state's meaning), the iteration, a SHA-256 digest of every
  array of ``state``, and the *structure id* of ``state`` and ``policy``.

The structure id (:func:`structure_id`) is a hash of each leaf's key path, shape and dtype
only. It never includes a ``repr`` of a tree definition: static fields of MJX dataclasses
hold objects whose ``repr`` carries a memory address, which changes from one process to the
next (format 1 hashed ``str(treedef)``, so its ids never matched across processes). A
format-1 checkpoint still restores: its arrays are read by leaf order, then their shapes and
dtypes and the stored SHA-256 digest are checked, which pins the same structure.

On restore the fingerprint must equal the caller's (else :class:`CheckpointMismatchError`
lists the differing fields) and the digest must match the arrays read back (else
:class:`CheckpointCorruptedError`); unreadable files raise the latter too. Both are
``ValueError`` subclasses. Nothing is ever loaded silently.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any, Callable

import jax
import numpy as np
import orbax.checkpoint as ocp

#: Format 2: structure ids from key paths, shapes and dtypes (format 1 hashed the treedef's
#: ``repr``, which holds memory addresses). Both restore.
FORMAT_VERSION = 2
READABLE_FORMATS = (1, 2)


class CheckpointError(ValueError):
    """Base class of the refusals below."""


class CheckpointMismatchError(CheckpointError):
    """The checkpoint belongs to a different configuration (scene, reward, network...)."""


class CheckpointCorruptedError(CheckpointError):
    """The checkpoint cannot be read, or its arrays do not match the stored digest."""


def tree_digest(tree: Any) -> str | None:
    """SHA-256 over the dtype, shape and bytes of every leaf (``None`` when the arrays are
    not all addressable from this process, as in multi-process runs)."""
    h = hashlib.sha256()
    for leaf in jax.tree_util.tree_leaves(tree):
        if isinstance(leaf, jax.Array) and not leaf.is_fully_addressable:
            return None
        a = np.asarray(leaf)
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _flatten(tree: Any) -> tuple[dict, Any]:
    """Leaves as ``{"00000": leaf, ...}`` without zero-size ones (orbax refuses to save
    arrays of size 0, e.g. MJX's ``Data.act`` for an arm without activations)."""
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    return {f"{i:05d}": x for i, x in enumerate(leaves) if int(np.prod(x.shape)) > 0}, treedef


def structure_id(tree: Any) -> str:
    """SHA-256 of the meaning of a pytree's structure: every leaf's key path, shape and dtype.

    Nothing here depends on object identity: two processes that build the same state get
    the same id, whatever else they allocated first.

    >>> import numpy as np
    >>> a = structure_id({"w": np.zeros((2, 3), np.float32), "b": np.zeros(3, np.float32)})
    >>> a == structure_id({"b": np.ones(3, np.float32), "w": np.ones((2, 3), np.float32)})
    True
    >>> a == structure_id({"w": np.zeros((2, 4), np.float32), "b": np.zeros(3, np.float32)})
    False
    """
    leaves, _ = jax.tree_util.tree_flatten_with_path(tree)
    desc = ";".join(f"{jax.tree_util.keystr(path)}:{tuple(x.shape)}:{np.dtype(x.dtype)}"
                    for path, x in leaves)
    return hashlib.sha256(desc.encode()).hexdigest()


def _empty_like(abstract: Any):
    zeros = np.zeros(abstract.shape, abstract.dtype)
    sharding = getattr(abstract, "sharding", None)
    # device_put, not a jitted zeros with out_shardings: for a size-0 array split over
    # several devices, jax 0.9's jit gives every shard the global shape, and reading the
    # array back (the restore's digest) then fails ("could not broadcast (4,512,0) into
    # (2,512,0)"), so a run on 2 devices could not resume.
    return jax.device_put(zeros, sharding) if sharding is not None else jax.numpy.asarray(zeros)


def _unflatten(flat: dict, abstract: Any) -> Any:
    leaves, treedef = jax.tree_util.tree_flatten(abstract)
    out = [flat[f"{i:05d}"] if f"{i:05d}" in flat else _empty_like(a) for i, a in enumerate(leaves)]
    return jax.tree_util.tree_unflatten(treedef, out)


def stable_json(x: Any) -> Any:
    """``x`` as plain JSON values, for identities (fingerprints, cache keys).

    Tuples become lists and NumPy scalars and arrays their values; anything else that JSON
    cannot hold is refused, never stringified: a ``repr`` may carry a memory address, and an
    identity built from it would differ from one process to the next.

    >>> import numpy as np
    >>> stable_json({"r": (0.1, np.float32(0.5)), "n": np.arange(2)})
    {'r': [0.1, 0.5], 'n': [0, 1]}
    >>> stable_json({"f": object()})
    Traceback (most recent call last):
    TypeError: cannot use a value of type object in a fingerprint (at ['f']); use plain numbers, strings, lists or dicts
    """
    def conv(v, path):
        if v is None or isinstance(v, (bool, int, str)):
            return v
        if isinstance(v, float):
            return v
        if isinstance(v, (np.generic, np.ndarray)):
            return np.asarray(v).tolist()
        if isinstance(v, os.PathLike):
            return os.fspath(v)
        if isinstance(v, (list, tuple)):
            return [conv(e, path + [i]) for i, e in enumerate(v)]
        if isinstance(v, dict):
            return {str(k): conv(e, path + [k]) for k, e in v.items()}
        raise TypeError(f"cannot use a value of type {type(v).__name__} in a fingerprint "
                        f"(at {path}); use plain numbers, strings, lists or dicts")

    return conv(x, [])



def fingerprint_diff(saved: dict, current: dict) -> list[str]:
    """Human-readable ``key: saved != current`` lines for every differing field."""
    keys = sorted(set(saved) | set(current))
    out = []
    for k in keys:
        a, b = saved.get(k, "<absent>"), current.get(k, "<absent>")
        if a != b:
            out.append(f"{k}: checkpoint has {a!r}, this run has {b!r}")
    return out


class Checkpointer:
    """Saves and restores training states under ``directory`` (``<run_dir>/checkpoints``).

    Args:
      directory: where the step directories go (created if needed).
      fingerprint: JSON-able dict identifying the configuration; stored with every save,
        compared on every restore.
      keep: how many of the latest checkpoints to keep (older ones are deleted).
      read_saved: maps a stored fingerprint to the form ``fingerprint`` has before they are
        compared (``TrainConfig.current_layout``: checkpoints of an older layout of the
        configuration); ``None`` compares them as they are.
    """

    def __init__(self, directory: str | os.PathLike, fingerprint: dict, keep: int = 3,
                 read_saved: Callable[[dict], dict] | None = None):
        self.directory = Path(directory).absolute()
        self.fingerprint = stable_json(fingerprint)
        self.read_saved = read_saved
        options = ocp.CheckpointManagerOptions(
            max_to_keep=keep,
            create=True,
            enable_async_checkpointing=False,  # save() returns once the step is durable
            cleanup_tmp_directories=True,  # drop leftovers of a save killed half-way
        )
        self._manager = ocp.CheckpointManager(
            self.directory, options=options, item_names=("state", "policy", "meta")
        )

    # ------------------------------------------------------------------ queries
    def all_steps(self) -> list[int]:
        self._manager.reload()
        return sorted(self._manager.all_steps())

    def latest_step(self) -> int | None:
        steps = self.all_steps()
        return steps[-1] if steps else None

    # ------------------------------------------------------------------ save
    def save(self, step: int, state: Any, policy: Any, extra_meta: dict | None = None) -> None:
        """Writes checkpoint ``step`` (an existing step of that number is replaced)."""
        meta = {
            "format_version": FORMAT_VERSION,
            "step": int(step),
            "fingerprint": self.fingerprint,
            "state_sha256": tree_digest(state),
            "state_structure": structure_id(state),
            "policy_structure": structure_id(policy),
            **stable_json(extra_meta or {}),
        }
        if step in self.all_steps():
            self._manager.delete(step)
        self._manager.save(
            step,
            args=ocp.args.Composite(
                state=ocp.args.StandardSave(_flatten(state)[0]),
                policy=ocp.args.StandardSave(_flatten(policy)[0]),
                meta=ocp.args.JsonSave(meta),
            ),
            force=True,
        )
        self._manager.wait_until_finished()

    # ------------------------------------------------------------------ restore
    def read_meta(self, step: int | None = None) -> dict:
        """The ``meta`` item of ``step`` (default latest), fingerprint checked."""
        step = self._resolve(step)
        try:
            meta = self._manager.restore(
                step, args=ocp.args.Composite(meta=ocp.args.JsonRestore())
            ).meta
        except Exception as e:  # noqa: BLE001 -- any read failure means unusable
            raise CheckpointCorruptedError(
                f"checkpoint {self.directory / str(step)} is corrupted or unreadable "
                f"(its meta item failed to load: {type(e).__name__}: {e})"
            ) from e
        if not isinstance(meta, dict) or "format_version" not in meta:
            raise CheckpointCorruptedError(
                f"checkpoint {self.directory / str(step)} has no valid meta item "
                f"(format_version {FORMAT_VERSION} expected)"
            )
        if meta["format_version"] not in READABLE_FORMATS:
            raise CheckpointMismatchError(
                f"checkpoint {self.directory / str(step)} has format_version "
                f"{meta['format_version']!r}, which this version of mjxreward cannot read "
                f"(it reads {list(READABLE_FORMATS)}); continue it with the mjxreward version "
                "that wrote it, or start a new run directory"
            )
        saved = meta.get("fingerprint", {})
        if self.read_saved is not None:
            saved = stable_json(self.read_saved(saved))
        diff = fingerprint_diff(saved, self.fingerprint)
        if diff:
            raise CheckpointMismatchError(
                f"checkpoint {self.directory / str(step)} was written by a different "
                "configuration and will not be loaded:\n  " + "\n  ".join(diff)
            )
        return meta

    def restore(self, abstract_state: Any, step: int | None = None) -> tuple[Any, dict]:
        """Restores the full state of ``step`` (default latest) onto the shardings of
        ``abstract_state`` (a pytree of ``jax.ShapeDtypeStruct`` with ``sharding``)."""
        step = self._resolve(step)
        meta = self.read_meta(step)
        self._check_structure(meta, "state_structure", abstract_state, step)
        state = self._restore_item(step, "state", abstract_state, "this run's state structure")
        self._check_tree(state, abstract_state, step)
        digest = meta.get("state_sha256")
        if digest is not None:
            got = tree_digest(state)
            if got is not None and got != digest:
                raise CheckpointCorruptedError(
                    f"checkpoint {self.directory / str(step)} is corrupted: the arrays read "
                    "back do not match the SHA-256 digest stored when it was saved"
                )
        return state, meta

    def _restore_item(self, step: int, item: str, abstract: Any, what: str) -> Any:
        """Reads item ``item`` of ``step`` onto ``abstract``'s shapes and shardings."""
        try:
            flat = self._manager.restore(
                step,
                args=ocp.args.Composite(**{item: ocp.args.StandardRestore(_flatten(abstract)[0])}),
            )[item]
            return _unflatten(flat, abstract)
        except Exception as e:  # noqa: BLE001
            raise CheckpointCorruptedError(
                f"checkpoint {self.directory / str(step)} is corrupted or does not match "
                f"{what} ({type(e).__name__}: {e})"
            ) from e

    def restore_policy(self, abstract_policy: Any, step: int | None = None) -> tuple[Any, dict]:
        """Restores only the ``policy`` item (normaliser and policy parameters)."""
        step = self._resolve(step)
        meta = self.read_meta(step)
        self._check_structure(meta, "policy_structure", abstract_policy, step)
        policy = self._restore_item(step, "policy", abstract_policy, "this network")
        self._check_tree(policy, abstract_policy, step)
        return policy, meta

    def close(self) -> None:
        self._manager.close()

    # ------------------------------------------------------------------ helpers
    def _resolve(self, step: int | None) -> int:
        steps = self.all_steps()
        if not steps:
            raise FileNotFoundError(f"no checkpoint in {self.directory}")
        if step is None:
            return steps[-1]
        if step not in steps:
            raise FileNotFoundError(f"no checkpoint {step} in {self.directory}; have {steps}")
        return step

    def _check_structure(self, meta: dict, key: str, abstract: Any, step: int) -> None:
        if meta.get("format_version") == 1:
            # Format 1's ids hashed memory addresses: not comparable. Its arrays are read by
            # leaf order instead, and _check_tree and the digest pin the structure.
            return
        if meta.get(key) != structure_id(abstract):
            raise CheckpointMismatchError(
                f"checkpoint {self.directory / str(step)} holds a differently structured "
                f"{key.split('_')[0]} than this run builds (different network, environment "
                "or seed count)"
            )

    def _check_tree(self, got: Any, want: Any, step: int) -> None:
        gs, ws = jax.tree_util.tree_structure(got), jax.tree_util.tree_structure(want)
        bad = gs != ws
        if not bad:
            for g, w in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(want)):
                if tuple(g.shape) != tuple(w.shape) or g.dtype != w.dtype:
                    bad = True
                    break
        if bad:
            raise CheckpointMismatchError(
                f"checkpoint {self.directory / str(step)} holds a differently shaped state "
                "than this run builds (different network, environment or seed count)"
            )
