"""Stopping a parallel experiment: SIGTERM to its process, or its death, stops the cell
workers at a checkpoint instead of leaving them training, orphaned.

Each test runs the experiment in a fresh process (as ``mjxreward experiment`` does) with
two spawned workers and a trainer that, like :func:`mjxreward.train`, checks a
:class:`~mjxreward.runner.signals.SignalGuard` between iterations.
"""

import json
import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from mjxreward import experiments as ex
from test_experiments import SPEC  # its grid: four cells, so two stay queued

HERE = pathlib.Path(__file__).parent


def stoppable_trainer(cell, scale, run_dir):
    """Module level (spawned workers unpickle it). Writes its pid, spends 0.5 s in
    "set-up" outside any guard (a signal then must not be lost), then "trains" for up to
    two minutes until a signal, writing ``stopped`` as its checkpoint."""
    from mjxreward.runner.signals import SignalGuard

    (run_dir / "pid").write_text(str(os.getpid()))
    time.sleep(0.5)
    with SignalGuard() as guard:
        for _ in range(1200):
            if guard.received is not None:
                (run_dir / "stopped").write_text(guard.name)
                raise ex.CellInterrupted(f"{run_dir.name} stopped by {guard.name}", guard.received)
            time.sleep(0.1)
    (run_dir / "metrics.jsonl").write_text("")


SCRIPT = textwrap.dedent("""
    import sys
    import test_experiment_stop as t
    from mjxreward import experiments as ex
    spec = ex.load_spec("synthetic", spec_dir=sys.argv[1])
    try:
        ex.run_experiment(spec, "smoke", sys.argv[2], train_cell=t.stoppable_trainer,
                          workers=int(sys.argv[3]), log=lambda s: print(s, flush=True))
    except ex.CellInterrupted as e:
        print("INTERRUPTED", e.signum, e, flush=True)
        raise SystemExit(128 + e.signum)
""")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie (exited, not yet reaped by its new parent) counts as gone.
    try:
        return pathlib.Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def _start(tmp_path, workers=2):
    (tmp_path / "synthetic.toml").write_text(SPEC)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, str(tmp_path), str(out), str(workers)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 120
    while len(list(out.glob("cells/*/pid"))) < workers:
        assert proc.poll() is None and time.time() < deadline, proc.communicate()[0]
        time.sleep(0.05)
    pids = [int(p.read_text()) for p in out.glob("cells/*/pid")]
    return proc, out, pids


def _wait_gone(pids, seconds):
    deadline = time.time() + seconds
    while any(_alive(p) for p in pids) and time.time() < deadline:
        time.sleep(0.1)
    return [p for p in pids if _alive(p)]


@pytest.mark.parametrize("sig, workers", [(signal.SIGTERM, 2), (signal.SIGINT, 2), (signal.SIGTERM, 1)])
def test_a_signal_to_the_experiment_stops_its_workers_at_a_checkpoint(tmp_path, sig, workers):
    """Workers: the signal is forwarded. Serially (the cell trains in the experiment's own
    process): the same stop, with the signal's own exit status."""
    proc, out, pids = _start(tmp_path, workers)
    proc.send_signal(sig)
    try:
        text, _ = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    assert proc.returncode == 128 + sig, text
    if workers == 2:
        assert f"INTERRUPTED {int(sig)} stopped by {sig.name}: 4 cell(s)" in text, text
    else:
        assert f"INTERRUPTED {int(sig)} scene-A_reward-sparse" in text and f"stopped by {sig.name}" in text
    assert not _wait_gone(pids, 5)  # no orphan trains on
    started = {p.parent.name for p in out.glob("cells/*/pid")}
    assert len(started) == workers  # the queued cells never started
    for name in started:  # each running cell reached its checkpoint, and none is done
        assert (out / "cells" / name / "stopped").read_text() == sig.name
    assert not list(out.glob("cells/*/DONE"))
    part = json.loads((out / "provenance.json").read_text())["parts"][-1]
    assert part["status"] == "stopped" and part["wall_seconds"] is not None
    assert sorted(part["cells_trained"]) == sorted(started)  # not the cells never reached
    assert "stopped ()" not in text  # a cancelled cell says "not started"


def test_workers_of_a_killed_experiment_stop_at_a_checkpoint(tmp_path):
    """SIGKILL cannot be forwarded: the workers notice that their parent is gone."""
    proc, out, pids = _start(tmp_path)
    proc.kill()
    proc.communicate(timeout=30)
    assert not _wait_gone(pids, 30)
    for name in {p.parent.name for p in out.glob("cells/*/pid")}:
        assert (out / "cells" / name / "stopped").read_text() == "SIGTERM"


def test_cell_interrupted_keeps_its_signal_across_processes():
    import pickle

    e = pickle.loads(pickle.dumps(ex.CellInterrupted("x stopped", signal.SIGTERM)))
    assert (str(e), e.signum) == ("x stopped", signal.SIGTERM)
