"""The training loop's collaborators, each on its own: run directory, signal guard, progress."""

import json
import os
import signal
import threading
from typing import NamedTuple

import numpy as np
import pytest

from mjxreward.runner.config import TrainConfig
from mjxreward.runner.progress import Progress
from mjxreward.runner.rundir import RunDir, eval_rows, read_jsonl
from mjxreward.runner.signals import SignalGuard


def test_signal_guard_notes_the_signal_and_restores_the_old_handler():
    seen = []
    old = signal.signal(signal.SIGTERM, lambda s, f: seen.append(s))
    try:
        with SignalGuard() as guard:
            assert guard.received is None and guard.name is None
            os.kill(os.getpid(), signal.SIGINT)
        assert guard.received == signal.SIGINT and guard.name == "SIGINT" and seen == []
        os.kill(os.getpid(), signal.SIGTERM)  # the previous handler is back
        assert seen == [signal.SIGTERM]
    finally:
        signal.signal(signal.SIGTERM, old)


def test_disabled_or_off_main_thread_guard_installs_nothing():
    before = signal.getsignal(signal.SIGINT)
    with SignalGuard(enabled=False):
        assert signal.getsignal(signal.SIGINT) is before
    got = []

    def worker():
        with SignalGuard() as g:
            got.append((signal.getsignal(signal.SIGINT) is before, g.received))

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert got == [(True, None)]


def test_run_dir_cuts_rows_past_the_resumed_iteration(tmp_path):
    rows = [{"seed": 0, "iteration": i, "env_steps": 10 * i, "success_rate": 0.1 * i} for i in range(5)]
    (tmp_path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows) + '{"cut')
    d = RunDir(tmp_path)
    kept = d.open_metrics(iteration=2, steps_per_iteration=10, resumed=True)
    assert kept == rows[:3]
    d.append([{"seed": 0, "iteration": 3, "env_steps": 30, "success_rate": 0.7}])
    d.close()
    assert [r["iteration"] for r in read_jsonl(tmp_path / "metrics.jsonl")] == [0, 1, 2, 3]
    assert any((tmp_path / "tb").iterdir())  # TensorBoard events


def test_run_dir_off_process_zero_writes_nothing(tmp_path):
    d = RunDir(tmp_path, enabled=False)
    assert d.open_metrics(0, 10, resumed=False) == []
    d.append([{"seed": 0, "iteration": 0, "env_steps": 0}])
    d.write_curve([], "t", print)
    assert list(tmp_path.iterdir()) == []
    assert RunDir(None).metrics_path is None


def test_a_failing_learning_curve_is_logged_not_raised(tmp_path):
    logged = []
    RunDir(tmp_path).write_curve([{"no": "columns"}], "t", logged.append)
    assert len(logged) == 1 and logged[0].startswith("learning curve not written: ")


def test_eval_rows_put_the_task_metrics_first_then_the_rest_sorted():
    cfg = TrainConfig(seeds=2, seed=7, num_envs=4, unroll_length=5, num_minibatches=2)
    ev = {"reward_sparse": np.array([1.0, 2.0]), "return": np.array([3.0, 4.0]),
          "success_rate": np.array([0.0, 1.0]), "a_term": np.array([5.0, 6.0])}
    rows = eval_rows(cfg, ev, iteration=2, wall=9.87654)
    assert list(rows[0]) == ["seed", "seed_index", "iteration", "env_steps", "success_rate",
                             "return", "a_term", "reward_sparse", "wall_time"]
    assert rows[1]["seed"] == 8 and rows[1]["env_steps"] == 40 and rows[1]["a_term"] == 6.0
    assert rows[0]["wall_time"] == 9.877


def test_progress_prints_lines_with_rate_and_eta_off_a_terminal(capsys):
    p = Progress(total_steps=1000, start_steps=0)
    p.update(500, 0.5, "iter 1")
    p.update(600)  # no line: nothing printed off a terminal
    Progress(1000, 0, enabled=False).update(10, 0.1, "hidden")
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 1 and out[0].startswith("iter 1  ") and "steps/s  ETA " in out[0]


