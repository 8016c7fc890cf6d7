"""Checkpointer unit tests: round trip (zero-size leaves included), keep-k, refusals."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from mjxreward.runner import checkpoint as C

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


# ------------------------------------------------------------------ structure ids


@struct.dataclass
class _WithStatic:
    """Like MJX's dataclasses: a static field holding an object whose repr has an address."""

    x: jax.Array
    handle: object = struct.field(pytree_node=False, default=None)


def test_structure_id_ignores_object_identity_and_sees_meaning():
    a = C.structure_id(_WithStatic(jnp.zeros(3), object()))
    b = C.structure_id(_WithStatic(jnp.ones(3), object()))
    assert "0x" in str(jax.tree_util.tree_structure(_WithStatic(jnp.zeros(3), object())))
    assert a == b  # the repr of the treedef differs, the id does not
    assert a != C.structure_id(_WithStatic(jnp.zeros(4), object()))  # shape
    assert a != C.structure_id(_WithStatic(jnp.zeros(3, jnp.int32), object()))  # dtype
    assert C.structure_id({"a": jnp.zeros(2)}) != C.structure_id({"b": jnp.zeros(2)})  # key path


def test_stable_json_refuses_what_it_cannot_name():
    assert C.stable_json({"t": (1, 2.5), "a": np.float32(0.25)}) == {"t": [1, 2.5], "a": 0.25}
    with pytest.raises(TypeError, match=r"type object in a fingerprint \(at \['x', 1\]\)"):
        C.stable_json({"x": [1, object()]})


def _rewrite_meta(step_dir, **changes):
    files = [f for f in (step_dir / "meta").rglob("*") if f.is_file()]
    for f in files:
        try:
            meta = json.loads(f.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            continue
        if isinstance(meta, dict) and "format_version" in meta:
            meta.update(changes)
            f.write_text(json.dumps(meta))
            return
    raise AssertionError(f"no meta file under {step_dir}")


def test_format_1_checkpoint_restores_by_leaf_order_and_is_checked(tmp_path):
    # Format 1 stored a structure id hashed from the treedef's repr (addresses included).
    c = C.Checkpointer(tmp_path, {"scene": "A"})
    c.save(1, _tree(), {"p": jnp.ones(2)})
    _rewrite_meta(tmp_path / "1", format_version=1, state_structure="0x7f-address-derived",
                  policy_structure="0x7f-other")
    state, meta = c.restore(_abstract(_tree()))
    assert meta["format_version"] == 1
    assert all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(state), jax.tree.leaves(_tree())))
    pol, _ = c.restore_policy(_abstract({"p": jnp.ones(2)}))
    assert np.array_equal(pol["p"], [1.0, 1.0])
    with pytest.raises(C.CheckpointError):  # a different shape still cannot slip through
        c.restore(_abstract(dict(_tree(), a=jnp.arange(4.0))))


def test_unknown_format_is_refused_with_a_way_forward(tmp_path):
    c = C.Checkpointer(tmp_path, {"scene": "A"})
    c.save(1, _tree(), {"p": jnp.ones(2)})
    _rewrite_meta(tmp_path / "1", format_version=99)
    with pytest.raises(C.CheckpointMismatchError, match=r"format_version 99.*reads \[1, 2\].*new run"):
        c.restore(_abstract(_tree()))


_IDS_CHILD = """
import json, sys
from mjxreward import runner
from mjxreward.runner import checkpoint
if sys.argv[1] == "other-first":  # a different allocation history before the same build
    runner.make_program(runner.TrainConfig(scene="B", reward="sparse", seeds=1, num_envs=4),
                          cache=False)
base = runner.TrainConfig(scene="A", reward="sa", seeds=2, num_envs=4, num_minibatches=2,
                            policy_hidden=(8,), value_hidden=(8,))
ids = {name: checkpoint.structure_id(runner.make_program(cfg, cache=False).abstract_state)
       for name, cfg in [("base", base), ("again", base),
                         ("hidden", base.replace(policy_hidden=(16,))),
                         ("seeds", base.replace(seeds=3)),
                         ("curriculum", base.replace(env_overrides={
                             "randomize": "workspace", "curriculum": {"threshold": 0.5}}))]}
print("IDS", json.dumps(ids))
"""


@pytest.mark.xdist_group("cli")
def test_scene_a_structure_id_is_the_same_in_two_processes(tmp_path):
    """The MJX state of one config gets one id across processes with different allocation
    histories (format 1 hashed addresses here), and another id for another network or
    seed count. The workspace curriculum's state (its level in the env's info) too: its
    crash-and-resume test in tests/test_workspace_env.py resumes in the process that wrote."""
    import subprocess
    import sys

    script = tmp_path / "ids.py"
    script.write_text(_IDS_CHILD)
    out = []
    for mode in ("plain", "other-first"):
        p = subprocess.run([sys.executable, str(script), mode], capture_output=True, text=True,
                           timeout=600)
        assert p.returncode == 0, p.stderr[-3000:]
        out.append(json.loads(p.stdout.split("IDS ", 1)[1]))
    first, second = out
    assert first == second
    assert first["base"] == first["again"]
    assert len({first["base"], first["hidden"], first["seeds"], first["curriculum"]}) == 4
