"""Orbax checkpoints of the full training state, refused when corrupted or mismatched.

A checkpoint step directory holds three items, written atomically by orbax (to a
temporary directory renamed on success, so a crash mid-save leaves the previous
checkpoints intact and no half-written step visible):

* ``state`` -- the whole :class:`mjxreward.training.TrainState` of every seed: network
  parameters, optimiser state, observation normaliser, RNG keys, iteration counter and the
  environment batch (so a resumed run is bit-identical to an uninterrupted one);
* ``policy`` -- just the normaliser and policy parameters (what :func:`load_policy`
  needs, readable without rebuilding the environment);
* ``meta`` -- JSON: the run's *fingerprint* (scene, reward, algorithm, network, every
  setting that changes the state's meaning), the iteration, and a SHA-256 digest of every
  array of ``state``.

On restore the fingerprint must equal the caller's (else :class:`CheckpointMismatchError`
lists the differing fields) and the digest must match the arrays read back (else
:class:`CheckpointCorruptedError`); unreadable files raise the latter too. Both are
``ValueError`` subclasses. Nothing is ever loaded silently.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

FORMAT_VERSION = 1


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


def _structure_id(tree: Any) -> str:
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    desc = str(treedef) + "|" + ";".join(f"{tuple(x.shape)}:{np.dtype(x.dtype)}" for x in leaves)
    return hashlib.sha256(desc.encode()).hexdigest()


def _empty_like(abstract: Any):
    sharding = getattr(abstract, "sharding", None)
    fn = lambda: jax.numpy.zeros(abstract.shape, abstract.dtype)  # noqa: E731
    return jax.jit(fn, out_shardings=sharding)() if sharding is not None else fn()


def _unflatten(flat: dict, abstract: Any) -> Any:
    leaves, treedef = jax.tree_util.tree_flatten(abstract)
    out = [flat[f"{i:05d}"] if f"{i:05d}" in flat else _empty_like(a) for i, a in enumerate(leaves)]
    return jax.tree_util.tree_unflatten(treedef, out)


def _jsonable(x: Any) -> Any:
    return json.loads(json.dumps(x, default=str))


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
    """

    def __init__(self, directory: str | os.PathLike, fingerprint: dict, keep: int = 3):
        self.directory = Path(directory).absolute()
        self.fingerprint = _jsonable(fingerprint)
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
            "state_structure": _structure_id(state),
            "policy_structure": _structure_id(policy),
            **_jsonable(extra_meta or {}),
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
        if not isinstance(meta, dict) or meta.get("format_version") != FORMAT_VERSION:
            raise CheckpointCorruptedError(
                f"checkpoint {self.directory / str(step)} has no valid meta item "
                f"(format_version {FORMAT_VERSION} expected)"
            )
        diff = fingerprint_diff(meta.get("fingerprint", {}), self.fingerprint)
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
        if meta.get(key) != _structure_id(abstract):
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
