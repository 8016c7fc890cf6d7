"""tests/suite_profile.py (``make test-profile``) records what it says: per-test phases, and
each compile with its cache key and whether the persistent cache had it, in the workers and
in the processes their tests start."""

import json
import os
import pathlib
import re
import subprocess
import sys

HERE = pathlib.Path(__file__).resolve().parent

_TEST = """
import jax, jax.numpy as jnp

def test_compiles_twice_the_same_program():
    f = lambda x: jnp.sin(x) * 2.0
    jax.jit(f)(jnp.ones(3)).block_until_ready()
    jax.clear_caches()  # the in-memory cache forgets; the persistent one answers
    jax.jit(f)(jnp.ones(3)).block_until_ready()

def test_a_child_process_compiles():
    import subprocess, sys
    subprocess.run([sys.executable, "-c", "import jax, jax.numpy as jnp; "
                    "jax.jit(lambda x: x * 3.0)(jnp.ones(2)).block_until_ready()"], check=True)
"""


def test_the_profile_records_phases_and_compiles_with_their_cache_hits(tmp_path):
    (tmp_path / "test_probe.py").write_text(_TEST)
    out = tmp_path / "profile"
    # The child pytest is no xdist worker, even when this test runs in one (the plugin
    # names its files by PYTEST_XDIST_WORKER).
    parent = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_XDIST")}
    env = dict(parent, SUITE_PROFILE_DIR=str(out), PYTHONPATH=str(HERE),
               JAX_COMPILATION_CACHE_DIR=str(tmp_path / "cache"), JAX_PLATFORMS="cpu",
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
               JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")
    p = subprocess.run([sys.executable, "-m", "pytest", "-p", "suite_profile", "-q", "-p",
                        "no:cacheprovider", str(tmp_path / "test_probe.py")], cwd=tmp_path,
                       env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    times = [json.loads(line) for line in (out / "times-main.jsonl").read_text().splitlines()]
    assert [t["when"] for t in times] == ["setup", "call", "teardown"] * 2
    assert [t["test"].split("::")[1] for t in times[::3]] == [
        "test_compiles_twice_the_same_program", "test_a_child_process_compiles"]
    compiles = [json.loads(line) for line in (out / "compiles-main.jsonl").read_text().splitlines()]
    mine = [c for c in compiles if c["module"] == "jit__lambda"]
    assert [c["hit"] for c in mine] == [False, True] and mine[0]["key"] == mine[1]["key"]
    assert not [c for c in compiles if c["module"] == "jit__lambda" and "child" in c["test"]]
    (child,) = out.glob("compiles-child*.jsonl")  # the child's own file, named by its pid
    theirs = [json.loads(line) for line in child.read_text().splitlines()]
    assert [c["test"].split("::")[1] for c in theirs if c["module"] == "jit__lambda"] == [
        "test_a_child_process_compiles"]
    (life,) = [json.loads(line) for line in next(out.glob("children-*.jsonl")).read_text().splitlines()]
    assert life["test"].endswith("::test_a_child_process_compiles") and life["seconds"] > 0
    sys.path.insert(0, str(HERE))
    try:
        import suite_profile
    finally:
        sys.path.remove(str(HERE))
    text = suite_profile.report(out)
    assert "worker main: busy" in text and "jit__lambda" in text
    assert re.search(r"hits [1-9]", text), text
    assert re.search(r"child processes: 1, alive \d+ s, compiling \d+ s", text), text


def test_the_cpu_profile_sorts_samples_by_activity_process_and_test(tmp_path):
    """tests/cpu_profile.py (``make test-cpu-profile``) on py-spy's raw format, by hand: a
    worker's command line split over two lines by its newline, a child's holding ``;``,
    and a lowering that traces counted once, as lowering."""
    import cpu_profile

    worker = 'process 7:"python -u -c import sys\nexec(eval(sys.stdin.readline()))"'
    child = 'process 9:"python -c from multiprocessing.spawn import spawn_main; spawn_main()"'
    lines = [
        f"{worker};test_a (test_x.py:3);_pjit_lowering (jax/_src/pjit.py:1);"
        "trace_to_jaxpr (jax/_src/interpreters/partial_eval.py:2) 10",
        f"{worker};test_b (test_y.py:8);f (numpy/core.py:1) 5",
        f"{worker};{child};_find_and_load (<frozen importlib._bootstrap>:1) 20",
        'process 11:"python -m ipykernel_launcher -f k.json";'
        "_batch_jaxpr_inner (jax/_src/interpreters/batching.py:9) 15",
    ]
    path = tmp_path / "samples.txt"
    path.write_text("\n".join(lines) + "\n")
    t = cpu_profile.tables(path.read_text().splitlines(keepends=True), rate=5)
    assert t["total"] == 10.0  # 50 samples at 5 Hz
    assert t["by_category"] == {"lowering": 2.0, "other": 1.0, "import": 4.0, "vmap batching": 3.0}
    assert t["by_kind"] == {"worker": {"lowering": 2.0, "other": 1.0}, "child": {"import": 4.0},
                            "kernel": {"vmap batching": 3.0}}
    assert t["by_test"] == {"test_x.py::test_a": {"lowering": 2.0}, "test_y.py::test_b": {"other": 1.0}}
    assert t["processes"]["xdist worker"] == 1 and len(t["by_process"]) == 3
    text = cpu_profile.report(path, rate=5)
    assert "CPU seconds of running Python threads: 10" in text
    assert "import 4 s (40%)" in text and "4 s test_x.py::test_a" not in text
    assert "2 s test_x.py::test_a: lowering 2" in text
