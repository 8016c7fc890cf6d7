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


@pytest.mark.slow
@pytest.mark.xdist_group("cli")
def test_tiny_train_then_eval(tmp_path):
    out = tmp_path / "run"
    p = run("train", "--scene", "A", "--reward", "sa", "--seeds", "2", "--num-envs", "8",
            "--num-minibatches", "2", "--unroll-length", "5", "--timesteps", "80",
            "--policy-hidden", "16", "--value-hidden", "16", "--eval-interval", "1",
            "--eval-episodes", "2", "--episode-length", "20", "--reward-param",
            "sequence_length=5", "--out", str(out), "--quiet")
    assert p.returncode == 0, p.stderr[-3000:]
    summary = json.loads(p.stdout.strip().splitlines()[-1])
    assert len(summary["final"]) == 2 and summary["env_steps"] >= 80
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
