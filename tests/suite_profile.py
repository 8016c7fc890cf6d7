"""Where the suite's time goes: a pytest plugin and its report (``make test-profile``).

The plugin writes, for every xdist worker, one JSON line per test phase (setup, call,
teardown: its duration) and one per XLA compilation the worker asks for (the test that
asked, the module's name, its persistent-cache key, whether the cache had it, and the
seconds spent). The Python processes a test starts (the CLI, experiment workers, Ray and
SLURM tasks, notebook kernels) write their compiles too, and their lifetimes
(``tests/profile_child/sitecustomize.py``); their time is also in the test's own duration.

    make test-profile                      # the full suite, cold cache, into runs/suite-profile
    python tests/suite_profile.py runs/suite-profile   # the tables again

The report gives each worker's busy time (the makespan's floor), the time per file and per
test, and the compile time: in total, per module name and per test, and how much of it a
second compile of the same key wasted, then the child processes' lifetimes and compile time
per test. Figures move by about 10% between runs on one
machine (other load, the VM); compare runs made on one machine in one sitting.
"""

from __future__ import annotations

import collections
import json
import os
import pathlib
import sys
import threading
import time

_DIR = os.environ.get("SUITE_PROFILE_DIR", "runs/suite-profile")
_CURRENT: dict[str, str | None] = {"test": None}
_LOCAL = threading.local()
_FILES: dict[str, object] = {}


def _write(kind: str, record: dict) -> None:
    if kind not in _FILES:
        pathlib.Path(_DIR).mkdir(parents=True, exist_ok=True)
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        if os.environ.get("SUITE_PROFILE_CHILD"):
            worker = f"child{os.getpid()}"
        _FILES[kind] = open(pathlib.Path(_DIR) / f"{kind}-{worker}.jsonl", "a")
    _FILES[kind].write(json.dumps(record) + "\n")
    _FILES[kind].flush()


def _hook(compiler, test) -> None:
    """Wraps ``compiler``'s compile entry point and its persistent-cache read (private names
    of jax 0.9) so that each compile writes a record naming ``test()``."""
    read, compile_ = compiler._cache_read, compiler.compile_or_get_cached

    def cache_read(module_name, cache_key, *args, **kwargs):
        found = read(module_name, cache_key, *args, **kwargs)
        _LOCAL.key, _LOCAL.hit = cache_key, found[0] is not None
        return found

    def compile_or_get_cached(backend, computation, *args, **kwargs):
        _LOCAL.key = _LOCAL.hit = None
        start = time.perf_counter()
        out = compile_(backend, computation, *args, **kwargs)
        try:
            name = str(computation.operation.attributes["sym_name"]).strip('"')
        except (AttributeError, KeyError):
            name = "?"
        _write("compiles", {"test": test(), "module": name, "key": _LOCAL.key,
                            "hit": _LOCAL.hit, "seconds": time.perf_counter() - start})
        return out

    compiler._cache_read, compiler.compile_or_get_cached = cache_read, compile_or_get_cached


def pytest_configure(config):
    """Hooks this worker's compiles, and, through ``tests/profile_child`` on the
    ``PYTHONPATH`` that child processes inherit, those of every Python process a test
    starts (they name the test by ``PYTEST_CURRENT_TEST``, which pytest exports)."""
    try:
        from jax._src import compiler
        _hook(compiler, lambda: _CURRENT["test"])
    except (ImportError, AttributeError) as e:  # pragma: no cover - another JAX
        print(f"suite_profile: no compile records ({e})", file=sys.stderr)
        return
    here = pathlib.Path(__file__).resolve().parent  # profile_child/ imports this module
    os.environ["SUITE_PROFILE_DIR"] = str(pathlib.Path(_DIR).resolve())
    os.environ["PYTHONPATH"] = os.pathsep.join(
        [str(here / "profile_child"), str(here)]
        + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])


def child_start() -> None:
    """In a child process (``tests/profile_child/sitecustomize.py``): hooks JAX's compiler
    the moment it is imported (a child that never imports JAX pays nothing), and at exit
    writes the child's life, from interpreter start, as one ``children`` record."""
    import atexit
    import importlib.abc
    import importlib.util

    started = time.time()
    test = lambda: os.environ.get("PYTEST_CURRENT_TEST", "?").split(" ")[0]  # noqa: E731

    class _AfterCompiler(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target=None):
            if name != "jax._src.compiler":
                return None
            sys.meta_path.remove(self)
            spec = importlib.util.find_spec(name)
            run = spec.loader.exec_module

            def exec_module(module):
                run(module)
                try:
                    _hook(module, test)
                except AttributeError:  # pragma: no cover - another JAX
                    pass
            spec.loader.exec_module = exec_module
            return spec

    sys.meta_path.insert(0, _AfterCompiler())
    atexit.register(lambda: _write("children", {
        "test": test(), "pid": os.getpid(), "argv": " ".join(sys.argv)[:200],
        "seconds": time.time() - started}))


