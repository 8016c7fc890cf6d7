"""Shared test set-up: CPU only, a persistent compilation cache, float32 throughout."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
_CACHE = os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR",
    os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), ".jax_cache"),
)

# The suite is bound by XLA compile time, not run time: LLVM at -O0 compiled the scene-A
# tests 23% faster (measured 2026-12-14, jax 0.9.2: 67.7 s -> 52.2 s for two of them, cold
# cache). Floats may differ from the default level's in the last bits, so every bit-exact
# comparison in the suite is between runs of one process tree, at one level (children
# inherit XLA_FLAGS). Stored floats, computed elsewhere (the pre-layout checkpoint of
# tests/test_layout.py), are compared within a tolerance that covers both another CPU and
# another level. Benchmarks and real runs keep XLA's default; MJXREWARD_TEST_XLA_OPT=1 runs
# the suite at the default level.
if os.environ.get("MJXREWARD_TEST_XLA_OPT") != "1" and "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0").strip()

import mjxreward.envs  # noqa: E402,F401  (sets the CPU XLA flags before JAX starts)
import jax  # noqa: E402

jax.config.update("jax_compilation_cache_dir", _CACHE)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


import gc  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import pytest  # noqa: E402

# A full garbage collection scans every live object, and a worker's live objects grow with
# JAX's caches of the programs it has traced, test after test. Python starts one each time
# the objects that survived the young collections pass a quarter of those already old:
# tests/test_env.py with tests/test_training.py in one process made 26 of them in 244 s,
# 11 s in all (2026-12-25, this repository's 2-core AMD EPYC, python 3.11.7, jax 0.9.2).
# The young generations are still collected as usual; the full collection runs between
# tests instead, at most once a minute, so cyclic garbage still goes.
FULL_GC_INTERVAL_S = 60.0
gc.set_threshold(*gc.get_threshold()[:2], 2**30)
_last_full_gc = time.monotonic()


def pytest_runtest_teardown(item, nextitem):
    global _last_full_gc
    if time.monotonic() - _last_full_gc >= FULL_GC_INTERVAL_S:
        gc.collect()
        _last_full_gc = time.monotonic()


@pytest.fixture
def killed_after_checkpoint(tmp_path):
    """``run(step, cli_args)``: runs ``mjxreward <cli_args>`` in a child process that
    SIGKILLs itself right after writing checkpoint ``step``; returns the finished process
    (``returncode`` -9 when it was killed there)."""

    def run(step: int, args):
        child = tmp_path / f"kill_after_checkpoint_{step}.py"
        child.write_text(
            "import os, signal, sys\n"
            "from mjxreward import cli\n"
            "from mjxreward.runner import checkpoint\n"
            "save = checkpoint.Checkpointer.save\n"
            "def save_then_die(self, step, *a, **k):\n"
            "    save(self, step, *a, **k)\n"
            f"    if step == {int(step)}:\n"
            "        os.kill(os.getpid(), signal.SIGKILL)\n"
            "checkpoint.Checkpointer.save = save_then_die\n"
            "cli.main(sys.argv[1:])\n"
            "print('NOT KILLED')\n")
        return subprocess.run([sys.executable, str(child), *map(str, args)], capture_output=True,
                              text=True, timeout=900)

    return run
