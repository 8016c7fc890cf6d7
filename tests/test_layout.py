"""The package layout: no import cycle, dependencies one way, small modules, the 0.1 import
paths gone (0.3) and a checkpoint written before the move still restoring."""

from __future__ import annotations

import ast
import importlib
import json
import math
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
LEAVES = ("mjxreward._version", "mjxreward._xla", "mjxreward._exported")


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
    ("mjxreward.stats", ("mjxreward.stats",)),
    ("mjxreward.evaluation", ("mjxreward.rewards", "mjxreward.envs", "mjxreward.runner",
                              "mjxreward.evaluation")),
    ("mjxreward.experiments", ("mjxreward.rewards", "mjxreward.envs", "mjxreward.runner",
                               "mjxreward.evaluation", "mjxreward.experiments",
                               "mjxreward.stats", "mjxreward.viz.plots")),
    ("mjxreward.evidence", ("mjxreward.rewards", "mjxreward.envs", "mjxreward.runner",
                            "mjxreward.evaluation", "mjxreward.experiments", "mjxreward.stats",
                            "mjxreward.viz.plots", "mjxreward.evidence")),
    ("mjxreward.viz.plots", ("mjxreward.rewards",)),
    ("mjxreward.planners", ("mjxreward.rewards", "mjxreward.envs", "mjxreward.planners")),
])
def test_dependencies_point_down_the_pipeline(layer, allowed):
    """rewards -> envs -> runner <- agents -> experiments: the runner never names an agent
    (agents register themselves), and nothing below experiments imports it."""
    bad = sorted(t for t in _imports_of(layer)
                 if t not in LEAVES and not any(t == a or t.startswith(a + ".") for a in allowed))
    assert bad == [], f"{layer} imports {bad}"


#: What only an arm env has: its layout reset, joint angles, mocap bodies, the workspace
#: level's radii in ``userdata``, its sites and layout mode (``scene`` is also a config
#: field, a name, so it is not listed). The runner trains any Brax env, so none of its
#: modules reads one of these (the arm's evaluation is ``mjxreward.evaluation``).
ARM_ATTRIBUTES = {"reset_to", "qpos", "mocap_pos", "userdata", "site_xpos", "ee_site",
                  "layout_mode", "_obstacle_radii"}


def test_the_runner_reads_no_attribute_of_the_arm():
    import ast

    found = {}
    for path in sorted((PKG / "runner").glob("*.py")):
        names = {n.attr for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, ast.Attribute)}
        if names & ARM_ATTRIBUTES:
            found[path.name] = sorted(names & ARM_ATTRIBUTES)
    assert found == {}
    # The check sees an attribute read where there is one.
    planted = ast.parse("def f(env, s):\n    return s.pipeline_state.qpos[:6], env.reset_to")
    assert {n.attr for n in ast.walk(planted) if isinstance(n, ast.Attribute)} & ARM_ATTRIBUTES == {"qpos", "reset_to"}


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
# (0.1's mjxreward.stats module is gone; the name is the pure statistics package now.)
OLD_MODULES = ("training", "offpolicy", "env", "scene", "train_toy", "checkpoint",
               "analysis", "plots", "rendering", "experiments.cluster")


def test_the_package_root_holds_only_the_face_and_the_old_paths_are_gone():
    top = {f.stem for f in PKG.glob("*.py")}
    assert top == {"__init__", "_version", "_xla", "_exported"} and (PKG / "cli" / "__init__.py").is_file()
    for old in OLD_MODULES:
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module(f"mjxreward.{old}")


