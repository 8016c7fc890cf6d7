"""Training loop: end to end, resume after SIGKILL, SIGTERM, devices, NaNs, bad checkpoints.

Runs on the tiny pure-JAX reaching task of :mod:`mjxreward.envs.toy` (compiles in
seconds); the MJX scenes are exercised by ``make train`` and the benchmark. Programs are
cached per process by config, so the tests share compiles through module-scope fixtures
and the persistent compilation cache (children inherit it).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import jax

from mjxreward.runner import checkpoint as ckpt_lib
from mjxreward.runner.rundir import CLOCK_COLUMNS, read_run_config
import mjxreward
from mjxreward import runner
from mjxreward.envs import register_scene
from mjxreward.envs.toy import make_toy

pytestmark = pytest.mark.xdist_group("train")

register_scene("toy", make_toy)

BASE = dict(
    scene="toy", reward="position", seeds=2, num_envs=32, unroll_length=8, num_minibatches=2,
    num_epochs=2, policy_hidden=(32, 32), value_hidden=(32, 32), learning_rate=3e-3,
    episode_length=30, eval_episodes=16, eval_interval=5, checkpoint_interval=5,
    checkpoint_keep=2,
)
ITERS = 40
CFG = runner.TrainConfig(**BASE, timesteps=256 * ITERS)
REPO = Path(__file__).resolve().parent.parent
ZSTD_MAGIC = bytes.fromhex("28b52ffd")  # RFC 8878, section 3.1.1


def _child_env(extra_xla: str = "") -> dict:
    env = dict(os.environ)
    env["JAX_PLATFORMS"] = "cpu"
    env.setdefault("JAX_COMPILATION_CACHE_DIR", str(REPO / ".jax_cache"))
    env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0.5"
    if extra_xla:
        env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + extra_xla).strip()
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _run_child(code: str, tmp: Path, extra_xla: str = "", timeout: int = 240):
    script = tmp / "child.py"
    prelude = textwrap.dedent(
        """
        import json, os, signal, sys
        import mjxreward
        import jax
        jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
        from mjxreward import runner
        from mjxreward.envs import register_scene
        from mjxreward.envs.toy import make_toy
        register_scene("toy", make_toy)
        """
    )
    script.write_text(prelude + textwrap.dedent(code))
    if timeout <= 1:
        return None
    return subprocess.run([sys.executable, str(script)], env=_child_env(extra_xla),
                          capture_output=True, text=True, timeout=timeout, cwd=tmp)


def _params_equal(a, b) -> bool:
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    return len(la) == len(lb) and all(np.array_equal(x, y) for x, y in zip(la, lb))


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The uninterrupted reference run (2 seeds, 40 iterations) with a run dir."""
    d = tmp_path_factory.mktemp("train") / "run"
    return runner.train(CFG, run_dir=d, verbose=False)


@pytest.fixture(scope="module")
def child_runs(tmp_path_factory):
    """One child process: a run stopped by SIGTERM, then a run that SIGKILLs itself after
    the checkpoint of iteration 10 (at iteration 12)."""
    tmp = tmp_path_factory.mktemp("child")
    code = f"""
        cfg = runner.TrainConfig(**{BASE!r}, timesteps=256 * {ITERS})

        def term_at_3(it, m):
            if it == 3:
                os.kill(os.getpid(), signal.SIGTERM)

        r = runner.train(cfg, run_dir="term", verbose=False, callback=term_at_3)
        print("TERM_RESULT", json.dumps({{"interrupted": r.interrupted, "iterations": r.iterations}}),
              flush=True)

        def kill_at_12(it, m):
            if it == 12:
                os.kill(os.getpid(), signal.SIGKILL)

        runner.train(cfg, run_dir="kill", verbose=False, callback=kill_at_12)
        print("NOT KILLED", flush=True)
    """
    proc = _run_child(code, tmp)
    return tmp, proc


