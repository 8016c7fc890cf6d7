"""Success against planning time, and latency apart from throughput, for OMPL and a policy.

``python -m mjxreward.bench planner_time --run RUN --layouts 100 --limits 0.05,0.1,0.5,1,5``
plans every held-out layout with OMPL at each time limit (one query at a time, in one
process, then in one process per core), and rolls the run's policy out one query at a
time (batch 1: its latency, compile excluded) and at each of ``--batch`` parallel episodes
(its throughput: the best of them). It prints each figure and draws success against the
median wall time per query (``--figure``), the policy as two points. ``--json`` writes the
figures with their provenance.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import pathlib
import time

import numpy as np

from mjxreward.bench.planner import latency_figures, one_layout


def _numbers(kind, ok: str, test):
    """An argparse type: comma-separated numbers of ``kind``, each passing ``test``."""
    def parse(text):
        try:
            vals = [kind(x) for x in text.split(",")]
        except ValueError:
            vals = []
        if not vals or not all(test(v) for v in vals):
            raise argparse.ArgumentTypeError(f"must be comma-separated {ok}, got {text!r}")
        return vals
    return parse


def _args(argv):
    p = argparse.ArgumentParser(prog="mjxreward.bench planner_time")
    p.add_argument("--run", type=pathlib.Path, default=None, help="a trained run directory")
    p.add_argument("--seed-index", type=int, default=0)
    p.add_argument("--scene", default=None, help="A or B (default: the run's)")
    p.add_argument("--workspace", action="store_true", help="the workspace held-out set")
    p.add_argument("--layouts", type=int, default=100)
    p.add_argument("--limits", default=[0.05, 0.1, 0.5, 1.0, 5.0],
                   type=_numbers(float, "numbers > 0", lambda v: v > 0),
                   help="OMPL time limits, s (comma-separated)")
    p.add_argument("--config", default="tuned", help="OMPL configuration (ompl_adapter.CONFIGS)")
    p.add_argument("--batch", default=[32, 128, 1024],
                   type=_numbers(int, "integers in [1, 1024]", lambda v: 1 <= v <= 1024),
                   help="the policy's throughput batches (comma-separated; the best is reported)")
    p.add_argument("--processes", type=int, default=os.cpu_count() or 1,
                   help="OMPL processes for its throughput (one per core)")
    p.add_argument("--figure", type=pathlib.Path, default=None)
    p.add_argument("--json", type=pathlib.Path, default=None)
    return p.parse_args(argv)


_JOB: dict = {}


def _init_worker(scene_name: str, workspace: bool, layouts, config: str) -> None:
    # A spawned worker (no JAX state is forked): its own scene, the layouts once.
    from mjxreward.envs import load_scene
    from mjxreward.envs.workspace import WORKSPACE_XML

    _JOB.update(scene=load_scene(scene_name, WORKSPACE_XML if workspace else None),
                layouts=layouts, config=config)


def _plan_one(job) -> bool:
    from mjxreward.planners import ompl_adapter

    i, limit = job
    return ompl_adapter.plan(_JOB["scene"], one_layout(_JOB["layouts"], i), limit, seed=i,
                             config=_JOB["config"]).success


def ompl_sweep(scene, layouts, limits, config: str, processes: int = 1,
               scene_name: str = "A", workspace: bool = False) -> list[dict]:
    """OMPL at each time limit: success, per-query latency (one process), and queries per
    second with ``processes`` worker processes (spawned and warmed before timing; each
    rebuilds the scene from ``scene_name`` and ``workspace``) over the same queries.

    >>> from mjxreward.envs import load_scene
    >>> s = load_scene("A")
    >>> lay = type(s.default_layout)(*(np.asarray(f)[None] for f in s.default_layout))
    >>> [r["success"] for r in ompl_sweep(s, lay, [1.0], "tuned")]
    [1.0]
    """
    from mjxreward.planners import ompl_adapter

    n = len(np.asarray(layouts.target))
    pool = None
    if processes > 1:
        pool = multiprocessing.get_context("spawn").Pool(
            processes, _init_worker, (scene_name, workspace, layouts, config))
        pool.map(_plan_one, [(0, 0.01)] * processes)  # start-up and imports, untimed
    rows = []
    try:
        for limit in limits:
            res = [ompl_adapter.plan(scene, one_layout(layouts, i), limit, seed=i, config=config)
                   for i in range(n)]
            row = {"time_limit": limit, "success": float(np.mean([r.success for r in res])),
                   "latency": latency_figures([r.seconds for r in res]),
                   "throughput_one_process": n / sum(r.seconds for r in res)}
            if pool is not None:
                t0 = time.perf_counter()
                pool.map(_plan_one, [(i, limit) for i in range(n)])
                row[f"throughput_{processes}_processes"] = n / (time.perf_counter() - t0)
            rows.append(row)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    return rows


def policy_timing(run, layouts, seed_index: int, batches) -> dict:
    """The policy's batch-1 latency, its throughput at each of ``batches`` (one batch of
    all the layouts, or fewer parallel episodes that the layouts stream through), the
    best of them, and its success."""
    from mjxreward.evaluation import evaluate_layouts

    n = len(np.asarray(layouts.target))
    one = evaluate_layouts(run, layouts, seed_index=seed_index, batch=1)
    sizes = sorted({min(int(b), n) for b in batches})
    rates = {b: n / evaluate_layouts(run, layouts, seed_index=seed_index, batch=b)["seconds"] for b in sizes}
    best = max(rates, key=rates.get)
    return {"success": float(np.mean(one["success"])), "latency": latency_figures(one["batch_seconds"]),
            "batch": best, "throughput": rates[best],
            "throughput_by_batch": {str(b): r for b, r in rates.items()}}


def figure(sweep: list[dict], policy: dict | None, path, title: str) -> str:
    """Success against median wall time per query: OMPL's sweep as a line, the policy as a
    point at its batch-1 latency and one at its batched time per query."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot([r["latency"]["median"] for r in sweep], [r["success"] for r in sweep], "o-",
            label="OMPL, one query (time limits " + ", ".join(f"{r['time_limit']:g}" for r in sweep) + " s)")
    if policy is not None:
        ax.plot(policy["latency"]["median"], policy["success"], "s", label="policy, batch 1")
        ax.plot(1.0 / policy["throughput"], policy["success"], "^",
                label=f"policy, batch {policy['batch']} (per query)")
    ax.set_xscale("log")
    ax.set_xlabel("median wall time per query (s)")
    ax.set_ylabel("success")
    ax.set_ylim(0, 1.02)
    ax.set_title(title)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def main(argv=None) -> None:
    from mjxreward.bench.planner import queries

    a = _args(argv or [])
    limits = a.limits
    scene, ws, s, lay = queries(a.run, a.scene, a.workspace, a.layouts)
    which = "workspace" if ws else f"scene {scene}"
    sweep = ompl_sweep(s, lay, limits, a.config, a.processes, scene, ws)
    for r in sweep:
        extra = ", ".join(f"{k.split('_', 1)[1].replace('_', ' ')} {v:.1f} q/s" for k, v in r.items()
                          if k.startswith("throughput"))
        print(f"OMPL {a.config} at {r['time_limit']:g} s: success {r['success']:.3f}, latency median "
              f"{r['latency']['median']:.4f} s, p95 {r['latency']['p95']:.4f} s; throughput {extra}")
    pol = None
    if a.run is not None:
        pol = policy_timing(a.run, lay, a.seed_index, a.batch)
        print(f"policy: success {pol['success']:.3f}, batch-1 latency median {pol['latency']['median']:.4f} s, "
              f"p95 {pol['latency']['p95']:.4f} s (compile excluded); throughput at batch "
              f"{pol['batch']}: {pol['throughput']:.0f} queries/s")
    if a.figure is not None:
        print("figure:", figure(sweep, pol, a.figure, f"{which}: {len(np.asarray(lay.target))} held-out layouts"))
    if a.json is not None:
        from mjxreward.runner.rundir import stamp

        a.json.write_text(json.dumps({"set": which, "layouts": len(np.asarray(lay.target)),
                                      "config": a.config, "ompl": sweep, "policy": pol,
                                      "provenance": stamp()}, indent=2) + "\n")


if __name__ == "__main__":
    main()
