"""Where the suite's CPU goes, by activity: the report of ``make test-cpu-profile``.

``make test-profile`` (tests/suite_profile.py) times tests and XLA compiles; it cannot say
what the rest of a test's time is. This reads a sampling profile of the whole suite taken
by py-spy, which follows every process the suite starts (the two xdist workers, notebook
kernels, CLI children, experiment workers, Ray and SLURM tasks), and sorts each sample of
a running Python thread by what it was doing:

* ``lowering``: JAX lowering a traced program to StableHLO (``jax._src.interpreters.mlir``);
* ``vmap batching``: ``jax.vmap`` rewriting a traced program (``interpreters/batching.py``),
  which for an MJX env means the whole physics once per batch shape;
* ``tracing``: JAX tracing Python into a jaxpr, outside the two above;
* ``import``: importing modules (each new process pays it again);
* ``compile call``: inside JAX's call of the XLA compiler. XLA compiles on threads of its
  own that py-spy does not see, so this is a small part of the compile time;
  ``make test-profile`` measures that;
* ``other``: everything else, the tests' own Python and NumPy among it. py-spy counts some
  waits as running (``selectors``, ``threading``), so this is an upper bound.

A sample belongs to the first category in that order whose marker is anywhere in its
stack (a lowering that traces counts as lowering).

    make test-cpu-profile                       # the suite under py-spy, cold cache
    python tests/cpu_profile.py runs/cpu-profile/samples.txt   # the tables again
"""

from __future__ import annotations

import collections
import re
import sys

#: (category, markers): the first category with a marker in a sample's stack is its own.
CATEGORIES = (
    ("compile call", ("backend_compile", "compile_or_get_cached")),
    ("lowering", ("lower_sharding_computation", "lower_jaxpr_to_module", "jaxpr_subcomp",
                  "_pjit_lowering", "interpreters/mlir.py")),
    ("vmap batching", ("interpreters/batching.py",)),
    ("tracing", ("trace_to_jaxpr", "interpreters/partial_eval.py")),
    ("import", ("_find_and_load",)),
)
ORDER = tuple(c for c, _ in CATEGORIES) + ("other",)

_PROCESS = re.compile(r'process (\d+):"(.*?)"?$', re.S)
_TEST = re.compile(r"(test_\w+) \((test_\w+\.py):\d+\)")


def category(stack: str) -> str:
    """The activity of one sample, from its stack (frames joined by ``;``).

    >>> category("main (x.py:1);trace_to_jaxpr (jax/_src/pe.py:9);_batch_jaxpr_inner (jax/_src/interpreters/batching.py:4)")
    'vmap batching'
    >>> category("main (x.py:1);_find_and_load (<frozen importlib._bootstrap>:1176)")
    'import'
    >>> category("main (x.py:1)")
    'other'
    """
    for name, markers in CATEGORIES:
        if any(m in stack for m in markers):
            return name
    return "other"


def kind(command: str) -> str:
    """``worker`` (an xdist worker), ``kernel`` (a notebook's) or ``child`` (any other
    process a test started), from a process's command line.

    >>> kind('python -u -c import sys\\nexec(eval(sys.stdin.readline()))')
    'worker'
    >>> kind("python -m ipykernel_launcher -f k.json"), kind("mjxreward train --scene A")
    ('kernel', 'child')
    """
    if "exec(eval(sys.stdin" in command:
        return "worker"
    return "kernel" if "ipykernel_launcher" in command else "child"


def samples(lines):
    """``(count, processes, frames)`` of each stack of py-spy's raw output (``-f raw``:
    one ``frame;frame;... count`` per line, the processes first with ``--subprocesses``).
    A command line with a newline in it splits its stack over two lines; they are joined.
    ``processes`` is ``[(pid, command), ...]``, outermost first."""
    pending = ""
    for line in lines:
        line = pending + line.rstrip("\n")
        head, _, count = line.rpartition(" ")
        if not count.isdigit():
            pending = line + "\n"
            continue
        pending = ""
        procs, rest = [], head
        while rest.startswith("process "):  # a command line may hold ';': match up to '";'
            end = rest.find('";', 0)
            end = len(rest) if end < 0 else end
            m = _PROCESS.match(rest[: end + 1])
            procs.append((m.group(1), m.group(2)) if m else ("?", rest[:end]))
            rest = rest[end + 2:]
        frames = rest.split(";") if rest else []
        yield int(count), procs, frames


