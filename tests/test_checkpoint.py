"""Checkpointer unit tests: round trip (zero-size leaves included), keep-k, refusals."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxreward import checkpoint as C

pytestmark = pytest.mark.xdist_group("train")


def _tree():
    return {"a": jnp.arange(3.0), "empty": jnp.zeros((2, 0)), "key": jax.random.PRNGKey(0),
            "n": jnp.int32(7)}


def _abstract(t):
    return jax.tree.map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=a.sharding), t)


def test_round_trip_keeps_last_k_and_zero_size_leaves(tmp_path):
    c = C.Checkpointer(tmp_path, {"scene": "A"}, keep=2)
    for step in (1, 2, 3):
        c.save(step, _tree(), {"p": jnp.ones(2) * step}, {"wall_time": 1.5})
    assert c.all_steps() == [2, 3]
    state, meta = c.restore(_abstract(_tree()))
    assert meta["step"] == 3 and meta["wall_time"] == 1.5
    for x, y in zip(jax.tree.leaves(state), jax.tree.leaves(_tree())):
        assert x.shape == y.shape and x.dtype == y.dtype and np.array_equal(x, y)
    pol, _ = c.restore_policy(_abstract({"p": jnp.ones(2)}), step=2)
    assert np.array_equal(pol["p"], [2.0, 2.0])


def test_fingerprint_mismatch_and_structure_mismatch(tmp_path):
    C.Checkpointer(tmp_path, {"scene": "A", "reward": "sa"}).save(1, _tree(), {"p": jnp.ones(1)})
    with pytest.raises(C.CheckpointMismatchError, match="reward: checkpoint has 'sa', this run has 'sparse'"):
        C.Checkpointer(tmp_path, {"scene": "A", "reward": "sparse"}).read_meta()
    other = dict(_tree(), a=jnp.arange(4.0))
    with pytest.raises(C.CheckpointMismatchError, match="differently structured state"):
        C.Checkpointer(tmp_path, {"scene": "A", "reward": "sa"}).restore(_abstract(other))


def test_missing_checkpoint(tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        C.Checkpointer(tmp_path, {}).restore(_abstract(_tree()))