# ----------------------------------------------------------------------------- configs


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(algorithm="trpo"), r"unknown algorithm 'trpo'.*a2c.*ppo"),
        (dict(seeds=0), r"seeds must be an integer >= 1, got 0"),
        (dict(num_envs=30, num_minibatches=4), r"num_envs \(30\).*divisible.*num_minibatches \(4\)"),
        (dict(scene="C"), r"unknown scene 'C'; choose one of"),
        (dict(reward="dense"), r"unknown reward 'dense'; choose one of.*sa"),
        (dict(learning_rate=-1.0), r"learning_rate must be a finite number > 0, got -1.0"),
        (dict(discounting=1.5), r"discounting must be .*<= 1.0, got 1.5"),
        (dict(policy_hidden=()), r"policy_hidden must be a non-empty tuple"),
        (dict(reward_overrides={"nope": 1.0}), r"unknown reward_overrides \['nope'\]"),
        (dict(reward_overrides={"danger_radius": 0.5, "warning_radius": 0.1}), r"invalid reward_overrides"),
        (dict(timesteps=0), r"timesteps must be an integer >= 1"),
    ],
)
def test_bad_config_raises_before_compiling(kwargs, match):
    with pytest.raises(ValueError, match=match):
        runner.TrainConfig(**{**BASE, **kwargs})


def test_presets_fill_unset_fields():
    ppo = runner.TrainConfig(scene="toy")
    a2c = runner.TrainConfig(scene="toy", algorithm="a2c")
    assert (ppo.num_epochs, ppo.num_minibatches, ppo.clipping_epsilon) == (4, 1, 0.2)
    assert (a2c.num_epochs, a2c.num_minibatches, a2c.gae_lambda) == (1, 1, 1.0)
    assert a2c.clipping_epsilon >= 1e9
    assert runner.TrainConfig(scene="toy", algorithm="a2c", learning_rate=0.1).learning_rate == 0.1


def test_bad_env_overrides_raise_value_error():
    cfg = runner.TrainConfig(**BASE, timesteps=256, env_overrides={"no_such_option": 1})
    with pytest.raises(ValueError, match="no_such_option"):
        runner.train(cfg, verbose=False)


# ----------------------------------------------------------------------------- end to end


def test_tiny_run_improves_and_writes_run_dir(run):
    assert run.iterations == ITERS and run.env_steps == ITERS * 256
    rows = run.history
    first = [r for r in rows if r["iteration"] == 0]
    last = [r for r in rows if r["iteration"] == ITERS]
    assert len(first) == len(last) == 2
    assert np.mean([r["return"] for r in last]) > np.mean([r["return"] for r in first]) + 5
    assert np.mean([r["success_rate"] for r in last]) > np.mean([r["success_rate"] for r in first])
    d = Path(run.run_dir)
    lines = [json.loads(x) for x in (d / "metrics.jsonl").read_text().splitlines()]
    assert lines == rows
    for k in ("seed", "iteration", "env_steps", "success_rate", "collision_rate",
              "final_distance", "path_length", "return", "reward_position", "reward_goal",
              "wall_time"):
        assert k in lines[-1], k
    assert {r["seed"] for r in lines} == {0, 1}
    conf = json.loads((d / "config.json").read_text())
    assert conf["config"]["num_epochs"] == 2 and conf["versions"]["jax"] == jax.__version__
    assert conf["versions"]["mjxreward"] == mjxreward.__version__  # the code, not stale metadata
    assert "revision" in conf["git"]
    assert list((d / "tb").glob("events.out.tfevents.*"))
    assert (d / "learning_curve.png").stat().st_size > 0
    steps = ckpt_lib.Checkpointer(d / "checkpoints", {}, 2).all_steps()
    assert steps == [35, 40]  # keep=2


