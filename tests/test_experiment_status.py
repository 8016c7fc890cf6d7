"""Where an experiment stands: cell states and the time left, from hand-made cell folders
whose rates are worked out by hand."""

import json
import os
import pathlib
import shutil
import subprocess
import sys

import pytest

from mjxreward import experiments as ex

# 100 env steps per iteration, 10 iterations: a budget of 1000 env steps per seed.
SPEC = """
name = "timed"
title = "Status check"
[grid]
scene = ["A"]
reward = ["sparse", "sa"]
algorithm = ["ppo", "a2c"]
[scales.smoke]
seeds = 2
num_envs = 10
unroll_length = 10
num_minibatches = 2
timesteps = 1000
"""


def _cell(out, reward, algorithm, *, done=False, checkpoint=None, last=None, log=False):
    d = out / "cells" / f"scene-A_reward-{reward}_algorithm-{algorithm}"
    d.mkdir(parents=True)
    if last is not None or checkpoint is not None:
        (d / "config.json").write_text(json.dumps(
            {"iterations": 10, "steps_per_iteration": 100, "config": {"seeds": 2, "num_envs": 10},
             "git": {"commit": "abc1234"}}))
    if last is not None:  # (env_steps, wall_time) of the last evaluation, seeds 0 and 1
        rows = [{"seed": s, "env_steps": t, "wall_time": w} for t, w in ((0, 1.0), last) for s in (0, 1)]
        (d / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    if checkpoint is not None:
        (d / "checkpoints" / str(checkpoint)).mkdir(parents=True)
    if log:
        (d / "train.log").write_text("")
    if done:
        (d / ex.DONE).write_text("ok\n")
    return d


def test_read_cell_run_by_hand(tmp_path):
    out = tmp_path / "out"
    assert ex.read_cell_run(out / "nothing") is None
    d = _cell(out, "sa", "ppo", checkpoint=4, last=(400, 90.0))
    assert ex.read_cell_run(d) == ex.CellRun(
        seeds=2, num_envs=10, steps_per_iteration=100, budget=1000, train_seconds=90.0,
        timed_steps=400, done=False, git={"commit": "abc1234"},
        config=json.loads((d / "config.json").read_text())["config"])
    started = _cell(out, "sa", "a2c", checkpoint=0)  # config written, no evaluation yet
    run = ex.read_cell_run(started)
    assert (run.train_seconds, run.timed_steps, run.done) == (None, 0, False)
    (started / "config.json").write_text("{")  # torn write: unreadable, so unknown
    assert ex.read_cell_run(started) is None


@pytest.fixture
def spec(tmp_path):
    (tmp_path / "timed.toml").write_text(SPEC)
    return ex.load_spec("timed", spec_dir=tmp_path)


def test_states_and_time_left_by_hand(spec, tmp_path):
    out = tmp_path / "out"
    (out / "cells").mkdir(parents=True)
    done = _cell(out, "sparse", "ppo", done=True, last=(1000, 200.0))
    _cell(out, "sa", "ppo", checkpoint=4, last=(400, 90.0))
    _cell(out, "sa", "a2c", log=True)  # started, nothing measured yet
    rows = {r.name.split("_reward-")[1]: r for r in ex.experiment_progress(spec, "smoke", out)}
    assert [r.state for r in rows.values()] == ["done", "not started", "part-way", "part-way"]
    # PPO's rate from its done cell: 200 s / (2 seeds x 1000 steps) = 0.1 s per seed-step.
    assert rows["sa_algorithm-ppo"].resumable == 400
    assert rows["sa_algorithm-ppo"].remaining_seconds == pytest.approx(0.1 * 2 * 600)
    assert rows["sparse_algorithm-ppo"].remaining_seconds == 0.0
    # A2C has timed nothing: its cells' time left is unknown, and said so.
    assert rows["sparse_algorithm-a2c"].budget == 1000 and rows["sparse_algorithm-a2c"].seeds == 2
    assert rows["sparse_algorithm-a2c"].remaining_seconds is None
    text = ex.format_progress(list(rows.values()), workers=2)
    # 120 s left on PPO's one cell: with 2 workers the one cell bounds the wall time.
    assert text.splitlines()[-1] == ("1/4 done, 2 part-way, 1 not started; left: about 2 min of "
                                     "training, 2 min of wall time with 2 worker(s) (plus 2 "
                                     "cell(s) of an algorithm not yet timed)")
    assert "| scene-A_reward-sa_algorithm-ppo | ppo | part-way | 2 | 400 / 1,000 | 2 min | 2 min |" in text
    # No done cell: the rate is the median of the part-way clocks so far,
    # 200 / (2 x 1000) = 0.1 and 90 / (2 x 400) = 0.1125 -> 0.10625.
    (done / ex.DONE).unlink()
    (done / "checkpoints" / "8").mkdir(parents=True)
    rows = {r.name.split("_reward-")[1]: r for r in ex.experiment_progress(spec, "smoke", out)}
    assert rows["sparse_algorithm-ppo"].remaining_seconds == pytest.approx(0.10625 * 2 * 200)
    assert rows["sa_algorithm-ppo"].remaining_seconds == pytest.approx(0.10625 * 2 * 600)
    with pytest.raises(ValueError, match="workers must be an integer >= 1, got 0"):
        ex.format_progress(list(rows.values()), workers=0)


def test_a_part_way_cell_is_timed_by_its_steady_pace_not_its_pauses(spec, tmp_path):
    """Evaluations every 100 steps at 10 s each, but one interval held a 300-s pause (a
    SIGSTOP): the steady pace is the median interval, 10 s / 100 steps / 2 seeds = 0.05 s
    per seed-step, so 600 steps x 2 seeds are 60 s, where the clock so far (331 s over
    400 steps) would say 331 / 800 x 1200 = 496.5 s. With only two intervals the clock is
    all there is."""
    out = tmp_path / "out"
    d = _cell(out, "sa", "ppo", checkpoint=4, last=(400, 331.0))
    walls = {0: 1.0, 100: 11.0, 200: 21.0, 300: 321.0, 400: 331.0}
    rows = [{"seed": s, "env_steps": t, "wall_time": w} for t, w in walls.items() for s in (0, 1)]
    (d / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert ex.read_cell_run(d).seconds_per_step == pytest.approx(0.1)  # median of 0.1, 0.1, 3, 0.1
    row = {r.name: r for r in ex.experiment_progress(spec, "smoke", out)}[d.name]
    assert row.remaining_seconds == pytest.approx(0.05 * 2 * 600)
    (d / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows if r["env_steps"] >= 200))
    assert ex.read_cell_run(d).seconds_per_step is None  # 2 intervals: 300 s and 10 s
    row = {r.name: r for r in ex.experiment_progress(spec, "smoke", out)}[d.name]
    assert row.remaining_seconds == pytest.approx(331 / 800 * 1200)


def test_a_done_cell_the_scale_gives_more_seeds_is_shown_extending(spec, tmp_path):
    """A finished 2-seed cell under a scale of 4 seeds trains 2 more in its extension
    folder: part-way (the new seeds, from the extension's checkpoint, at the cell's rate),
    then done once the extension is, before the experiment merges it."""
    spec.scales["smoke"]["seeds"] = 4
    out = tmp_path / "out"
    (out / "cells").mkdir(parents=True)
    d = _cell(out, "sparse", "ppo", done=True, last=(1000, 200.0))
    ext = d / "extend-seeds-2-4"
    (ext / "checkpoints" / "3").mkdir(parents=True)
    (ext / "config.json").write_text((d / "config.json").read_text())
    row = ex.experiment_progress(spec, "smoke", out)[0]
    assert (row.state, row.seeds, row.resumable) == ("part-way", 2, 300)
    assert row.remaining_seconds == pytest.approx(0.1 * 2 * 700)  # 0.1 s per seed-step
    (ext / ex.DONE).write_text("ok\n")
    row = ex.experiment_progress(spec, "smoke", out)[0]
    assert (row.state, row.seeds, row.remaining_seconds) == ("done", 4, 0.0)


def test_many_cells_share_the_workers(spec, tmp_path):
    """Four PPO-timed hours of cells on 2 workers: half the training time of wall time."""
    rows = [ex.CellProgress(f"c{i}", "ppo", "not started", 1, 100, 0, None, 3600.0) for i in range(4)]
    assert ex.format_progress(rows, workers=2).endswith(
        "left: about 4 h 00 min of training, 2 h 00 min of wall time with 2 worker(s)")


def test_cli_status_reads_a_folder_and_refuses_a_non_experiment(spec, tmp_path):
    exe = shutil.which("mjxreward") or str(pathlib.Path(sys.executable).parent / "mjxreward")
    out = tmp_path / "out"
    (out / "cells").mkdir(parents=True)
    _cell(out, "sparse", "ppo", done=True, last=(1000, 200.0))
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.run([exe, "experiment", str(tmp_path / "timed.toml"), "--out", str(out), "--status"],
                       capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "1/4 done, 0 part-way, 3 not started" in p.stdout
    assert not (out / "report.md").exists()  # nothing trained, nothing written
    p = subprocess.run([exe, "experiment", str(tmp_path / "timed.toml"), "--out", str(tmp_path), "--status"],
                       capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 2
    assert p.stderr.strip() == (f"mjxreward: error: --out {str(tmp_path)!r} holds no experiment (no "
                                "cells/ folder); give the --out of an earlier mjxreward experiment")


def test_status_reader_skips_a_line_being_written(tmp_path):
    # A writer in another process appends half a row and pauses: the reader sees the
    # whole rows and not the partial one (it used to raise JSONDecodeError).
    import subprocess
    import sys

    from mjxreward.experiments import read_rows

    (tmp_path / "metrics.jsonl").write_text('{"seed": 0, "env_steps": 0, "success_rate": 0.0}\n')
    code = ("import sys, time; f = open(sys.argv[1], 'a'); f.write('{\"seed\": 0, \"env_st'); "
            "f.flush(); print('written', flush=True); time.sleep(30)")
    p = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "metrics.jsonl")],
                         stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "written"
        assert read_rows(tmp_path) == [{"seed": 0, "env_steps": 0, "success_rate": 0.0}]
    finally:
        p.kill()
        p.wait()


def test_the_run_reader_never_fails_on_a_line_being_written(tmp_path):
    # A writer process appends rows a few characters at a time while this one reads:
    # every read returns complete rows only, in order, and in the end all of them.
    import subprocess
    import sys
    import time

    from mjxreward.runner.rundir import read_run

    d = tmp_path / "run"
    d.mkdir()
    writer = subprocess.Popen([sys.executable, "-c", (
        "import json, sys, time\n"
        "f = open(sys.argv[1], 'a')\n"
        "for i in range(40):\n"
        "    line = json.dumps({'seed': 0, 'env_steps': i, 'wall_time': i / 10, 'pad': 'x' * 50}) + '\\n'\n"
        "    for k in range(0, len(line), 7):\n"
        "        f.write(line[k:k + 7]); f.flush(); time.sleep(0.0005)\n"), str(d / "metrics.jsonl")])
    seen = []
    while writer.poll() is None:
        run = read_run(d)
        steps = [r["env_steps"] for r in run.rows]
        assert steps == list(range(len(steps)))
        assert run.timed_steps == (steps[-1] if steps else 0)
        seen.append(len(steps))
        time.sleep(0.001)
    assert writer.returncode == 0 and len(read_run(d).rows) == 40
    assert len(set(seen)) > 5  # the reads really overlapped the writes