_RESUME_OLD = """
import json, shutil, sys
from pathlib import Path
import jax
import numpy as np
from mjxreward.envs import make_toy, register_scene
from mjxreward.runner import TrainConfig, make_program, train
from mjxreward.runner.checkpoint import Checkpointer, tree_digest
from mjxreward.runner.rundir import CLOCK_COLUMNS

register_scene("toy", make_toy)
tmp, data = Path(sys.argv[1]), Path(sys.argv[2])
for name in ("old", "fixture"):  # "fixture" keeps checkpoint 2, which resuming "old" deletes
    shutil.copytree(data, tmp / name)
raw = json.loads((data / "config.json").read_text())
short = TrainConfig.from_dict(raw["config"])
cfg = short.replace(timesteps=short.timesteps * 2)
program = make_program(cfg)
fingerprint = cfg.checkpoint_fingerprint(program.obs_size, program.action_size,
                                         program.episode_length)

def restore(run_dir, step):  # the full training state, checked against its stored digest
    c = Checkpointer(run_dir / "checkpoints", fingerprint, keep=1)
    state, meta = c.restore(program.abstract_state, step)
    c.close()
    return state, meta

states, metas = {}, {}
states["fixture2"], metas["fixture"] = restore(tmp / "fixture", 2)
train(short, run_dir=tmp / "here", verbose=False)
states["here2"], _ = restore(tmp / "here", 2)
runs = {"here": train(cfg, run_dir=tmp / "here", resume=True, verbose=False),
        "old": train(cfg, run_dir=tmp / "old", resume=True, verbose=False),
        "fresh": train(cfg, run_dir=tmp / "fresh", verbose=False)}
for name in runs:
    states[name + "4"], metas[name] = restore(tmp / name, 4)
np.savez(tmp / "states.npz", **{f"{name}_{i:03d}": np.asarray(leaf)
                                 for name, state in states.items()
                                 for i, leaf in enumerate(jax.tree.leaves(state))})
strip = lambda rows: [{k: v for k, v in r.items() if k not in CLOCK_COLUMNS} for r in rows]
print(json.dumps({
    "version": raw["versions"]["mjxreward"], "iterations_before": raw["iterations"],
    "iterations": {n: r.iterations for n, r in runs.items()},
    "fixture_digest": [metas["fixture"]["state_sha256"], tree_digest(states["fixture2"])],
    "sha256": {n: m["state_sha256"] for n, m in metas.items()},
    "structure": {n: m["state_structure"] for n, m in metas.items()},
    "history": {n: strip(r.history) for n, r in runs.items()},
    "cpu_rows": {n: sum("cpu_time" in row for row in r.history) for n, r in runs.items()},
    "paths": [jax.tree_util.keystr(p) for p, _ in
              jax.tree_util.tree_flatten_with_path(program.abstract_state)[0]]}))
"""

#: How far the fixture's floats may lie from this machine's, as a share of each state leaf's
#: largest magnitude (and relative, per number, in the evaluation rows). The fixture was
#: computed on another CPU, and XLA's CPU code rounds differently in the last bits from one
#: processor model (vector width, dot kernels) and one optimisation level to another: the
#: bit-for-bit version of this test failed on an AMD EPYC, and fails on an Intel Xeon under
#: --xla_cpu_max_isa=SSE4_2. Measured there (2026-12-18, jax 0.9.2) against the fixture: XLA
#: at -O0, at SSE4_2, at --xla_cpu_prefer_vector_width=128 and at -O0 with AVX2 left the
#: states at most 1.7e-6 of a leaf apart (about 14 float32 ulps) and the rows 2e-7; 1e-4
#: leaves 60 times that. Training moves further: the two iterations from 2 to 4 move the
#: network kernels by 1.1e-3 to 1.7e-3 of their scale and the optimiser moments by ~1, and a
#: fixture trained with a 1% larger learning rate (a 10% larger entropy cost) lies 1e-2
#: (4e-4) from a fresh run at iteration 2, so a resume that lost or changed any part of the
#: state (moments, normaliser, keys, config) would still fail.
FIXTURE_RTOL = 1e-4


def _leaf_gaps(got, want, paths):
    """``{path: gap}`` of the leaves that differ: max |got - want| over the leaf's largest
    |want| for float leaves; inf for integer leaves (counters, PRNG keys: integer arithmetic,
    no rounding to differ in) that differ at all."""
    import numpy as np

    gaps = {}
    for path, g, w in zip(paths, got, want):
        if np.issubdtype(w.dtype, np.floating):
            scale = float(np.max(np.abs(w))) if w.size else 0.0
            gap = float(np.max(np.abs(g.astype(np.float64) - w))) if w.size else 0.0
            gap = gap / scale if scale else gap
        else:
            gap = 0.0 if np.array_equal(g, w) else float("inf")
        if gap:
            gaps[path] = gap
    return gaps