def test_policy_load_and_evaluate(run):
    obs = np.zeros((3, 4), np.float32)
    p_loaded = runner.load_policy(run.run_dir, seed_index=1)
    assert np.array_equal(np.asarray(p_loaded(obs)), np.asarray(run.policy_for(1)(obs)))
    assert np.asarray(p_loaded(obs)).shape == (3, 2)
    m = runner.evaluate(run.run_dir, episodes=16)
    assert 0.0 <= m["success_rate"] <= 1.0 and "final_distance" in m and "return" in m
    m2 = runner.evaluate(run.policy, config=CFG, episodes=16)
    assert set(m2) == set(m)
    # The weights are the program's arguments, not constants folded into it: both seeds,
    # from the run directory or from the result, evaluate in one compiled program.
    from mjxreward.runner.policy import episode_program, evaluation_env

    run_cfg, _ = read_run_config(Path(run.run_dir))
    env, steps = evaluation_env(run_cfg)
    program = episode_program(env, 16, steps)  # the toy task: all 16 episodes played
    m1 = runner.evaluate(run.run_dir, episodes=16, seed_index=1)
    assert program._cache_size() == 1 and m1["return"] != m["return"]
    assert runner.evaluate(run.policy_for(1), config=run_cfg, episodes=16) == m1
    assert program._cache_size() == 1


# ----------------------------------------------------------------------------- nothing lost


def test_sigterm_saves_checkpoint_and_exits_cleanly(child_runs):
    tmp, proc = child_runs
    line = [x for x in proc.stdout.splitlines() if x.startswith("TERM_RESULT")]
    assert line, proc.stdout + proc.stderr
    res = json.loads(line[0].split(" ", 1)[1])
    assert res == {"interrupted": True, "iterations": 4}
    assert 4 in ckpt_lib.Checkpointer(tmp / "term" / "checkpoints", {}, 2).all_steps()


