"""mjxreward.envs.physics: MJX's physics batched once for every batch shape, kept on disk for
the next process. (On MJX's kinematics, which compiles in seconds; the
step goes the same way, and tests/test_env.py checks it against native MuJoCo.)"""

import os
import pathlib
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from mjxreward.envs import make, physics
from mjxreward.runner.checkpoint import tree_digest


def _states(env, n):
    """``n`` different MJX ``Data`` of the scene (random joint angles), stacked."""
    d = env.reset(jax.random.PRNGKey(0)).pipeline_state
    q = jax.random.uniform(jax.random.PRNGKey(1), (n, d.qpos.shape[0]), minval=-1.0, maxval=1.0)
    return jax.vmap(lambda qi: d.replace(qpos=qi))(q)


def test_seeds_of_envs_give_the_flat_batchs_bits_and_mjxs_own_values(monkeypatch):
    monkeypatch.setattr(physics, "_MODULES", {})
    monkeypatch.setattr(physics, "_KEYS", {})
    env = make("A", "sa")
    kin = physics.batched(mjx.kinematics, "kinematics")
    model, flat = env.mjx_model, _states(env, 6)
    want = jax.jit(jax.vmap(kin, in_axes=(None, 0)))(model, flat)
    # Seeds of envs (two vmap levels): merged into one batch of the same module.
    nested = jax.tree.map(lambda x: x.reshape((2, 3, *x.shape[1:])), flat)
    got = jax.jit(jax.vmap(jax.vmap(kin, in_axes=(None, 0)), in_axes=(None, 0)))(model, nested)
    assert tree_digest(jax.tree.map(lambda x: x.reshape((6, *x.shape[2:])), got)) == tree_digest(want)
    assert len(physics._MODULES) == 1  # one module for both shapes (a lone env: tests/test_env.py)
    # MJX's own kinematics (its trace, batched by vmap) to float32 rounding: the exported
    # module is another compilation of the same operations.
    plain = jax.jit(jax.vmap(mjx.kinematics, in_axes=(None, 0)))(model, flat)
    for a, b in zip(jax.tree.leaves(want), jax.tree.leaves(plain)):
        b = np.asarray(b)
        np.testing.assert_allclose(np.asarray(a), b, rtol=0, atol=2e-6 * (1 + np.abs(b).max(initial=0)))
    np.testing.assert_allclose(want.site_xpos, plain.site_xpos, atol=1e-6)  # m


def test_a_batched_model_takes_mjxs_own_vmap():
    env = make("A", "sa")
    kin = physics.batched(mjx.kinematics, "kinematics")
    # Two models differing in a link's offset: batched model arrays.
    offset = env.mjx_model.body_pos
    models = jax.tree.map(lambda x: jnp.stack([x, x]), env.mjx_model)
    models = models.replace(body_pos=jnp.stack([offset, offset.at[2, 2].add(0.1)]))
    data = _states(env, 2)
    got = jax.jit(jax.vmap(kin))(models, data)
    want = jax.jit(jax.vmap(jax.jit(mjx.kinematics)))(models, data)
    assert tree_digest(got) == tree_digest(want)
    assert not np.allclose(got.site_xpos[0], got.site_xpos[1])
    # Models of batches of envs (the model batched at the outer level only): each model
    # steps its own envs, as MJX's own vmap does it.
    envs = jax.tree.map(lambda x: jnp.stack([x, x[::-1]]), _states(env, 3))  # (2 models, 3 envs)
    per_env = jax.vmap(kin, in_axes=(None, 0))
    got = jax.jit(jax.vmap(per_env))(models, envs)
    want = jax.jit(jax.vmap(jax.vmap(jax.jit(mjx.kinematics), in_axes=(None, 0))))(models, envs)
    np.testing.assert_allclose(got.site_xpos, want.site_xpos, rtol=0, atol=1e-6)
    assert not np.allclose(got.site_xpos[0, 0], got.site_xpos[1, 2])  # another model, same pose


def test_the_key_follows_what_the_physics_computes():
    a, b = make("A", "sa"), make("B", "sa")
    one = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype),
                       a.reset(jax.random.PRNGKey(0)).pipeline_state)
    key_a, _ = physics.module_key(mjx.kinematics, "kinematics", a.mjx_model, one)
    # Another reward of the scene: the same physics, the same module.
    other = make("A", "position")
    assert physics.module_key(mjx.kinematics, "kinematics", other.mjx_model, one)[0] == key_a
    assert physics.module_key(mjx.step, "step", a.mjx_model, one)[0] != key_a
    one_b = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype),
                         b.reset(jax.random.PRNGKey(0)).pipeline_state)
    assert physics.module_key(mjx.kinematics, "kinematics", b.mjx_model, one_b)[0] != key_a


CHILD = """
import sys
import jax
from mjxreward.envs import make, physics
from mjxreward.runner.checkpoint import tree_digest

def refuse(*args, **kwargs):
    raise AssertionError("the physics was exported again")

if sys.argv[1] == "load":
    jax.export.export = refuse
env = make("A", "sa")
states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(3), 5))
print(tree_digest(states.pipeline_state))
"""


def test_a_fresh_process_loads_the_stored_physics_and_computes_the_same_bits(tmp_path):
    """A batch of resets (MJX's kinematics) in two processes sharing a store: the second
    exports nothing and gets the first one's bits."""
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    env = dict(os.environ, MJXREWARD_TRACE_STORE=str(tmp_path / "store"))

    def child(mode):
        p = subprocess.run([sys.executable, str(script), mode], capture_output=True, text=True,
                           env=env, timeout=600)
        assert p.returncode == 0, p.stderr[-3000:]
        return p.stdout.strip().splitlines()[-1]

    first = child("export")
    stored = sorted(f.name.split("-")[1] for f in pathlib.Path(tmp_path / "store").glob("physics-*.jaxexp"))
    assert stored == ["kinematics"]
    assert child("load") == first