def pytest_runtest_logstart(nodeid, location):
    _CURRENT["test"] = nodeid


def pytest_runtest_logreport(report):
    if os.environ.get("PYTEST_XDIST_WORKER") is None and getattr(report, "node", None) is not None:
        return  # the controller's copy of a worker's report
    _write("times", {"test": report.nodeid, "when": report.when, "seconds": report.duration,
                     "end": time.time()})


def _read(folder: pathlib.Path, kind: str) -> dict[str, list[dict]]:
    return {p.stem.split("-", 1)[1]: [json.loads(line) for line in p.read_text().splitlines() if line]
            for p in sorted(folder.glob(f"{kind}-*.jsonl"))}


def report(folder: str | os.PathLike, top: int = 20) -> str:
    """The tables of a profiled run's folder.

    >>> import tempfile
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (d / "times-gw0.jsonl").write_text(
    ...     '{"test": "t.py::a", "when": "call", "seconds": 3.0, "end": 13.0}\\n'
    ...     '{"test": "t.py::b", "when": "call", "seconds": 1.0, "end": 14.0}\\n')
    >>> _ = (d / "compiles-gw0.jsonl").write_text(
    ...     '{"test": "t.py::a", "module": "jit_f", "key": "k", "hit": false, "seconds": 2.0}\\n'
    ...     '{"test": "t.py::b", "module": "jit_f", "key": "k", "hit": false, "seconds": 0.5}\\n')
    >>> print(report(d, top=2))  # doctest: +NORMALIZE_WHITESPACE
    worker gw0: busy 4 s over 4 s, 2 test phases
    tests: 4 s in all
    by file: 4 s t.py
    by test: 3.0 s t.py::a | 1.0 s t.py::b
    compiles: 2 (2.5 s); cache misses 2 (2.5 s), hits 0 (0.0 s); a key compiled again: 0.5 s
    compile by module: 2.5 s x2 jit_f
    compile by test: 2.0 s t.py::a | 0.5 s t.py::b
    """
    folder = pathlib.Path(folder)
    lines, per_test, per_file = [], collections.Counter(), collections.Counter()
    for worker, rows in _read(folder, "times").items():
        busy = sum(r["seconds"] for r in rows)
        span = max(r["end"] for r in rows) - min(r["end"] - r["seconds"] for r in rows)
        lines.append(f"worker {worker}: busy {busy:.0f} s over {span:.0f} s, {len(rows)} test phases")
        for r in rows:
            per_test[r["test"]] += r["seconds"]
            per_file[r["test"].split("::")[0]] += r["seconds"]
    lines.append(f"tests: {sum(per_test.values()):.0f} s in all")
    lines.append("by file: " + " | ".join(f"{s:.0f} s {f}" for f, s in per_file.most_common(top)))
    lines.append("by test: " + " | ".join(f"{s:.1f} s {t}" for t, s in per_test.most_common(top)))
    compiles = [r for rows in _read(folder, "compiles").values() for r in rows]
    if compiles:
        misses = [r for r in compiles if r["hit"] is False]
        hits = [r for r in compiles if r["hit"]]
        by_key = collections.defaultdict(list)
        for r in misses:
            by_key[r["key"]].append(r["seconds"])
        again = sum(sum(v) - max(v) for v in by_key.values())
        lines.append(f"compiles: {len(compiles)} ({sum(r['seconds'] for r in compiles):.1f} s); "
                     f"cache misses {len(misses)} ({sum(r['seconds'] for r in misses):.1f} s), "
                     f"hits {len(hits)} ({sum(r['seconds'] for r in hits):.1f} s); "
                     f"a key compiled again: {again:.1f} s")
        by_module, count, by_test = collections.Counter(), collections.Counter(), collections.Counter()
        for r in misses:
            by_module[r["module"]] += r["seconds"]
            count[r["module"]] += 1
            by_test[r["test"]] += r["seconds"]
        lines.append("compile by module: " + " | ".join(
            f"{s:.1f} s x{count[m]} {m}" for m, s in by_module.most_common(top)))
        lines.append("compile by test: " + " | ".join(
            f"{s:.1f} s {t}" for t, s in by_test.most_common(top)))
    children = [r for rows in _read(folder, "children").values() for r in rows]
    if children:
        life, inside = collections.Counter(), collections.Counter()
        for r in children:
            life[r["test"]] += r["seconds"]
        for worker, rows in _read(folder, "compiles").items():
            if worker.startswith("child"):
                for r in rows:
                    inside[r["test"]] += r["seconds"]
        lines.append(f"child processes: {len(children)}, alive {sum(life.values()):.0f} s, "
                     f"compiling {sum(inside.values()):.0f} s")
        lines.append("children by test (alive, compiling): " + " | ".join(
            f"{s:.0f} s, {inside[t]:.0f} s {t}" for t, s in life.most_common(top)))
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(sys.argv[1] if len(sys.argv) > 1 else _DIR))