def tables(lines, rate: float) -> dict:
    """CPU seconds (samples / ``rate``) by category, by process kind and category, per
    process and per test of the workers.

    >>> raw = ['process 1:"python -u -c import sys', 'exec(eval(sys.stdin.readline()))";'
    ...        'test_a (test_x.py:3);_batch (jax/_src/interpreters/batching.py:1) 50',
    ...        'process 2:"mjxreward train";_find_and_load (<frozen importlib._bootstrap>:1) 25']
    >>> t = tables(raw, rate=25)
    >>> t["total"], t["by_category"]["vmap batching"], t["by_kind"]["child"]["import"]
    (3.0, 2.0, 1.0)
    >>> t["by_test"]["test_x.py::test_a"]["vmap batching"]
    2.0
    """
    by_cat: collections.Counter = collections.Counter()
    by_kind: dict = collections.defaultdict(collections.Counter)
    by_proc: dict = collections.defaultdict(collections.Counter)
    by_test: dict = collections.defaultdict(collections.Counter)
    pids: dict = collections.defaultdict(set)
    for n, procs, frames in samples(lines):
        stack = ";".join(frames)
        cat = category(stack)
        pid, command = procs[-1] if procs else ("?", "")
        k = kind(command)
        seconds = n / rate
        by_cat[cat] += seconds
        by_kind[k][cat] += seconds
        label = "xdist worker" if k == "worker" else re.sub(r"/tmp/\S*?/popen-gw\d+/", "", command)[:90]
        by_proc[label][cat] += seconds
        pids[label].add(pid)
        if k == "worker":
            m = _TEST.search(stack)
            if m:
                by_test[f"{m.group(2)}::{m.group(1)}"][cat] += seconds
    return {"total": sum(by_cat.values()), "by_category": dict(by_cat),
            "by_kind": {k: dict(v) for k, v in by_kind.items()},
            "by_process": {p: dict(v) for p, v in by_proc.items()},
            "processes": {p: len(v) for p, v in pids.items()},
            "by_test": {t: dict(v) for t, v in by_test.items()}}


def report(path, rate: float = 25.0, top: int = 15) -> str:
    """The tables of :func:`tables` as text, heaviest first."""
    with open(path) as f:
        t = tables(f, rate)

    def split(counter):
        return " | ".join(f"{c} {counter[c]:.0f}" for c in ORDER if counter.get(c, 0) >= 0.5)

    total = t["total"]
    out = [f"CPU seconds of running Python threads: {total:.0f} (samples at {rate:g} Hz)",
           "by activity: " + " | ".join(f"{c} {t['by_category'].get(c, 0):.0f} s "
                                        f"({100 * t['by_category'].get(c, 0) / max(total, 1e-9):.0f}%)"
                                        for c in ORDER)]
    for k in ("worker", "kernel", "child"):
        if k in t["by_kind"]:
            out.append(f"{k}: {sum(t['by_kind'][k].values()):.0f} s: {split(t['by_kind'][k])}")
    out.append("heaviest processes (seconds, how many):")
    for p, c in sorted(t["by_process"].items(), key=lambda kv: -sum(kv[1].values()))[:top]:
        out.append(f"  {sum(c.values()):6.0f} s x{t['processes'][p]:<3d} {p}: {split(c)}")
    out.append("heaviest tests in the workers (their own process only):")
    for name, c in sorted(t["by_test"].items(), key=lambda kv: -sum(kv[1].values()))[:top]:
        out.append(f"  {sum(c.values()):6.0f} s {name}: {split(c)}")
    return "\n".join(out)


if __name__ == "__main__":
    print(report(sys.argv[1], *(float(a) for a in sys.argv[2:3])))
