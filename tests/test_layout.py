"""The package layout: no import cycle, dependencies one way, small modules, the 0.1 import
paths gone (0.3) and a checkpoint written before the move still restoring."""

from __future__ import annotations

import ast
import importlib
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

import mjxreward

PKG = Path(mjxreward.__file__).resolve().parent
MAX_LINES = 500


def _modules() -> dict[str, Path]:
    out = {}
    for f in PKG.rglob("*.py"):
        parts = list(f.relative_to(PKG.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the package modules it imports, anywhere in its body (lazy imports too)."""
    mods = _modules()
    graph = {m: set() for m in mods}
    for mod, path in mods.items():
        package = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1]
                                    + ([base] if base else []))
                # `from pkg import sub` imports the submodule pkg.sub when there is one.
                names = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base
                         for a in node.names]
            for n in names:
                while n and n not in mods:
                    n = n.rpartition(".")[0]
                if n and n != mod:
                    graph[mod].add(n)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_cycle_finder_finds_a_planted_cycle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert _cycles(g) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_inside_the_package():
    graph = import_graph()
    assert "mjxreward.runner.loop" in graph and "mjxreward.runner.program" in graph["mjxreward.runner.loop"]
    assert _cycles(graph) == []


def _imports_of(prefix: str) -> set[str]:
    graph = import_graph()
    return {t for m, ts in graph.items() if m == prefix or m.startswith(prefix + ".") for t in ts}


#: Modules that import nothing of the package, so any layer may read them.
LEAVES = ("mjxreward._version", "mjxreward._xla")


def test_leaves_import_nothing_of_the_package():
    graph = import_graph()
    assert all(graph.get(m, set()) == set() for m in LEAVES), {m: graph.get(m) for m in LEAVES}


@pytest.mark.parametrize("layer, allowed", [
    ("mjxreward.rewards", ("mjxreward.rewards",)),
    ("mjxreward.envs", ("mjxreward.rewards", "mjxreward.envs")),
    ("mjxreward.runner", ("mjxreward.rewards", "mjxreward.envs", "mjxreward.runner",
                          "mjxreward.viz.plots")),
    ("mjxreward.agents", ("mjxreward.rewards", "mjxreward.envs", "mjxreward.runner",
                          "mjxreward.agents")),
    ("mjxreward.experiments", ("mjxreward.rewards", "mjxreward.envs", "mjxreward.runner",
                               "mjxreward.experiments", "mjxreward.viz.plots")),
    ("mjxreward.viz.plots", ("mjxreward.rewards",)),
    ("mjxreward.planners", ("mjxreward.rewards", "mjxreward.envs", "mjxreward.planners")),
])
def test_dependencies_point_down_the_pipeline(layer, allowed):
    """rewards -> envs -> runner <- agents -> experiments: the runner never names an agent
    (agents register themselves), and nothing below experiments imports it."""
    bad = sorted(t for t in _imports_of(layer)
                 if t not in LEAVES and not any(t == a or t.startswith(a + ".") for a in allowed))
    assert bad == [], f"{layer} imports {bad}"


def test_no_module_over_500_lines():
    long = {m: n for m, p in _modules().items() if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert long == {}


def test_public_api_is_unchanged():
    for name in ("make", "train", "TrainConfig", "TrainResult", "load_policy", "evaluate",
                 "render", "RewardParams", "azimuth_reward", "subtask_reward", "get_reward",
                 "REWARDS", "discipline_update"):
        assert hasattr(mjxreward, name), name
    assert set(mjxreward.__all__) <= set(dir(mjxreward))


def test_every_public_function_and_class_has_a_doctest_example():
    """The house rule: each public name's docstring shows a ``>>>`` example (the suite runs
    them with --doctest-modules, so each one is also checked)."""
    import inspect

    missing = [n for n in mjxreward.__all__
               if inspect.isfunction(o := getattr(mjxreward, n)) or inspect.isclass(o)
               if ">>>" not in (inspect.getdoc(o) or "")]
    assert missing == []


#: The 0.1 modules at the package root, removed in 0.3 (their names live in the subpackages).
OLD_MODULES = ("training", "offpolicy", "env", "scene", "train_toy", "checkpoint", "stats",
               "analysis", "plots", "rendering")


def test_the_package_root_holds_only_the_face_and_the_old_paths_are_gone():
    top = {f.stem for f in PKG.glob("*.py")}
    assert top == {"__init__", "_version", "_xla", "cli"}
    for old in OLD_MODULES:
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module(f"mjxreward.{old}")


_RESUME_OLD = """
import json, shutil, sys
from pathlib import Path
from mjxreward.envs import make_toy, register_scene
from mjxreward.runner import TrainConfig, train
from mjxreward.runner.rundir import CLOCK_COLUMNS

def meta(run_dir, step):
    for f in (run_dir / "checkpoints" / str(step) / "meta").rglob("*"):
        if f.is_file() and f.name != "commit_success.txt":
            return json.loads(f.read_text())

register_scene("toy", make_toy)
tmp, data = Path(sys.argv[1]), Path(sys.argv[2])
old = tmp / "old"
shutil.copytree(data, old)
raw = json.loads((old / "config.json").read_text())
cfg = TrainConfig.from_dict(raw["config"]).replace(timesteps=raw["config"]["timesteps"] * 2)
resumed = train(cfg, run_dir=old, resume=True, verbose=False)
fresh = train(cfg, run_dir=tmp / "fresh", verbose=False)
strip = lambda rows: [{k: v for k, v in r.items() if k not in CLOCK_COLUMNS} for r in rows]
print(json.dumps({"version": raw["versions"]["mjxreward"], "iterations_before": raw["iterations"],
                  "iterations": [resumed.iterations, fresh.iterations],
                  "meta": [meta(old, 4), meta(tmp / "fresh", 4)],
                  "same_history": strip(resumed.history) == strip(fresh.history),
                  "cpu_rows": [sum("cpu_time" in r for r in h) for h in (resumed.history, fresh.history)],
                  "rows": len(fresh.history)}))
"""


def test_a_checkpoint_written_before_the_move_resumes_bit_identically(tmp_path):
    """tests/data/pre_layout_run was trained 2 iterations by the flat-module layout (see
    make_pre_layout_run.py). Resumed to 4 with this code, its state equals a fresh
    4-iteration run's, and it records no ``cpu_time``. In a child at XLA's default optimisation level, the level the fixture
    was written at (the suite's -O0 rounds differently in the last bits)."""
    env = dict(os.environ, MJXREWARD_TEST_XLA_OPT="1")
    env["XLA_FLAGS"] = " ".join(f for f in env.get("XLA_FLAGS", "").split()
                                if "xla_backend_optimization_level" not in f)
    p = subprocess.run([sys.executable, "-c", _RESUME_OLD, str(tmp_path),
                        str(Path(__file__).parent / "data" / "pre_layout_run")],
                       capture_output=True, text=True, timeout=600, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    got = json.loads(p.stdout.strip().splitlines()[-1])
    assert got["version"] == "0.1.0" and got["iterations_before"] == 2
    assert got["iterations"] == [4, 4] and got["same_history"]
    # Its checkpoint predates the CPU clock: the resumed run records none rather than one
    # that leaves out the CPU spent before it; a fresh run records it in every row.
    assert got["cpu_rows"] == [0, got["rows"]]
    old, fresh = got["meta"]
    assert old["state_sha256"] == fresh["state_sha256"]
    assert old["state_structure"] == fresh["state_structure"]


def test_version_is_pyproject_version():
    import tomllib

    project = tomllib.loads((PKG.parent / "pyproject.toml").read_text())["project"]
    assert mjxreward.__version__ == project["version"]
    from mjxreward.runner.rundir import versions

    assert versions()["mjxreward"] == project["version"]  # the code's, not install metadata
