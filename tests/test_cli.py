"""The console script: help texts, and a tiny train + eval on scene A through it."""

import json
import os
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest
from tiny_scene_a import TINY, TINY_SPEC

EXE = shutil.which("mjxreward") or str(pathlib.Path(sys.executable).parent / "mjxreward")


def run(*args, timeout=900):
    """The console script in a child process (the real entry point and its exit status)."""
    p = subprocess.run([EXE, *args], capture_output=True, text=True, timeout=timeout,
                       env=dict(os.environ, PYTHONUNBUFFERED="1"))
    return p


@pytest.fixture
def main(capsys):
    """``main(*args)``: the console script's entry point called in this process, returned
    as ``(exit status, stdout, stderr)``. Each child process of :func:`run` pays the start-up
    of JAX and MuJoCo (about 4 s here), so most refusals are checked this way and a few go
    through the console script itself."""
    from mjxreward import cli

    def call(*args):
        capsys.readouterr()
        try:
            cli.main(list(args))
            code = 0
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
        out = capsys.readouterr()
        return code, out.out, out.err

    return call


def test_help_lists_subcommands_and_defaults(main):
    p = run("--help")  # through the console script once
    assert p.returncode == 0, p.stderr
    for sub in ("train", "eval", "experiment", "render", "bench", "analyze"):
        assert sub in p.stdout
    code, out, err = main("train", "--help")
    assert code == 0, err
    for opt in ("--scene", "--reward", "--algorithm", "--seeds", "--timesteps", "--num-envs",
                "--resume", "--out", "--reward-param"):
        assert opt in out, opt
    flat = " ".join(out.replace("│", " ").split())  # the help box wraps lines
    assert "(default: sa)" in flat and "(default: ppo)" in flat
    code, out, err = main("experiment", "--help")
    assert code == 0, err
    for opt in ("--scale", "--out", "--workers"):
        assert opt in out, opt


def test_algo_alias(main):
    # --algo reaches TrainConfig.algorithm (else tyro would reject the unknown flag)
    code, _, err = main("train", "--algo", "nope", "--out", "/tmp/never-written")
    assert code == 2 and "unknown algorithm 'nope'" in err
    code, out, err = main("train", "--algo=nope", "--out", "/tmp/never-written")
    assert "unknown algorithm 'nope'" in (err + out)


def test_bad_option_is_refused_before_training(main):
    p = run("train", "--scene", "C", "--out", "/tmp/never-written")
    assert p.returncode == 2
    assert "unknown scene 'C'" in (p.stderr + p.stdout)
    code, out, err = main("train", "--reward-param", "sequence_length", "--out", "/tmp/never-written")
    assert code != 0 and "NAME=VALUE" in (err + out)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """The uninterrupted reference run of ``TINY``, through the console script's entry
    point in this process (its output captured): the tests below that resume or evaluate
    it in this process reuse its traced programs (``runner.make_program``'s cache). The
    console script itself runs the killed run below and the refusals above."""
    import contextlib
    import io
    import types

    from mjxreward import cli

    out = tmp_path_factory.mktemp("cli") / "run"
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        cli.main(["train", *TINY, "--out", str(out)])
    return out, types.SimpleNamespace(stdout=stdout.getvalue(), stderr=stderr.getvalue())


def _checkpoint_meta(run_dir: pathlib.Path, step: int) -> dict:
    """The meta item of checkpoint ``step``, read as the JSON file orbax wrote."""
    for f in sorted((run_dir / "checkpoints" / str(step) / "meta").rglob("*")):
        if f.is_file():
            try:
                meta = json.loads(f.read_text())
            except (ValueError, UnicodeDecodeError):
                continue
            if isinstance(meta, dict) and "state_sha256" in meta:
                return meta
    raise AssertionError(f"no meta item in checkpoint {step} of {run_dir}")


def _rows(run_dir: pathlib.Path) -> list[dict]:
    from mjxreward.runner.rundir import CLOCK_COLUMNS

    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if k not in CLOCK_COLUMNS} for r in rows]


