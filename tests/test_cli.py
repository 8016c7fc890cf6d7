"""The console script: help texts, and a tiny train + eval on scene A through it."""

import json
import os
import pathlib
import shutil
import subprocess
import sys

import pytest

EXE = shutil.which("mjxreward") or str(pathlib.Path(sys.executable).parent / "mjxreward")


def run(*args, timeout=900):
    p = subprocess.run([EXE, *args], capture_output=True, text=True, timeout=timeout,
                       env=dict(os.environ, PYTHONUNBUFFERED="1"))
    return p


def test_help_lists_subcommands_and_defaults():
    p = run("--help")
    assert p.returncode == 0, p.stderr
    for sub in ("train", "eval", "experiment", "render", "bench"):
        assert sub in p.stdout
    p = run("train", "--help")
    assert p.returncode == 0, p.stderr
    for opt in ("--scene", "--reward", "--algorithm", "--seeds", "--timesteps", "--num-envs",
                "--resume", "--out", "--reward-param"):
        assert opt in p.stdout, opt
    assert "(default: sa)" in p.stdout and "(default: ppo)" in p.stdout
    p = run("experiment", "--help")
    assert p.returncode == 0, p.stderr
    for opt in ("--scale", "--out", "--workers"):
        assert opt in p.stdout, opt


def test_algo_alias():
    # --algo reaches TrainConfig.algorithm (else tyro would reject the unknown flag)
    p = run("train", "--algo", "nope", "--out", "/tmp/never-written")
    assert p.returncode != 0 and "unknown algorithm 'nope'" in (p.stderr + p.stdout)
    p = run("train", "--algo=nope", "--out", "/tmp/never-written")
    assert "unknown algorithm 'nope'" in (p.stderr + p.stdout)


def test_bad_option_is_refused_before_training():
    p = run("train", "--scene", "C", "--out", "/tmp/never-written")
    assert p.returncode != 0
    assert "unknown scene 'C'" in (p.stderr + p.stdout)
    p = run("train", "--reward-param", "sequence_length", "--out", "/tmp/never-written")
    assert p.returncode != 0 and "NAME=VALUE" in (p.stderr + p.stdout)


# One tiny scene-A configuration for the end-to-end CLI tests: 10 iterations, a checkpoint
# every 2, so a run killed after checkpoint 4 is interrupted half-way.
TINY = ["--scene", "A", "--reward", "sa", "--seeds", "2", "--num-envs", "8",
        "--num-minibatches", "2", "--unroll-length", "5", "--timesteps", "400",
        "--policy-hidden", "16", "--value-hidden", "16", "--eval-interval", "2",
        "--eval-episodes", "2", "--episode-length", "20", "--checkpoint-interval", "2",
        "--reward-param", "sequence_length=5", "--quiet"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """The uninterrupted reference run of ``TINY`` through the console script."""
    out = tmp_path_factory.mktemp("cli") / "run"
    p = run("train", *TINY, "--out", str(out))
    assert p.returncode == 0, p.stderr[-3000:]
    return out, p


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
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if k != "wall_time"} for r in rows]


@pytest.mark.slow
@pytest.mark.xdist_group("cli")
def test_tiny_train_then_eval(tiny_run, tmp_path):
    out, p = tiny_run
    summary = json.loads(p.stdout.strip().splitlines()[-1])
    assert len(summary["final"]) == 2 and summary["env_steps"] >= 400
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["config"]["reward_overrides"] == {"sequence_length": 5}
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert {r["seed"] for r in rows} == {0, 1}
    assert (out / "learning_curve.png").exists()
    p = run("eval", str(out), "--episodes", "3")
    assert p.returncode == 0, p.stderr[-3000:]
    metrics = json.loads(p.stdout[p.stdout.index("{"):])
    assert 0.0 <= metrics["success_rate"] <= 1.0 and "collision_rate" in metrics
    p = run("render", str(out), "--out", str(tmp_path / "rollout.gif"), "--width", "64",
            "--height", "48")
    assert p.returncode == 0, p.stderr[-3000:]
    assert (tmp_path / "rollout.gif").read_bytes()[:6] in (b"GIF89a", b"GIF87a")


@pytest.mark.slow
@pytest.mark.xdist_group("cli")
def test_resume_after_sigkill_on_scene_a_equals_uninterrupted_run(tiny_run, tmp_path):
    """Scene A (MJX state, whose treedef repr holds memory addresses): a CLI run SIGKILLed
    right after checkpoint 4, resumed in a fresh process with ``--resume``, ends with the
    bit-identical state and the same evaluation rows as the uninterrupted run."""
    ref, _ = tiny_run
    killed = tmp_path / "killed"
    child = tmp_path / "kill_after_checkpoint_4.py"
    child.write_text(
        "import os, signal, sys\n"
        "from mjxreward import checkpoint, cli\n"
        "save = checkpoint.Checkpointer.save\n"
        "def save_then_die(self, step, *a, **k):\n"
        "    save(self, step, *a, **k)\n"
        "    if step == 4:\n"
        "        os.kill(os.getpid(), signal.SIGKILL)\n"
        "checkpoint.Checkpointer.save = save_then_die\n"
        "cli.main(sys.argv[1:])\n"
        "print('NOT KILLED')\n")
    p = subprocess.run([sys.executable, str(child), "train", *TINY, "--out", str(killed)],
                       capture_output=True, text=True, timeout=900)
    assert p.returncode == -9 and "NOT KILLED" not in p.stdout, p.stderr[-3000:]
    assert sorted(int(d.name) for d in (killed / "checkpoints").iterdir() if d.name.isdigit()) == [2, 4]
    p = run("train", "--resume", str(killed), "--quiet")
    assert p.returncode == 0, p.stderr[-3000:]
    want, got = _checkpoint_meta(ref, 10), _checkpoint_meta(killed, 10)
    assert got["state_sha256"] == want["state_sha256"]  # every array of the full state
    assert got["state_structure"] == want["state_structure"]
    assert _rows(killed) == _rows(ref)