def test_resume_after_sigkill_equals_uninterrupted_run(child_runs, run):
    tmp, proc = child_runs
    assert proc.returncode == -9, proc.stdout + proc.stderr
    assert "NOT KILLED" not in proc.stdout
    kill_dir = tmp / "kill"
    assert ckpt_lib.Checkpointer(kill_dir / "checkpoints", {}, 2).latest_step() == 10
    with pytest.raises(ValueError, match="resume=True"):
        runner.train(CFG, run_dir=kill_dir, verbose=False)
    resumed = runner.train(CFG, run_dir=kill_dir, resume=True, verbose=False)
    assert resumed.iterations == ITERS
    assert _params_equal(resumed.params, run.params)
    assert _params_equal(resumed.normalizer, run.normalizer)
    rows = [json.loads(x) for x in (kill_dir / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == [r["iteration"] for r in run.history]  # no dupes
    strip = lambda r: {k: v for k, v in r.items() if k not in CLOCK_COLUMNS}  # noqa: E731
    assert [strip(r) for r in rows] == [strip(r) for r in run.history]


def test_resume_after_sigterm_equals_uninterrupted_run(child_runs, run):
    """The SIGTERM run's checkpoint (iteration 4) lies between two evaluations (every 5):
    resumed there, it adds no evaluation the uninterrupted run did not make."""
    tmp, _ = child_runs
    resumed = runner.train(CFG, run_dir=tmp / "term", resume=True, verbose=False)
    assert _params_equal(resumed.params, run.params)
    strip = lambda r: {k: v for k, v in r.items() if k not in CLOCK_COLUMNS}  # noqa: E731
    assert [strip(r) for r in resumed.history] == [strip(r) for r in run.history]


def test_resume_of_finished_run_is_a_no_op(run, tmp_path):
    d = tmp_path / "done"
    shutil.copytree(run.run_dir, d)
    again = runner.train(CFG, run_dir=d, resume=True, verbose=False)
    assert again.iterations == ITERS and _params_equal(again.params, run.params)
    assert len(again.metrics) == 2


def test_the_cpu_clock_is_carried_across_a_resume_and_leaves_out_waiting(run, tmp_path):
    """Each evaluation row has two clocks: ``wall_time`` (duration) and ``cpu_time`` (CPU
    seconds of this process's threads). A resume continues both from the checkpoint;
    time the process spends waiting (here, a sleeping callback: as under SIGSTOP) adds to
    the first only."""
    import time

    from mjxreward.runner.rundir import read_run

    d = tmp_path / "longer"
    shutil.copytree(run.run_dir, d)
    meta_file = d / "checkpoints" / str(ITERS) / "meta" / "metadata"
    meta = json.loads(meta_file.read_text())
    assert 0 < meta["cpu_time"] and 0 < meta["wall_time"]
    meta["cpu_time"] = 1000.0  # a checkpoint after 1000 CPU seconds
    meta_file.write_text(json.dumps(meta))

    w0, c0 = time.perf_counter(), time.process_time()
    longer = runner.train(CFG.replace(timesteps=256 * (ITERS + 5)), run_dir=d, resume=True,
                          verbose=False, callback=lambda i, m: time.sleep(0.5))
    used_cpu, used_wall = time.process_time() - c0, time.perf_counter() - w0
    assert used_cpu < used_wall - 1.0  # the four sleeps before the last evaluation: 2 s
    assert 0 < longer.cpu_seconds <= used_cpu and longer.wall_seconds >= 2.0
    last = [r for r in longer.history if r["iteration"] == ITERS + 5]
    assert len(last) == CFG.seeds
    for r in last:
        assert r["wall_time"] - meta["wall_time"] >= 2.0
        assert 0 < r["cpu_time"] - 1000.0 <= used_cpu
    assert read_run(d).train_cpu_seconds == last[-1]["cpu_time"]
    earlier = [r for r in longer.history if r["iteration"] < ITERS + 5]
    assert all(0 < r["cpu_time"] < 1000.0 for r in earlier)  # the fixture's own clock


def test_mismatched_checkpoint_is_refused(run, tmp_path):
    d = tmp_path / "mismatch"
    shutil.copytree(run.run_dir, d)
    with pytest.raises(ckpt_lib.CheckpointMismatchError, match=r"reward: checkpoint has 'position', this run has 'sparse'"):
        runner.train(CFG.replace(reward="sparse"), run_dir=d, resume=True, verbose=False)
    with pytest.raises(ckpt_lib.CheckpointMismatchError, match=r"policy_hidden"):
        runner.train(CFG.replace(policy_hidden=(16,)), run_dir=d, resume=True, verbose=False)
    with pytest.raises(ckpt_lib.CheckpointMismatchError, match=r"seeds"):
        runner.train(CFG.replace(seeds=3), run_dir=d, resume=True, verbose=False)


@pytest.mark.parametrize("how", ["garbage_arrays", "flipped_byte", "broken_meta", "wrong_digest"])
def test_corrupted_checkpoint_is_refused(run, tmp_path, how):
    d = tmp_path / how
    shutil.copytree(run.run_dir, d)
    step_dir = d / "checkpoints" / "40"
    if how == "wrong_digest":
        # Arrays that decode cleanly but differ from what was saved: the digest check
        # alone must catch it, whatever orbax's file layout.
        meta_file = step_dir / "meta" / "metadata"
        meta = json.loads(meta_file.read_text())
        meta["state_sha256"] = "0" * 64
        meta_file.write_text(json.dumps(meta))
        with pytest.raises(ckpt_lib.CheckpointCorruptedError, match=r"SHA-256 digest"):
            runner.train(CFG, run_dir=d, resume=True, verbose=False)
        return
    if how == "broken_meta":
        for f in (step_dir / "meta").rglob("*"):
            if f.is_file():
                f.write_text("{not json")
    else:
        # The array data files (OCDBT's d/ folders), not the JSON metadata: a flipped byte
        # in a sharding description may not change what is read.
        files = sorted(f for f in (step_dir / "state").rglob("*")
                       if f.is_file() and f.parent.name == "d")
        assert files, sorted(str(f) for f in (step_dir / "state").rglob("*"))
        if how == "garbage_arrays":
            for f in files:
                f.write_bytes(os.urandom(max(f.stat().st_size, 16)))
        else:
            # Not just any byte of the largest file: a d/ file can end in B-tree nodes of
            # the per-process tree, which a reader of the merged tree never opens (a sweep
            # over one file found its last 2% unread), and which file is largest varies.
            # The first block of every file that opens with a zstd frame holds array data.
            # Files that open with a zstd frame start with array data; a quarter of the
            # way in is past the frame header, so the flip reaches the decoded arrays.
            data = [f for f in files if f.read_bytes()[:4] == ZSTD_MAGIC] or files
            for f in data:
                b = bytearray(f.read_bytes())
                b[len(b) // 4] ^= 0xFF
                f.write_bytes(bytes(b))
    with pytest.raises(ckpt_lib.CheckpointError, match=r"corrupted"):
        runner.train(CFG, run_dir=d, resume=True, verbose=False)


def test_non_finite_env_stops_with_message(tmp_path):
    cfg = runner.TrainConfig(**{**BASE, "env_overrides": {"nan_after": 5},
                                  "checkpoint_interval": 1}, timesteps=256 * 3)
    with pytest.raises(runner.NonFiniteError, match=r"non-finite loss at iteration 1 "
                       r"\(env step 256\) for seed\(s\) \[0, 1\]; no checkpoint was written"):
        runner.train(cfg, run_dir=tmp_path / "nan", verbose=False)
    assert ckpt_lib.Checkpointer(tmp_path / "nan" / "checkpoints", {}, 2).all_steps() == []


def test_huge_learning_rate_stops_and_keeps_last_good_checkpoint(tmp_path):
    # Adam at lr 1e5 on the toy task: the first update is still finite (a checkpoint is
    # written after it), the second is not. (1e30 fails at the first update, before any
    # checkpoint, which would leave nothing to keep.)
    cfg = runner.TrainConfig(**{**BASE, "learning_rate": 1e5, "checkpoint_interval": 1},
                             timesteps=256 * 6)
    with pytest.raises(runner.NonFiniteError, match=r"non-finite .* at iteration (\d+)") as e:
        runner.train(cfg, run_dir=tmp_path / "lr", verbose=False)
    import re

    failed = int(re.search(r"iteration (\d+)", str(e.value)).group(1))
    steps = ckpt_lib.Checkpointer(tmp_path / "lr" / "checkpoints", {}, 2).all_steps()
    assert failed >= 2 and steps, (failed, steps)  # a good checkpoint before the failure
    assert all(s < failed for s in steps) and steps[-1] == failed - 1
    assert f"last good checkpoint (iteration {steps[-1]})" in str(e.value)


# ----------------------------------------------------------------------------- devices


def test_two_devices_give_the_per_seed_results_of_one(tmp_path):
    code = f"""
        import numpy as np
        assert len(jax.devices()) == 2, jax.devices()
        cfg = runner.TrainConfig(**{BASE!r}, timesteps=256 * 6)
        one = runner.train(cfg, verbose=False, devices=jax.devices()[:1])
        two = runner.train(cfg, verbose=False)
        cfg1 = cfg.replace(seeds=1)
        one1 = runner.train(cfg1, verbose=False, devices=jax.devices()[:1])
        two1 = runner.train(cfg1, verbose=False)
        # 3 seeds on 2 devices: a (1, 2) mesh, so each device holds every seed's half of the
        # envs; the flat env batch must keep those halves whole (runner.program.FlatLayout).
        cfg3 = cfg.replace(seeds=3)
        one3 = runner.train(cfg3, verbose=False, devices=jax.devices()[:1])
        two3 = runner.train(cfg3, verbose=False)
        prog3 = runner.make_program(cfg3)
        prog3.compile()
        # Resumed on 2 devices: the state's size-0 leaves (not saved by orbax) are rebuilt
        # sharded, and the resumed run is the uninterrupted one.
        runner.train(cfg.replace(timesteps=256 * 3), run_dir="rd", verbose=False)
        resumed = runner.train(cfg, run_dir="rd", resume=True, verbose=False)
        from mjxreward.runner import checkpoint as C
        from jax.sharding import NamedSharding, PartitionSpec as P
        sh = NamedSharding(runner.make_mesh(2, 32), P("seed"))
        tree = {{"a": jax.device_put(np.arange(4.0), sh),
                 "empty": jax.device_put(np.zeros((4, 512, 0), np.float32), sh)}}
        ck = C.Checkpointer("ck", {{}})
        ck.save(1, tree, {{"p": jax.numpy.ones(1)}})
        back, _ = ck.restore(jax.tree.map(
            lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=a.sharding), tree))
        # A program compiled through jax.export (mjxreward.runner.traced) given a state whose
        # size-0 leaves come replicated, as an init program gives MJX's empty fields on two
        # devices, while it asks them sharded: they hold nothing and are placed as asked.
        from mjxreward.runner import traced
        zmesh = runner.make_mesh(2, 4)
        want = {{"x": NamedSharding(zmesh, P("seed")), "empty": NamedSharding(zmesh, P("seed", "env"))}}
        zabstract = {{k: jax.ShapeDtypeStruct(shape, np.float32, sharding=want[k])
                      for k, shape in (("x", (2, 3)), ("empty", (2, 4, 0)))}}
        zprog = traced.compile_state_program(
            lambda s: ({{"x": s["x"] + 1, "empty": s["empty"]}}, {{"m": s["x"].sum(-1)}}),
            zabstract, want, NamedSharding(zmesh, P("seed")), True, None)
        zstate, zm = zprog({{"x": jax.device_put(np.ones((2, 3), np.float32), want["x"]),
                            "empty": jax.device_put(np.zeros((2, 4, 0), np.float32),
                                                    NamedSharding(zmesh, P()))}})
        la, lb = jax.tree.leaves(one.params), jax.tree.leaves(two.params)
        lc, ld = jax.tree.leaves(one1.params), jax.tree.leaves(two1.params)
        le, lf = jax.tree.leaves(one3.params), jax.tree.leaves(two3.params)
        out = dict(
            mesh=[dict(runner.make_mesh(cfg.seeds, cfg.num_envs).shape),
                  dict(runner.make_mesh(1, cfg.num_envs).shape),
                  dict(prog3.mesh.shape)],
            bitwise=all(np.array_equal(a, b) for a, b in zip(la, lb)),
            seed_sharded_maxdiff=max(float(np.max(np.abs(a - b))) for a, b in zip(la, lb)),
            env_sharded_maxdiff=max(float(np.max(np.abs(a - b))) for a, b in zip(lc, ld)),
            three_seed_maxdiff=max(float(np.max(np.abs(a - b))) for a, b in zip(le, lf)),
            three_seed_all_gathers=prog3._step.as_text().count("all-gather"),
            return_diff=max(abs(a["return"] - b["return"]) for a, b in zip(one.metrics, two.metrics)),
            success_equal=[a["success_rate"] for a in one.metrics] == [b["success_rate"] for b in two.metrics],
            resumed_equal=all(np.array_equal(a, b) for a, b in
                              zip(jax.tree.leaves(resumed.params), lb)),
            empty_shards=[tuple(s.data.shape) for s in back["empty"].addressable_shards],
            empty_read=np.asarray(back["empty"]).shape,
            zero_size_placed=[np.asarray(zstate["x"]).tolist(), list(zstate["empty"].shape),
                              np.asarray(zm["m"]).tolist()],
        )
        print("RESULT", json.dumps(out), flush=True)
    """
    proc = _run_child(code, tmp_path, "--xla_force_host_platform_device_count=2")
    line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT")]
    assert line, proc.stdout + proc.stderr
    res = json.loads(line[0].split(" ", 1)[1])
    assert res["mesh"] == [{"seed": 2, "env": 1}, {"seed": 1, "env": 2}, {"seed": 1, "env": 2}], res
    # Equal up to float rounding, not bitwise: with the seed axis split, each device runs
    # the vmapped program at batch 1 instead of 2, and XLA:CPU's kernels then round the
    # last bit differently (measured: ~1e-7 after 6 iterations).
    assert res["seed_sharded_maxdiff"] < 1e-5, res
    assert res["env_sharded_maxdiff"] < 1e-5, res
    assert res["three_seed_maxdiff"] < 1e-5, res
    # Seed-major flattening gave 27 all-gathers here (the env batch gathered every step).
    assert res["three_seed_all_gathers"] == 0, res
    assert res["return_diff"] < 1e-3 and res["success_equal"], res
    assert res["resumed_equal"], res
    assert res["empty_shards"] == [[2, 512, 0], [2, 512, 0]] and res["empty_read"] == [4, 512, 0], res
    assert res["zero_size_placed"] == [[[2.0] * 3] * 2, [2, 4, 0], [3.0, 3.0]], res


def test_mesh_layout():
    assert runner.mesh_shape(seeds=30, num_envs=512, num_devices=4) == (2, 2)
    assert runner.mesh_shape(seeds=1, num_envs=512, num_devices=4) == (1, 4)
    assert runner.mesh_shape(seeds=4, num_envs=6, num_devices=4) == (4, 1)
    assert runner.mesh_shape(seeds=3, num_envs=5, num_devices=2) == (1, 1)
    assert dict(runner.make_mesh(2, 32).shape) == {"seed": math.gcd(2, jax.device_count()),
                                                    "env": 1}


def test_two_process_run_with_gloo(tmp_path):
    """Two localhost processes (1 CPU device each) via ``jax.distributed.initialize`` and
    gloo collectives train the 2 seeds as one program; both see the same result, and
    orbax writes one checkpoint for both."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    code = f"""
        import numpy as np
        i = int(sys.argv[1])
        runner.initialize_distributed("127.0.0.1:{port}", 2, i)
        assert jax.process_count() == 2 and len(jax.devices()) == 2
        cfg = runner.TrainConfig(**{BASE!r}, timesteps=256 * 6)
        r = runner.train(cfg, run_dir="mp", verbose=False)
        np.save(f"p{{i}}.npy", np.concatenate([np.ravel(x) for x in jax.tree.leaves(r.params)]))
        print("DONE", i, flush=True)
    """
    _run_child(code, tmp_path, timeout=0)  # only writes child.py
    script = tmp_path / "child.py"
    procs = [subprocess.Popen([sys.executable, str(script), str(i)], env=_child_env(),
                              cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True) for i in range(2)]
    outs = [p.communicate(timeout=240)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    a, b = np.load(tmp_path / "p0.npy"), np.load(tmp_path / "p1.npy")
    assert np.array_equal(a, b)
    assert ckpt_lib.Checkpointer(tmp_path / "mp" / "checkpoints", {}, 2).all_steps() == [5, 6]


# ----------------------------------------------------------------------------- experiments


_EXPERIMENT_SPEC = f"""
name = "resume_check"
title = "Resume check"
[grid]
scene = ["toy"]
reward = ["sparse", "position"]
algorithm = ["ppo"]
[scales.smoke]
{chr(10).join(f"{k} = {list(v) if isinstance(v, tuple) else v!r}" for k, v in BASE.items()
              if k not in ("scene", "reward"))}
timesteps = {256 * 20}
"""


def test_killed_experiment_resumes_to_a_byte_identical_report(tmp_path):
    """An experiment SIGKILLed in its second cell, after that cell's checkpoint 10 (of 20
    iterations), then rerun in a fresh process: the first cell is skipped, the second
    resumes from its checkpoint, and report.md and curves.csv equal an uninterrupted run's
    byte for byte."""
    (tmp_path / "resume_check.toml").write_text(_EXPERIMENT_SPEC.replace("'", '"'))
    code = """
        from mjxreward import experiments
        from mjxreward.runner import checkpoint
        mode = sys.argv[1]
        if mode == "kill":
            save = checkpoint.Checkpointer.save
            def save_then_die(self, step, *a, **k):
                save(self, step, *a, **k)
                if step == 10 and "reward-position" in str(self.directory):
                    os.kill(os.getpid(), signal.SIGKILL)
            checkpoint.Checkpointer.save = save_then_die
        spec = experiments.load_spec("resume_check.toml")
        for out in sys.argv[2:]:
            experiments.run_experiment(spec, "smoke", out, log=lambda s: print("LOG", s))
    """
    _run_child(code, tmp_path, timeout=0)  # writes child.py only
    script = tmp_path / "child.py"

    def child(*args):
        return subprocess.run([sys.executable, str(script), *args], env=_child_env(),
                              capture_output=True, text=True, timeout=600, cwd=tmp_path)

    p = child("kill", "killed")
    assert p.returncode == -9, p.stdout[-2000:] + p.stderr[-3000:]
    cells = tmp_path / "killed" / "cells"
    assert (cells / "scene-toy_reward-sparse_algorithm-ppo" / "DONE").exists()
    half = cells / "scene-toy_reward-position_algorithm-ppo"
    assert not (half / "DONE").exists()
    assert ckpt_lib.Checkpointer(half / "checkpoints", {}, 2).latest_step() == 10
    p = child("rerun", "killed", "reference")
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    assert "scene-toy_reward-sparse_algorithm-ppo: done earlier, skipped" in p.stdout
    assert "from the checkpoint of iteration 10" in p.stdout + p.stderr
    for name in ("report.md", "curves.csv"):
        got = (tmp_path / "killed" / name).read_bytes()
        assert got == (tmp_path / "reference" / name).read_bytes(), name
    assert ckpt_lib.Checkpointer(half / "checkpoints", {}, 2).latest_step() == 20


@pytest.mark.parametrize("algorithm", ["ppo", "ddpg"])
def test_all_seed_evaluation_equals_each_seed_evaluated_alone(algorithm):
    """The program evaluates every seed in one batch of episodes; each seed's figures equal
    its own rollout (its policy, its key folded with its iteration, its episodes)."""
    from mjxreward.runner.rollout import eval_rollout, summarize_eval

    extra = {"batch_size": 32, "max_replay_size": 2048, "min_replay_size": 64,
             "grad_updates_per_step": 2} if algorithm == "ddpg" else {}
    base = {k: v for k, v in BASE.items()  # DDPG reads neither (and refuses them)
            if algorithm != "ddpg" or k not in ("num_minibatches", "num_epochs")}
    cfg = runner.TrainConfig(**{**base, "seeds": 3, "eval_episodes": 5, "algorithm": algorithm,
                                **extra})
    program = runner.make_program(cfg)
    state, _ = program.step(program.init())
    got = jax.device_get(program.evaluate(state))
    assert {v.shape for v in got.values()} == {(3,)}
    for i in range(3):
        one = jax.tree.map(lambda x: x[i], state)
        key = jax.random.fold_in(one.eval_key, one.iteration)
        policy = program.eval_policy(one)
        ref = summarize_eval(eval_rollout(program.eval_env, lambda o: policy(o, key), key,
                                          5, program.episode_length))
        assert set(ref) == set(got)
        for name, value in ref.items():
            np.testing.assert_allclose(got[name][i], np.asarray(value), rtol=1e-6, atol=1e-7,
                                       err_msg=f"seed {i}: {name}")
    assert len({float(v) for v in got["return"]}) == 3  # three different policies


@pytest.mark.parametrize("algorithm", ["ppo", "a2c"])
def test_all_seed_iteration_equals_each_seed_iterated_alone(algorithm):
    """PPO/A2C step every seed's envs as one batch; the new state and metrics equal the
    per-seed ``train_iteration`` vmapped over seeds, leaf for leaf."""
    cfg = runner.TrainConfig(**{**BASE, "seeds": 3, "algorithm": algorithm})
    program = runner.make_program(cfg)
    state = program.init()
    state, _ = program.step(state)  # an iteration in: episodes under way, normaliser moved
    got = jax.jit(program.train_seeds)(state)
    want = jax.jit(jax.vmap(program.train_iteration))(state)
    assert jax.tree.structure(got) == jax.tree.structure(want)
    for path, g, w in zip(jax.tree_util.tree_leaves_with_path(got), jax.tree.leaves(got), jax.tree.leaves(want)):
        np.testing.assert_allclose(np.asarray(g, np.float64), np.asarray(w, np.float64), rtol=1e-5,
                                   atol=1e-6, err_msg=jax.tree_util.keystr(path[0]))
    new, metrics = got
    assert not np.array_equal(np.asarray(new.env_state.obs[0]), np.asarray(new.env_state.obs[1]))


def test_resume_to_a_longer_budget_continues_from_the_checkpoint(tmp_path):
    # A finished run asked for more steps resumes at its last iteration (the fingerprint
    # leaves the budget out) and equals a run trained to that budget in one go.
    short = runner.TrainConfig(**BASE, timesteps=256 * 10)
    runner.train(short, run_dir=tmp_path / "r", verbose=False)
    longer = short.replace(timesteps=256 * 20)
    resumed = runner.train(longer, run_dir=tmp_path / "r", resume=True, verbose=False)
    whole = runner.train(longer, verbose=False)
    assert resumed.iterations == whole.iterations == 20
    for a, b in zip(jax.tree.leaves(resumed.params), jax.tree.leaves(whole.params)):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