class _ToyEvalEnv:
    """A batched env whose reset ignores the key (like the paper scenes' fixed start pose)."""

    def reset(self, keys):
        import jax.numpy as jnp
        from brax.envs.base import State

        e = keys.shape[0]
        zero = jnp.zeros(e)
        return State(None, jnp.zeros((e, 2)), zero, zero, {"success": zero, "distance": zero + 1.0})

    def step(self, s, action):
        import jax.numpy as jnp

        obs = s.obs + action
        dist = jnp.linalg.norm(obs - 1.0, axis=-1)
        done = (dist < 0.5).astype(jnp.float32)
        return s.replace(obs=obs, reward=-dist, done=done,
                         metrics={"success": done, "distance": dist})


def test_eval_rollout_batches_the_episode_once_under_a_seed_vmap(monkeypatch):
    """vmap over seeds of an evaluation whose start state ignores the key: ``lax.scan``
    batches the episode body once (not twice, as when its carry starts seed-independent),
    and every seed's figures equal its own unbatched rollout."""
    import jax
    import jax.numpy as jnp
    from jax._src.interpreters import batching

    from mjxreward.runner.rollout import eval_rollout

    env, gains = _ToyEvalEnv(), jnp.array([0.1, 0.3, 0.6])

    def per_seed(gain, key):
        return eval_rollout(env, lambda o: gain * (1.0 - o), key, episodes=4, episode_length=6)

    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    passes = []
    real = batching.batch_jaxpr
    monkeypatch.setattr(batching, "batch_jaxpr", lambda *a, **k: passes.append(1) or real(*a, **k))
    batched = jax.jit(jax.vmap(per_seed))(gains, keys)
    assert len(passes) == 1
    monkeypatch.undo()
    for i in range(3):
        one = per_seed(gains[i], keys[i])
        for name, value in one.items():
            np.testing.assert_array_equal(np.asarray(batched[name][i]), np.asarray(value), err_msg=name)
    # gain 0.6 reaches the goal (distance < 0.5) within 6 steps; gain 0.1 does not
    assert float(batched["success"][2].mean()) == 1.0 and float(batched["success"][0].mean()) == 0.0


def test_a_recorded_rollout_keeps_every_step_and_the_same_figures():
    """``eval_rollout`` with ``record`` (the program of ``evaluate`` and ``record_episode``):
    the per-episode figures equal the unrecorded rollout's; the trace starts at the reset,
    holds ``record`` of every step, the env's own ``done`` (the time limit's left out);
    ``held`` repeats each episode's last step, where its figures were taken."""
    import jax
    import jax.numpy as jnp
    from brax.envs.wrappers import training as brax_wrappers

    from mjxreward.envs import make_toy
    from mjxreward.runner.rollout import eval_rollout, held, masked_episodes

    T, E = 6, 8
    env = brax_wrappers.EpisodeWrapper(brax_wrappers.VmapWrapper(make_toy()), T, 1)
    starts = jax.random.split(jax.random.PRNGKey(3), E)
    toward = lambda obs: jnp.clip(3 * obs[..., 2:], -1, 1)  # noqa: E731  (0.1 per step at most)
    plain = jax.jit(lambda k: eval_rollout(env, toward, k, E, T, starts=k))(starts)
    figures, trace = jax.device_get(jax.jit(lambda k: eval_rollout(
        env, toward, k, E, T, starts=k, record=lambda s: {"pos": s.pipeline_state["pos"]}))(starts))
    assert set(figures) == set(plain)
    for name in plain:
        np.testing.assert_array_equal(figures[name], np.asarray(plain[name]), err_msg=name)
    assert trace["pos"].shape == (T + 1, E, 2) and trace["on"].shape == (T, E)
    assert trace["done"].shape == (T + 1, E) and trace["metrics"]["distance"].shape == (T + 1, E)
    reset = jax.vmap(make_toy().reset)(starts)
    np.testing.assert_array_equal(trace["pos"][0], np.asarray(reset.pipeline_state["pos"]))
    ended = figures["success"] > 0
    assert ended.any() and not ended.all()  # both kinds of episode in the test
    steps = trace["on"].sum(0)  # steps each episode took
    np.testing.assert_array_equal(steps, figures["episode_length"])
    # The env's done: 1 at a success's step, 0 at a time limit (EpisodeWrapper's done is 1).
    np.testing.assert_array_equal(trace["done"][steps, np.arange(E)], ended.astype(np.float32))
    h = held(trace)
    assert "on" not in h
    for i in range(E):
        np.testing.assert_array_equal(h["pos"][steps[i]:, i], np.repeat(trace["pos"][steps[i]:steps[i] + 1, i], T + 1 - steps[i], 0))
        np.testing.assert_array_equal(h["pos"][:steps[i] + 1, i], trace["pos"][:steps[i] + 1, i])
        assert h["metrics"]["distance"][-1, i] == figures["distance"][i]  # the figure's step
    with pytest.raises(ValueError, match="cannot stop early"):
        masked_episodes(env.step, reset, lambda o, _: o, lambda a, *_: a, 0, jnp.arange(3),
                        until_done=True, emit=lambda ns, on: on)


