"""mjxreward.runner.traced: a program's traced form kept on disk, loaded by the next
program of the same configuration instead of a trace, and computing the same bits."""

import jax
import jax.numpy as jnp

from mjxreward import _exported, runner
from mjxreward.envs import make_env, make_toy, register_scene
from mjxreward.runner import traced
from mjxreward.runner.checkpoint import tree_digest
from mjxreward.runner.program import make_program

register_scene("toy", make_toy)
CFG = runner.TrainConfig(scene="toy", reward="position", seeds=2, num_envs=8, unroll_length=5,
                         num_minibatches=2, policy_hidden=(8,), value_hidden=(8,), eval_episodes=2,
                         episode_length=20)


def _digest(program, iterations=3) -> str:
    """Every bit of the state, metrics and evaluation after ``iterations`` from the init."""
    state = program.init()
    for _ in range(iterations):
        state, metrics = program.step(state)
    return tree_digest((state, metrics, program.evaluate(state)))


def test_a_second_program_loads_its_traced_form_and_computes_the_same_bits(tmp_path, monkeypatch):
    monkeypatch.setenv("MJXREWARD_TRACE_STORE", str(tmp_path))
    first = make_program(CFG, cache=False).compile()
    assert (first._step.loaded, first._eval.loaded) == (False, False)
    assert first._step.exported and first._eval.exported
    assert len(list(tmp_path.glob("*.jaxexp"))) == 2  # the training step and the evaluation
    want = _digest(first)

    def no_trace(*args, **kwargs):
        raise AssertionError("traced again")

    with monkeypatch.context() as m:  # the second program traces neither of them
        m.setattr(jax.export, "export", no_trace)
        second = make_program(CFG, cache=False).compile()
    assert (second._step.loaded, second._eval.loaded) == (True, True)
    assert second._step.metric_names == first._step.metric_names
    assert _digest(second) == want
    # No store: the program is still compiled from its exported form, so the bits are the same.
    monkeypatch.setenv("MJXREWARD_TRACE_STORE", "0")
    third = make_program(CFG, cache=False).compile()
    assert not third._step.loaded and _digest(third) == want


def test_an_unreadable_entry_is_traced_again_and_replaced(tmp_path, monkeypatch):
    monkeypatch.setenv("MJXREWARD_TRACE_STORE", str(tmp_path))
    make_program(CFG, cache=False).compile()
    for entry in tmp_path.glob("*.jaxexp"):
        entry.write_bytes(b"torn")
    again = make_program(CFG, cache=False).compile()
    assert not again._step.loaded and not again._eval.loaded
    assert all(len(e.read_bytes()) > 1000 for e in tmp_path.glob("*.jaxexp"))
    assert make_program(CFG, cache=False).compile()._step.loaded


def test_the_key_covers_what_a_program_is_made_of(monkeypatch):
    leaves = [jax.ShapeDtypeStruct((2, 3), jnp.float32)]
    key = traced.store_key(("step", 1), leaves)
    assert key == traced.store_key(("step", 1), leaves)
    assert key != traced.store_key(("eval", 1), leaves)
    assert key != traced.store_key(("step", 1), [jax.ShapeDtypeStruct((2, 4), jnp.float32)])
    assert key != traced.store_key(("step", 1), [jax.ShapeDtypeStruct((2, 3), jnp.int32)])
    monkeypatch.setattr(_exported, "source_fingerprint", lambda: "other source")
    assert key != traced.store_key(("step", 1), leaves)
    # The configuration is part of the program's key; another network gives another.
    one = make_program(CFG, cache=False)._store_key()
    assert one == make_program(CFG, cache=False)._store_key()
    assert one != make_program(CFG.replace(policy_hidden=(16,)), cache=False)._store_key()


def test_a_program_the_config_does_not_name_is_never_stored(tmp_path, monkeypatch):
    monkeypatch.setenv("MJXREWARD_TRACE_STORE", str(tmp_path))
    # An env given by the caller may differ from the one the config names.
    given = make_program(CFG, env=make_env(CFG))
    assert given._store_key() is None
    # A scene registered from outside the package: its source is not in the key.
    register_scene("toy_elsewhere", lambda *a, **kw: make_toy(*a, **kw))
    elsewhere = make_program(CFG.replace(scene="toy_elsewhere"), cache=False)
    assert elsewhere._store_key() is None
    elsewhere.compile()
    assert elsewhere._step.exported and not list(tmp_path.glob("*.jaxexp"))


def test_the_store_follows_the_compilation_cache_unless_told(tmp_path, monkeypatch):
    monkeypatch.delenv("MJXREWARD_TRACE_STORE", raising=False)
    monkeypatch.setattr(_exported, "_compilation_cache_dir", lambda: str(tmp_path))
    assert _exported.store_dir() == tmp_path / "mjxreward-traced"
    monkeypatch.setenv("MJXREWARD_TRACE_STORE", str(tmp_path / "mine"))
    assert _exported.store_dir() == tmp_path / "mine"
    monkeypatch.setenv("MJXREWARD_TRACE_STORE", "0")
    assert _exported.store_dir() is None