@pytest.mark.slow
@pytest.mark.xdist_group("cli")
def test_tiny_train_then_eval(tiny_run, tmp_path, capsys, monkeypatch):
    out, p = tiny_run
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["final"]) == 2 and summary["env_steps"] >= 400
    # The run ends with a table, a line per seed, then the run's paths (not a JSON line).
    lines = p.stdout.strip().splitlines()
    head = lines.index("seed  converged  steps to 0.9  outcome")
    assert [line.split()[0] for line in lines[head + 1:head + 3]] == ["0", "1"]
    assert all(line.split()[1] in ("yes", "no") for line in lines[head + 1:head + 3])
    assert lines[-3:] == [f"run directory:  {out}", f"learning curve: {out / 'learning_curve.png'}",
                          f"summary:        {out / 'summary.json'}"]
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["config"]["reward_overrides"] == {"sequence_length": 5}
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert {r["seed"] for r in rows} == {0, 1}
    assert (out / "learning_curve.png").exists()
    from mjxreward import cli  # the eval subcommands in this process: no second JAX start-up
    from mjxreward.runner import policy

    programs = policy.ProgramCache()
    monkeypatch.setattr(policy, "_EPISODE_PROGRAMS", programs)  # this test's alone
    cli.eval(out, episodes=3)
    text = capsys.readouterr().out
    metrics = json.loads(text[text.index("{"):])
    assert 0.0 <= metrics["success_rate"] <= 1.0 and "collision_rate" in metrics
    # A fixed layout: one episode played, all three reported; a recorded episode (another
    # start key, the same episode) ends where the evaluation's figures were taken.
    import jax

    from mjxreward.evaluation import record_episode
    from mjxreward.runner import evaluate, load_policy
    from mjxreward.runner.rundir import read_run_config

    m = evaluate(out, episodes=3, per_episode=True)
    assert {len(v) for v in m["per_episode"].values()} == {3} and m["episodes"] == 3
    env, steps = policy.evaluation_env(read_run_config(out)[0])
    rec = record_episode(env, load_policy(out), jax.random.PRNGKey(7), steps)
    assert rec["qpos"].shape == (steps + 1, 6)
    assert rec["metrics"]["distance"][-1] == np.float32(m["final_distance"])
    assert rec["metrics"]["success"].max() == m["success_rate"]
    assert rec["metrics"]["path_length"][-1] == np.float32(m["path_length"])
    cli.main(["render", str(out), "--out", str(tmp_path / "rollout.gif"), "--width", "64",
              "--height", "48"])
    assert capsys.readouterr().out.strip() == f"video: {tmp_path / 'rollout.gif'}"
    assert (tmp_path / "rollout.gif").read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    cli.eval(out, layouts="heldout", heldout_n=5, figure=tmp_path / "heldout.png")
    text = capsys.readouterr().out
    held = json.loads(text[text.index("{"):])
    assert held["layouts"] == 5 and held["obstacles"] == 1
    assert sum(held["failures"].values()) == round(5 * (1 - held["success_rate"]))
    assert 0.0 <= held["success_rate"] <= 1.0 and 0.0 <= held["collision_rate"] <= 1.0
    assert (tmp_path / "heldout.png").read_bytes()[:4] == b"\x89PNG"
    # The failure anatomy: one outcome per seed (by the rule of evidence.anatomy) and
    # the figure of one episode per seed, played from the last checkpoint.
    cli.eval(out, diagnose=True, figure=tmp_path / "diag.png")
    # The evaluation (its 3 episodes all alike: one played), the video and both seeds'
    # diagnosis played in one traced program (the weights are its arguments).
    assert [p._cache_size() for p in programs._programs.values()] == [1]
    lines = capsys.readouterr().out.strip().splitlines()
    assert sum(line.split()[0] in ("0", "1") for line in lines if line[:4].strip().isdigit()) == 2
    assert lines[-3].startswith("converged: ") and lines[-2] == f"figure: {tmp_path / 'diag.png'}"
    # The DDPG measurements (evidence.ddpg_diagnosis) do not apply to a PPO run.
    assert lines[-1] == ("DDPG diagnosis (critic bias, exploration, saturation, replay): n/a "
                         "for a ppo run")
    assert (tmp_path / "diag.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.xdist_group("cli")
def test_one_episode_evaluation_gives_the_full_evaluation_figures(tiny_run):
    """On a fixed layout with no start noise every evaluation episode of a deterministic
    policy is the same episode: one of them gives the means of all (here 6), for every
    metric, on the real MJX scene. The one-episode evaluation is the tiny run's own
    (``make_program``'s cache: compiled once for the CLI run above); the full one is
    compiled here."""
    import jax

    from mjxreward import runner
    from mjxreward.runner.rundir import read_run_config

    out, _ = tiny_run
    cfg = read_run_config(out)[0]
    one = runner.make_program(cfg)
    assert one.eval_episodes == 1 and one._eval is not None  # the run's, already compiled
    full = runner.make_program(cfg, cache=False)
    full.eval_episodes = 6
    state = one._init()
    a = jax.device_get(one._eval(state))
    b = jax.device_get(jax.jit(full.eval_seeds, in_shardings=(full.state_sharding,),
                               out_shardings=full.seed_sharding)(state))
    assert set(a) == set(b) and {"success_rate", "final_distance", "return"} <= set(a)
    # Outcomes exactly; sums over the episode to float32 rounding (a batch of 2 and one of
    # 12 are not computed lane for lane by the same vector instructions: 1e-6 relative seen).
    for k in ("success_rate", "collision_rate"):
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    for k in b:
        np.testing.assert_allclose(a[k], b[k], rtol=1e-5, atol=1e-6, err_msg=k)
    assert not np.allclose(b["return"][0], b["return"][1])  # two seeds, two policies
    # Draws per episode, or start noise: every episode is played.
    for env in ({"randomize": "local"}, {"init_noise": 0.01}):
        assert runner.make_program(cfg.replace(env_overrides=env), cache=False).eval_episodes == 2


@pytest.mark.slow
@pytest.mark.xdist_group("cli")
def test_resume_after_sigkill_on_scene_a_equals_uninterrupted_run(tiny_run, tmp_path,
                                                                 killed_after_checkpoint, main):
    """Scene A (MJX state, whose treedef repr holds memory addresses): a CLI run SIGKILLed
    right after checkpoint 4 in a child process, resumed with ``--resume`` in another
    process (this one), ends with the bit-identical state and the same evaluation rows as
    the uninterrupted run."""
    ref, _ = tiny_run
    killed = tmp_path / "killed"
    p = killed_after_checkpoint(4, ["train", *TINY, "--out", str(killed)])
    assert p.returncode == -9 and "NOT KILLED" not in p.stdout, p.stderr[-3000:]
    assert sorted(int(d.name) for d in (killed / "checkpoints").iterdir() if d.name.isdigit()) == [2, 4]
    code, _, err = main("train", "--resume", str(killed), "--quiet")
    assert code == 0, err[-3000:]
    want, got = _checkpoint_meta(ref, 10), _checkpoint_meta(killed, 10)
    assert got["state_sha256"] == want["state_sha256"]  # every array of the full state
    assert got["state_structure"] == want["state_structure"]
    assert _rows(killed) == _rows(ref)


def _descendants(pid: int) -> list[int]:
    kids = []
    for task in pathlib.Path(f"/proc/{pid}/task").glob("*"):
        try:
            kids += [int(k) for k in (task / "children").read_text().split()]
        except OSError:
            pass
    return kids + [d for k in kids for d in _descendants(k)]


def _running(pid: int) -> bool:
    try:
        return pathlib.Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.xdist_group("cli")
def test_sigterm_stops_an_experiment_worker_on_scene_a(tmp_path):
    """``mjxreward experiment --workers 2`` sent SIGTERM while its cell worker compiles:
    the worker keeps the signal, saves a checkpoint at its first iteration and exits; the
    command prints one line and exits 143, leaving no process behind."""
    import signal
    import time

    spec, out = tmp_path / "tiny_stop.toml", tmp_path / "exp"
    spec.write_text(TINY_SPEC)
    cmd = [EXE, "experiment", str(spec), "--scale", "smoke", "--workers", "2", "--out", str(out)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    cell = out / "cells" / "scene-A_reward-sa_algorithm-ppo_sequence_length-5"
    deadline = time.time() + 300
    while not (cell / "checkpoints").exists():  # made before the program compiles
        assert p.poll() is None and time.time() < deadline, p.communicate()
        time.sleep(0.05)
    family = _descendants(p.pid)
    p.send_signal(signal.SIGTERM)
    stdout, stderr = p.communicate(timeout=600)
    assert p.returncode == 128 + signal.SIGTERM, stderr[-3000:]
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("mjxreward: stopped: stopped by SIGTERM: 1 cell(s)"), stderr[-3000:]
    assert "Traceback" not in stderr and not (cell / "DONE").exists()
    steps = sorted(int(d.name) for d in (cell / "checkpoints").iterdir() if d.name.isdigit())
    assert steps == [1], steps  # kept through the compile, acted on at the first iteration
    deadline = time.time() + 10  # the worker and multiprocessing's resource tracker
    while [k for k in family if _running(k)] and time.time() < deadline:
        time.sleep(0.1)
    assert family and not [k for k in family if _running(k)]
    # Resuming such a checkpoint on scene A: test_resume_after_sigkill_on_scene_a_...; one
    # between two evaluations: tests/test_training.py::test_resume_after_sigterm_...


@pytest.mark.parametrize("args, message", [
    (["train", "--scene", "C"], "unknown scene 'C'; choose one of ['A', 'B']"),
    (["train", "--reward=dense"], "unknown reward 'dense'; choose one of ['azimuth',"),
    (["train", "--reward-param", "danger_radius=0.2"], "danger_radius (0.2) must be smaller than warning_radius (0.08)"),
    (["train", "--reward-param", "sequence_length=0"], "sequence_length must be an integer >= 1, got 0"),
    (["train", "--reward-param", "length_scale=auto"], "length_scale must be a number > 0 (m) or 'scene', got 'auto'"),
    (["train", "--env-param", "target=[0.432,0.277,0.108]"], "is inside or within 0.05 m of an obstacle"),
    (["train", "--env-param", "control_dt=0.015"], "control_dt (0.015) must be a whole multiple"),
    (["train", "--env-param", "randomize=maybe"], "randomize must be one of ['none', 'local', 'workspace'] (or True = 'local', False = 'none'), got 'maybe'"),
    (["train", "--resume", "/"], "--resume '/' is not a run directory (it has no config.json)"),
    (["eval", "/"], "'/' is not a run directory (it has no config.json)"),
    (["render", "/"], "'/' is not a run directory"),
    (["render", "/", "--out", "clip.avi"], "unknown video format '.avi'; choose one of ['.gif', '.mp4']"),
    (["render", "/", "--episodes", "0"], "episodes must be an integer >= 1, got 0"),
    (["experiment", "table9"], "unknown experiment 'table9'; choose one of ['dependable_b', 'dependable_ddpg', 'dependable_ppo', 'dependable_workspace', 'table2', 'table3', 'table4', 'table5', 'tuning_b', 'tuning_b_a2c', 'tuning_b_population', 'tuning_ddpg_noise', 'tuning_ddpg_nstep', 'tuning_ppo_levers', 'tuning_workspace', 'tuning_workspace_30m', 'tuning_workspace_curriculum', 'tuning_workspace_curriculum_30m', 'tuning_workspace_ramp', 'tuning_workspace_ramp_60m', 'workspace']"),
    (["experiment", "table5", "--only", "scene=C"], "table5 has no scene='C'; its grid lists scene = ['A', 'B']"),
    (["experiment", "table5", "--only", "scene"], "bad --only 'scene': write NAME=VALUE, e.g. scene=A"),
    (["eval", "/", "--layouts", "heldout"], "'/' is not a run directory (it has no config.json)"),
    (["experiment", "table5", "--rebuild", "--out", "/"], "--out '/' holds no curves.csv to rebuild a report from"),
    (["experiment", "table5", "--executor", "ray", "--workers", "2"], "--workers 2 is for --executor local; ray runs one task per cell"),
    (["experiment", "table5", "--executor", "slurm", "--time-min", "0"], "time_min must be an integer >= 1 (minutes), got 0"),
    (["bench", "speed"], "unknown benchmark 'speed'; choose one of ['all', 'converge',"),
])
def test_input_errors_are_one_line_with_exit_status_2(args, message, tmp_path, main):
    if args[0] == "train" and "--resume" not in args:
        args = [*args, "--out", str(tmp_path / "never")]
    # The scene row goes through the console script: the scene list is the registry's, and
    # this process's registry may hold the tests' toy scene.
    if args[:2] == ["train", "--scene"]:
        p = run(*args)
        code, err = p.returncode, p.stderr
    else:
        code, _, err = main(*args)
    assert code == 2, err[-2000:]
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mjxreward: error: "), err[-2000:]
    assert message in lines[0]
    assert "Traceback" not in err and not (tmp_path / "never").exists()


def _tuning_spec_naming_the_fresh_set(tmp_path, monkeypatch):
    path = tmp_path / "tuning_fresh.toml"
    path.write_text('name = "tuning_fresh"\ntuning = true\n[grid]\nscene = ["A"]\nreward = ["sa"]\n'
                    'algorithm = ["ppo"]\n[scales.smoke]\nseeds = 1\ntimesteps = 1000\n'
                    'heldout_layouts = 6\nheldout_sets = ["heldout", "fresh"]\n')
    return ["experiment", str(path), "--out", str(tmp_path / "never")]


def _tuning_cell_on_the_fresh_set(tmp_path, monkeypatch):
    cell = tmp_path / "exp" / "cells" / "scene-A_reward-subtask_algorithm-ppo"
    cell.mkdir(parents=True)
    (cell / "config.json").write_text("{}")
    (tmp_path / "exp" / "provenance.json").write_text(json.dumps({"experiment": "tuning_workspace_ramp_60m",
                                                                  "tuning": True}))
    return ["eval", str(cell), "--layouts", "fresh"]


def _dirty_git(monkeypatch, **state):
    from mjxreward.experiments import run as run_mod

    git = {"revision": "0123456789abcdef", "dirty": False, "untracked": False, **state}
    monkeypatch.setattr(run_mod, "git_revision", lambda: dict(git))


def _publish_from_a_changed_tree(tmp_path, monkeypatch):
    _dirty_git(monkeypatch, dirty=True)
    return ["experiment", "table5", "--out", str(tmp_path / "never"), "--publish", str(tmp_path / "pub")]


def _publish_from_a_tree_with_untracked_files(tmp_path, monkeypatch):
    _dirty_git(monkeypatch, untracked=True)
    return ["experiment", "table5", "--out", str(tmp_path / "never"), "--publish", str(tmp_path / "pub")]


def _publish_onto_a_part_from_a_changed_tree(tmp_path, monkeypatch):
    _dirty_git(monkeypatch)  # this tree is clean; the run's first part was not
    out = tmp_path / "out"
    out.mkdir()
    part = {"started": "2026-12-18T07:08:00+00:00", "git": {"revision": "9397a93aee69", "dirty": True}}
    (out / "provenance.json").write_text(json.dumps({"experiment": "table5", "parts": [part]}))
    return ["experiment", "table5", "--out", str(out), "--publish", str(tmp_path / "pub")]


@pytest.mark.parametrize("setup, message", [
    (_tuning_spec_naming_the_fresh_set, "tuning_fresh.toml: [scales.smoke] heldout_sets names 'fresh', "
     "which a tuning spec (tuning = true) may not score on; allowed: ['heldout']"),
    (_tuning_cell_on_the_fresh_set, "a cell of the tuning experiment 'tuning_workspace_ramp_60m' "
     "(tuning never sees the fresh set); allowed: --layouts heldout or run"),
    (_publish_from_a_changed_tree, "is refused: this tree is not clean (git 0123456, tracked files "
     "changed); commit first (runs/ is ignored), or run without --publish"),
    (_publish_from_a_tree_with_untracked_files, "is refused: this tree is not clean (git 0123456, "
     "untracked files)"),
    (_publish_onto_a_part_from_a_changed_tree, "its part started 2026-12-18T07:08:00+00:00 ran from a "
     "tree that was not clean (git 9397a93, tracked files changed); commit first and run the "
     "experiment again into a fresh --out"),
], ids=lambda v: v.__name__.strip("_") if callable(v) else None)
def test_fresh_layouts_and_publish_refusals_are_one_line_errors(setup, message, tmp_path, monkeypatch,
                                                                main):
    """Refused before anything traces or trains: no cells/ folder, nothing published."""
    args = setup(tmp_path, monkeypatch)
    code, _, err = main(*args)
    assert code == 2, err[-2000:]
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mjxreward: error: "), err[-2000:]
    assert message in lines[0] and "Traceback" not in err
    assert not (tmp_path / "never").exists() and not (tmp_path / "out" / "cells").exists()
    assert not (tmp_path / "pub").exists()


def test_debug_shows_the_traceback_of_an_input_error(main):
    with pytest.raises(Exception, match="sequence_length must be"):
        main("train", "--reward-param", "sequence_length=0", "--out", "/tmp/never-written", "--debug")
    env = dict(os.environ, MJXREWARD_DEBUG="1")  # the variable, through the console script
    p = subprocess.run([EXE, "eval", "/"], capture_output=True, text=True, timeout=300, env=env)
    assert "Traceback" in p.stderr


def test_override_values_are_python_literals_or_json():
    from mjxreward import cli

    got = cli.parse_overrides(("randomize=True", "a=true", "t=[0.4, 0.3, 0.1]", "x=0.2",
                                "length_scale=scene", "n=null"), "--env-param")
    assert got == {"randomize": True, "a": True, "t": [0.4, 0.3, 0.1], "x": 0.2,
                   "length_scale": "scene", "n": None}


def test_every_bench_suite_is_a_subcommand_of_the_one_front_door(main):
    """The CLI's suites are the bench registry's, trace and evaluation included."""
    from mjxreward import bench as bench_lib
    from mjxreward import cli

    assert cli.BENCH_SUITES == (*bench_lib.SUITES, *bench_lib.LONG, "all")
    for suite in ("trace", "evaluation"):
        code, out, err = main("bench", suite, "--help")
        assert code == 0 and "unknown" not in err + out, err


def test_every_analysis_tool_is_a_subcommand_and_prints_what_its_module_prints(main, capsys):
    """`mjxreward analyze TOOL ARGS` is `python -m mjxreward.experiments.TOOL ARGS`: the
    choices are the registry's, and a tool's output is its module's (anatomy and sizing of
    a published table, read from the repository's results/; the sizing tool's own usage
    error, as its full run resamples for minutes)."""
    from mjxreward import cli
    from mjxreward.evidence import analyses, anatomy
    from mjxreward.experiments import sizing

    assert analyses.ANALYSES == ("anatomy", "ddpg_diagnosis", "exploration", "landscape", "sizing")
    code, out, err = main("analyze", "--help")
    assert code == 0 and all(t in out for t in analyses.ANALYSES), err
    root = pathlib.Path(__file__).resolve().parents[1]
    args = [str(root / "results" / "dependable_ppo")]
    anatomy.main(args)
    want = capsys.readouterr().out
    code, got, err = main("analyze", "anatomy", *args)
    assert code == 0 and got == want, err
    assert "converged 8, parked 1, collided 0, stalled 1" in got  # PPO's stage 3 in scene B
    with pytest.raises(SystemExit) as own:
        sizing.main(["table4"])
    assert own.value.code.startswith("usage: python -m mjxreward.experiments.sizing")
    with pytest.raises(SystemExit) as through:  # the same exit, through the console script
        cli.main(["analyze", "sizing", "table4"])
    assert through.value.code == own.value.code
    code, _, err = main("analyze", "nope")
    assert code == 2 and err.strip() == ("mjxreward: error: unknown analysis 'nope'; choose one "
                                         f"of {list(analyses.ANALYSES)}")
    assert cli.COMMANDS["analyze"] is cli.analyze


def test_bench_suite_options_reach_the_suite(main):
    code, out, err = main("bench", "planner", "--help")
    assert code == 0, err[-2000:]
    assert "--layouts" in out and "--time-limit" in out


def test_help_is_plain_prose_with_choices(main):
    for sub in ([], ["eval"], ["experiment"], ["render"], ["bench"], ["analyze"]):
        code, text, _ = main(*sub, "--help")
        assert code == 0 and text, sub
        for raw in ("``", ":func:", ":data:", ":mod:", "__tyro"):
            assert raw not in text, (sub, raw)
    p = run("train", "--help")  # the console script: its scene list is the registry's own
    assert p.returncode == 0
    for raw in ("``", ":func:", ":data:", ":mod:", "__tyro"):
        assert raw not in p.stdout, raw
    assert "--scene {A,B}" in p.stdout and "{a2c,ddpg,ppo,sac,td3}" in p.stdout
    flat = " ".join(line.strip("│ ") for line in p.stdout.splitlines())  # the box wraps lines
    assert "{azimuth,azimuth_pbrs,orientation,position,sa,sa_pbrs,sparse, subtask,subtask_pbrs}" in flat


@pytest.mark.slow
@pytest.mark.xdist_group("cli")
def test_refused_checkpoints_are_one_line_errors(tiny_run, tmp_path, main):
    """A corrupted and a foreign checkpoint, through --resume: one line, exit status 2
    (the entry point in this process; the console script's own exit status 2 is
    test_bad_option_is_refused_before_training's)."""
    ref, _ = tiny_run
    broken = tmp_path / "broken"
    shutil.copytree(ref, broken)
    for f in (broken / "checkpoints" / "10" / "meta").rglob("*"):
        if f.is_file():
            f.write_text("{not json")
    code, _, err = main("train", "--resume", str(broken), "--quiet")
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err[-2000:]
    assert lines[0].startswith("mjxreward: error: checkpoint ") and "corrupted" in lines[0]
    foreign = tmp_path / "foreign"
    shutil.copytree(ref, foreign)
    conf = json.loads((foreign / "config.json").read_text())
    conf["config"]["reward"] = "sparse"  # the checkpoints were written by reward sa
    (foreign / "config.json").write_text(json.dumps(conf))
    code, _, err = main("train", "--resume", str(foreign), "--quiet")
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err[-2000:]
    assert "reward: checkpoint has 'sa', this run has 'sparse'" in lines[0]


_LOAD_CHILD = """
import sys
from jax._src.interpreters import mlir
from mjxreward.runner import traced
from mjxreward.runner.checkpoint import tree_digest
from mjxreward.runner.program import make_program
from mjxreward.runner.rundir import read_run_config

refined, in_programs = [], []
refine, compile_ = mlir.refine_polymorphic_shapes, traced.compile_state_program
mlir.refine_polymorphic_shapes = lambda module: refined.append(1) or refine(module)

def counted(*args, **kwargs):
    before = len(refined)
    out = compile_(*args, **kwargs)
    in_programs.append(len(refined) - before)
    return out

traced.compile_state_program = counted
program = make_program(read_run_config(sys.argv[1])[0]).compile()
state, metrics = program.step(program.init())
print(in_programs, program._step.loaded, program._eval.loaded, tree_digest((state, metrics, program.evaluate(state))))
"""


@pytest.mark.slow
@pytest.mark.xdist_group("cli")
def test_a_fresh_process_loads_the_tiny_runs_traced_programs(tiny_run):
    """Scene A across processes (mjxreward.runner.traced): a fresh process building the
    tiny run's configuration loads the training and evaluation programs this process traced
    for it from the store, traces neither, and computes the same bits as this process's
    programs (one iteration and an evaluation from the initial state). The stored programs
    call the physics' module for a symbolic batch with their shapes already refined
    (mjxreward._exported.static), so JAX refines neither again before compiling it."""
    from mjxreward import runner
    from mjxreward.runner.checkpoint import tree_digest
    from mjxreward.runner.rundir import read_run_config

    run_dir, _ = tiny_run
    child = subprocess.run([sys.executable, "-c", _LOAD_CHILD, str(run_dir)], capture_output=True,
                           text=True, timeout=600)
    assert child.returncode == 0, child.stderr[-3000:]
    refines, rest = child.stdout.strip().splitlines()[-1].split("]")
    loaded_step, loaded_eval, digest = rest.split()
    assert (loaded_step, loaded_eval) == ("True", "True"), child.stdout
    assert refines + "]" == "[0, 0]", child.stdout  # neither program refined again
    program = runner.make_program(read_run_config(run_dir)[0])  # the tiny run's own
    state, metrics = program.step(program.init())
    assert tree_digest((state, metrics, program.evaluate(state))) == digest