def test_a_checkpoint_written_before_the_move_restores_and_continues_training(tmp_path):
    """tests/data/pre_layout_run was trained 2 iterations by the flat-module layout (see
    make_pre_layout_run.py), on another machine. This code reads its checkpoint back bit
    for bit (its stored digest), resumes it to 4 iterations without ``cpu_time``, and its
    state and evaluation rows match a fresh 4-iteration run here within
    :data:`FIXTURE_RTOL` (not bit for bit: its floats are another CPU's). That resuming
    itself is exact is checked on this machine alone: a run trained 2 iterations here,
    checkpointed and resumed to 4, equals the fresh run bit for bit."""
    import numpy as np

    p = subprocess.run([sys.executable, "-c", _RESUME_OLD, str(tmp_path),
                        str(Path(__file__).parent / "data" / "pre_layout_run")],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    got = json.loads(p.stdout.strip().splitlines()[-1])
    assert got["version"] == "0.1.0" and got["iterations_before"] == 2
    assert got["iterations"] == {"here": 4, "old": 4, "fresh": 4}
    # Reading arrays back does no arithmetic: the 0.1 code's digest holds on any CPU.
    stored, read = got["fixture_digest"]
    assert stored is not None and read == stored
    # Structure ids hash key paths, shapes and dtypes: no floats in them.
    assert len(set(got["structure"].values())) == 1, got["structure"]
    # Both sides computed here: resuming is bit-identical to not stopping.
    history = got["history"]
    assert history["here"] == history["fresh"]
    assert got["sha256"]["here"] == got["sha256"]["fresh"]
    # Its checkpoint predates the CPU clock: the resumed run records none rather than one
    # that leaves out the CPU spent before it; a fresh run records it in every row.
    rows = len(history["fresh"])
    assert got["cpu_rows"] == {"here": rows, "old": 0, "fresh": rows}
    # The fixture against this machine, within the tolerance: its rows (the 2 iterations
    # it was trained, and the 2 trained here from its checkpoint) and its states at 2 and 4.
    assert len(history["old"]) == rows and all(a.keys() == b.keys() for a, b in
                                               zip(history["old"], history["fresh"]))
    far = [(i, k, a[k], b[k]) for i, (a, b) in enumerate(zip(history["old"], history["fresh"]))
           for k in a if not math.isclose(a[k], b[k], rel_tol=FIXTURE_RTOL)]
    assert far == []
    with np.load(tmp_path / "states.npz") as z:
        leaves = lambda name: [z[f"{name}_{i:03d}"] for i in range(len(got["paths"]))]  # noqa: E731
        fixture2, here2, old4, fresh4 = map(leaves, ("fixture2", "here2", "old4", "fresh4"))
    for name, (a, b) in {"at 2": (fixture2, here2), "at 4": (old4, fresh4)}.items():
        gaps = _leaf_gaps(a, b, got["paths"])
        assert all(g <= FIXTURE_RTOL for g in gaps.values()), (name, gaps)
    # And the tolerance is finer than training: 2 iterations move every network kernel
    # by more than 5 times it (so the comparisons above could fail).
    moved = _leaf_gaps(here2, fresh4, got["paths"])
    kernels = [k for k in got["paths"] if k.startswith(".params") and "kernel" in k]
    assert kernels and min(moved.get(k, 0.0) for k in kernels) > 5 * FIXTURE_RTOL, moved


def test_version_is_pyproject_version():
    import tomllib

    project = tomllib.loads((PKG.parent / "pyproject.toml").read_text())["project"]
    assert mjxreward.__version__ == project["version"]
    from mjxreward.runner.rundir import versions

    assert versions()["mjxreward"] == project["version"]  # the code's, not install metadata