def test_flat_layout_keeps_each_mesh_block_contiguous_and_inverts():
    """For every (seed, env) block of a mesh, its rows of the flat batch are one contiguous
    run, the blocks in the mesh's device order; per_seed undoes flat."""
    import itertools

    import jax.numpy as jnp

    from mjxreward.runner.program import FlatLayout

    # NumPy arrays (the layout uses array methods alone): 100 shapes without 100 compiles.
    # A JAX array takes the same methods: the first case checks it gives the same rows.
    lay = FlatLayout(4, 8, 2, 4)
    x = np.arange(4 * 8 * 3).reshape(4, 8, 3)
    assert isinstance(lay.flat(x), np.ndarray)
    assert (np.asarray(lay.flat(jnp.asarray(x))) == lay.flat(x)).all()
    assert (np.asarray(lay.per_seed(jnp.asarray(lay.flat(x)))) == x).all()

    for seeds, n, ds, de in itertools.product((1, 2, 3, 4, 6), (2, 4, 8), (1, 2, 3), (1, 2, 4)):
        if seeds % ds or n % de:
            continue
        lay = FlatLayout(seeds, n, ds, de)
        s_idx, e_idx = np.meshgrid(np.arange(seeds), np.arange(n), indexing="ij")
        x = np.stack([s_idx, e_idx], -1)  # x[s, e] = (s, e)
        flat = lay.flat(x)
        block = (flat[:, 0] // (seeds // ds)) * de + flat[:, 1] // (n // de)  # device of each row
        assert (np.diff(block) >= 0).all() and len(np.unique(block)) == ds * de, (seeds, n, ds, de)
        assert (lay.per_seed(lay.flat(x)) == x).all()
        if ds == de == 1:
            assert (flat == x.reshape(seeds * n, 2)).all()  # plain seed-major


def test_a_cell_of_curves_alone_has_no_policy_to_load(tmp_path):
    """An imported or shared cell holds curves, not checkpoints: loading its policy is a
    one-line refusal that says where the curves came from (not a KeyError)."""
    from mjxreward.runner.policy import load_policy_params

    (tmp_path / "config.json").write_text(json.dumps(
        {"config": TrainConfig(scene="A").to_dict(), "imported_from": "results/table5"}))
    with pytest.raises(ValueError) as e:
        load_policy_params(tmp_path)
    assert str(e.value) == (f"{str(tmp_path)!r} holds no trained policy: its config.json records "
                            "curves copied from results/table5, without checkpoints")


def test_a_policys_weights_are_arguments_of_the_program_not_constants():
    """Two seeds' policies (one forward pass, other weights) lower to the same program
    text, so one compiled program (and one persistent-cache entry) serves both; the same
    weights closed over as before are folded into the text, one program per policy."""
    import jax
    import jax.numpy as jnp

    from mjxreward.runner.inference import Policy, as_policy

    def forward(w, obs):
        return jnp.tanh(obs @ w)

    w0, w1 = jnp.full((4, 2), 0.25), jnp.full((4, 2), -0.5)
    obs = jnp.ones((3, 4))
    run = jax.jit(lambda policy, o: policy(o) * 2.0)
    a, b = Policy(w0, forward), Policy(w1, forward)
    assert run.lower(a, obs).as_text() == run.lower(b, obs).as_text()
    np.testing.assert_allclose(run(b, obs), 2 * np.tanh(np.ones((3, 4)) @ np.asarray(w1)), rtol=1e-6)
    assert run._cache_size() == 1  # b reused a's program
    closed = [jax.jit(lambda o, w=w: forward(w, o) * 2.0).lower(obs).as_text() for w in (w0, w1)]
    assert closed[0] != closed[1]
    # A plain callable passes through as a policy without weights, and the same callable
    # gives the same tree structure (no new trace).
    f = lambda o: jnp.tanh(o[..., :2])  # noqa: E731
    assert jax.tree.structure(as_policy(f)) == jax.tree.structure(as_policy(f))
    np.testing.assert_allclose(run(as_policy(f), obs), 2 * np.tanh(np.ones((3, 2))), rtol=1e-6)


def test_masked_episodes_until_done_gives_the_scan_and_stops_with_the_last_episode():
    """A count-down env: episode i is done after steps[i] steps. Stopping once every
    episode is done gives the scan's held states and folds; a fold that counts its calls
    (regardless of ``on``) shows the loop ran max(steps) times, not the 10 of ``xs``."""
    import jax
    import jax.numpy as jnp

    from mjxreward.runner.rollout import masked_episodes

    class S(NamedTuple):
        obs: jax.Array
        left: jax.Array
        done: jax.Array

    def step(s, a):
        left = s.left - 1
        return S(s.obs + a, left, (left <= 0).astype(jnp.float32))

    start = S(jnp.zeros(3), jnp.array([2, 4, 3]), jnp.zeros(3))

    def fold(acc, ns, on, x):
        total, calls = acc
        return total + jnp.where(on, ns.obs * x, 0.0), calls + 1

    def run(until):
        return jax.jit(lambda s: masked_episodes(step, s, lambda obs, x: jnp.ones(3), fold,
                                                 (jnp.zeros(3), 0), jnp.arange(10.0), hold=True,
                                                 until_done=until))(start)

    (s_scan, (tot_scan, n_scan)), (s_loop, (tot_loop, n_loop)) = run(False), run(True)
    np.testing.assert_array_equal(s_loop.obs, s_scan.obs)
    np.testing.assert_array_equal(s_loop.obs, [2.0, 4.0, 3.0])  # held at each episode's end
    np.testing.assert_array_equal(tot_loop, tot_scan)
    np.testing.assert_array_equal(tot_loop, [0 * 1 + 1 * 2, 0 + 2 + 6 + 12, 0 + 2 + 6])
    assert (int(n_scan), int(n_loop)) == (10, 4)


def test_the_runner_calls_an_envs_iteration_hooks_and_knows_no_arm(tmp_path):
    """Any Brax env may offer ``between_iterations`` (once per training iteration, per
    seed) and ``iteration_metrics`` (logged with each evaluation): a toy env counts its
    iterations in its state, and the rows carry the count. Nothing arm-specific is
    needed, which is how the arm's layout curriculum reaches the runner."""
    import jax.numpy as jnp

    from mjxreward import runner
    from mjxreward.envs import register_scene
    from mjxreward.envs.toy import ToyReach

    class Counting(ToyReach):
        def reset(self, rng):
            s = super().reset(rng)
            return s.replace(info={**s.info, "paced": jnp.zeros(())})

        def between_iterations(self, env_state, env_steps):
            info = {**env_state.info, "paced": env_state.info["paced"] + 1.0}
            assert env_steps.shape == ()  # one seed's
            return env_state.replace(info=info), {"paced": info["paced"][0]}

        def iteration_metrics(self, env_state):
            return {"paced": env_state.info["paced"][0]}

    register_scene("toy_counting", lambda reward="position", reward_overrides=None, **kw:
                   Counting(reward, **kw))
    cfg = TrainConfig(scene="toy_counting", reward="position", seeds=2, num_envs=8,
                      unroll_length=4, num_minibatches=2, timesteps=32 * 4, eval_interval=2,
                      eval_episodes=2, episode_length=50, policy_hidden=(8,), value_hidden=(8,))
    run = runner.train(cfg, run_dir=tmp_path / "run", verbose=False)
    assert [(r["iteration"], r["paced"]) for r in run.history if r["seed"] == 1] == [
        (0, 0.0), (2, 2.0), (4, 4.0)]
