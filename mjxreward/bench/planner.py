"""The learned policy against OMPL's RRT-Connect on the same held-out layouts.

``mjxreward bench planner --run RUN [--layouts 100] [--time-limit 5]`` (or
``python -m mjxreward.bench planner ...``) plans every layout with OMPL (one query at a
time) and rolls the run's policy out on all of them in one batch, then prints, side by
side: success within the time limit, the end effector's path length (median over the
layouts both solved, and their ratio), and the median wall time per query (the policy's:
its batch-1 rollouts; its batched rollout over the number of layouts is printed apart, as
its throughput). Without ``--run`` only OMPL runs. ``--baselines`` adds the two straight
lines, ``--mplib`` the compiled anchor, ``--also CONFIG`` any other OMPL configuration (the
optimisers ``region-anytime``, ``region-bitstar``), all on the same queries and goal region. A run trained
with ``randomize=workspace`` (or ``--workspace``) is judged on the workspace held-out set,
overall and per obstacle count.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib

import numpy as np


#: The planner-tuning layouts' seed (docs/protocol.md, "OMPL's range"): the workspace and
#: scene streams drawn as the held-out sets are, for choosing a planner's settings only.
PLANNER_TUNING_SEED = 20_261_223
#: The layout streams ``--layouts-from`` names, by seed.
LAYOUT_STREAMS = {"heldout": 20_191_114, "fresh": 20_261_218, "planner-tuning": PLANNER_TUNING_SEED}


def _args(argv):
    p = argparse.ArgumentParser(prog="mjxreward.bench planner")
    p.add_argument("--run", type=pathlib.Path, default=None, help="a trained run directory")
    p.add_argument("--seed-index", type=int, default=0, help="which of the run's seeds")
    p.add_argument("--scene", default=None, help="A or B (default: the run's)")
    p.add_argument("--layouts", type=int, default=100, help="held-out layouts to plan")
    p.add_argument("--workspace", action="store_true",
                   help="the workspace held-out set (implied by a workspace-level --run)")
    p.add_argument("--time-limit", type=float, default=5.0, help="OMPL seconds per query")
    p.add_argument("--layouts-from", choices=sorted(LAYOUT_STREAMS), default="heldout",
                   help="which seeded stream the layouts come from: the held-out set (reported), "
                        "the fresh set, or the planner-tuning stream (docs/protocol.md)")
    p.add_argument("--range", type=_positive, default=None,
                   help="override the OMPL configuration's RRT-Connect range, rad")
    p.add_argument("--json", type=pathlib.Path, default=None, help="also write the figures here")
    p.add_argument("--config", default="baseline", choices=sorted(_configs()),
                   help="OMPL configuration (mjxreward.planners.ompl_adapter.CONFIGS)")
    p.add_argument("--hybrid", action="store_true",
                   help="with --run: also the hybrid (policy proposes, exact check, OMPL falls back)")
    p.add_argument("--check-cost", action="store_true",
                   help="only time one collision check per checker on the held-out layouts")
    p.add_argument("--ompl-seed", type=_seed, default=0,
                   help="OMPL's seed for this process (an integer >= 0; ompl_adapter.seed_ompl)")
    p.add_argument("--baselines", action="store_true",
                   help="also the trivial planners: a straight joint-space line to the nearest goal "
                        "and the hand's straight Cartesian line (mjxreward.planners.baselines)")
    p.add_argument("--mplib", action="store_true",
                   help="also run mplib's compiled RRT-Connect (C++, FCL checks) on the same queries "
                        "and goal region (mjxreward.planners.mplib_adapter; needs `make venv-mplib`)")
    p.add_argument("--canonical-goals", action="store_true",
                   help="every planner's goal region in canonical form (the free last joint at the "
                        "start's angle, each joint the whole number of turns nearest the start; "
                        "docs/protocol.md, 'Canonical goals'); needs a region configuration")
    p.add_argument("--also", action="append", default=[], choices=sorted(_configs()), metavar="CONFIG",
                   help="also run this OMPL configuration on the same queries (repeatable; e.g. "
                        "region-bitstar, the optimiser), each seeded with --ompl-seed, after the others")
    p.add_argument("--records", type=pathlib.Path, default=None,
                   help="also write one record per (planner, layout) here, in OMPL's benchmark "
                        "log format (mjxreward.bench.records), and print the tables derived from them")
    a = p.parse_args(argv)
    for flag, name in [("--config", a.config)] + [("--also", n) for n in a.also]:
        if a.canonical_goals and _configs()[name].goal != "region":
            p.error(f"--canonical-goals needs goal-region configurations, got {flag} {name} "
                    f"(choose from {sorted(k for k, c in _configs().items() if c.goal == 'region')})")
    return a


def _goals(cfg, canonical: bool):
    """``cfg`` with canonical goals (its name marked ``-canonical``) when ``canonical``."""
    return dataclasses.replace(cfg, name=f"{cfg.name}-canonical", canonical_goals=True) if canonical else cfg


def _configs():
    from mjxreward.planners.ompl_adapter import CONFIGS

    return CONFIGS


def _checked(text: str, cast, ok, what: str):
    """``cast(text)`` if ``ok`` of it, else argparse's one-line error naming ``what``."""
    try:
        value = cast(text)
    except ValueError:
        value = None
    if value is None or not ok(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}")
    return value


def _positive(text: str) -> float:
    return _checked(text, float, lambda v: v > 0, "a number > 0")


def _seed(text: str) -> int:
    return _checked(text, int, lambda v: v >= 0, "an integer >= 0")


def check_cost(scene, layouts, checks: int = 2000, seed: int = 0) -> dict:
    """Median microseconds per collision check (random configurations) per checker, over
    the given layouts; a checker that cannot serve the scene is left out.

    >>> from mjxreward.envs import load_scene
    >>> s = load_scene("A")
    >>> lay = type(s.default_layout)(*(np.asarray(f)[None] for f in s.default_layout))
    >>> sorted(check_cost(s, lay, checks=10))
    ['mujoco', 'numpy']
    """
    import time

    from mjxreward.planners.kinematics import ArmKinematics

    rng = np.random.default_rng(seed)
    out: dict[str, list] = {}
    for i in range(len(np.asarray(layouts.target))):
        lay = one_layout(layouts, i)
        for checker in ("mujoco", "numpy"):
            try:
                kin = ArmKinematics(scene, lay, margin=0.01, checker=checker)
            except ValueError:
                continue
            qs = rng.uniform(kin.lower, kin.upper, (checks, 6))
            t0 = time.perf_counter()
            for q in qs:
                kin.in_collision(q)
            out.setdefault(checker, []).append((time.perf_counter() - t0) / checks * 1e6)
    return {k: float(np.median(v)) for k, v in out.items()}


def latency_figures(seconds) -> dict:
    """Median, 95th percentile and mean of per-query wall times (s).

    >>> latency_figures([0.1, 0.2, 0.3, 0.4])
    {'median': 0.25, 'p95': 0.385, 'mean': 0.25}
    """
    s = np.asarray(seconds, float)
    return {"median": float(np.median(s)), "p95": float(np.percentile(s, 95)), "mean": float(s.mean())}


def compare(ompl_rows: list, policy: dict | None) -> dict:
    """The side-by-side figures from per-layout OMPL results and the policy's arrays.

    Wall time per query is a median of per-query times for both: OMPL's ``seconds``, the
    policy's batch-1 rollouts (``latency``, one per layout; without it the policy has no
    per-query time and no latency ratio). The policy's batched time divided by the number
    of layouts is its throughput, reported apart (``batch_seconds_per_query``).

    >>> from mjxreward.planners.ompl_adapter import PlanResult
    >>> rows = [PlanResult(True, 0.5, 2.0), PlanResult(False, float("nan"), 5.0)]
    >>> pol = {"success": np.array([1.0, 1.0]), "path_length": np.array([0.6, 0.7]), "seconds": 0.02,
    ...        "latency": np.array([0.1, 0.3])}
    >>> c = compare(rows, pol)
    >>> c["ompl"]["success"], c["policy"]["success"], c["path_ratio_median"], c["policy"]["seconds_per_query"]
    (0.5, 1.0, 1.2, 0.2)
    >>> c["policy"]["batch_seconds_per_query"], c["latency_ratio"]  # OMPL's median 3.5 s / 0.2 s
    (0.01, 17.5)
    """
    ok_o = np.array([r.success for r in ompl_rows])
    len_o = np.array([r.path_length for r in ompl_rows])
    out = {"layouts": len(ompl_rows),
           "ompl": {"success": float(ok_o.mean()),
                    "path_length_median": float(np.median(len_o[ok_o])) if ok_o.any() else None,
                    "seconds_per_query": float(np.median([r.seconds for r in ompl_rows]))}}
    if policy is not None:
        ok_p = policy["success"] > 0
        both = ok_o & ok_p
        latency = policy.get("latency")
        out["policy"] = {"success": float(ok_p.mean()),
                         "path_length_median": float(np.median(policy["path_length"][ok_p])) if ok_p.any() else None,
                         "seconds_per_query": None if latency is None else float(np.median(latency)),
                         "batch_seconds_per_query": policy["seconds"] / len(ompl_rows)}
        out["path_ratio_median"] = (float(np.median(policy["path_length"][both] / len_o[both]))
                                    if both.any() else None)
        out["success_ratio"] = out["policy"]["success"] / out["ompl"]["success"] if ok_o.any() else None
        out["latency_ratio"] = (None if latency is None else
                                out["ompl"]["seconds_per_query"] / max(out["policy"]["seconds_per_query"], 1e-12))
    return out


def one_layout(lay, i):
    """Layout ``i`` of a batch of layouts (each field's row ``i``).

    >>> from mjxreward.envs.scene import Layout
    >>> one_layout(Layout(np.zeros((2, 3)), np.ones((2, 1, 3))), 1).obstacles.shape
    (1, 3)
    """
    return type(lay)(*(np.asarray(f)[i] for f in lay))


def queries(run, scene: str | None, workspace: bool, layouts: int, stream: str = "heldout"):
    """The held-out queries a planner bench runs on: ``(scene name, workspace?, loaded
    scene, layouts)`` from ``--run`` (its scene and env settings), ``--scene``,
    ``--workspace`` and ``--layouts-from`` (``stream``). Exits with a message when OMPL is
    not installed."""
    from mjxreward.envs import load_scene
    from mjxreward.envs.heldout import heldout_layouts, heldout_workspace_layouts, is_workspace
    from mjxreward.envs.workspace import WORKSPACE_XML
    from mjxreward.planners import ompl_adapter

    if not ompl_adapter.available():
        raise SystemExit('OMPL is not installed: pip install -e ".[planners]"')
    overrides = {"randomize": "workspace"} if workspace else {}
    if run is not None:
        from mjxreward.runner.rundir import read_run_config

        cfg, _ = read_run_config(run)
        scene, overrides = scene or cfg.scene, {**cfg.env_overrides, **overrides}
    scene = scene or "A"
    ws = is_workspace(overrides)
    seed = LAYOUT_STREAMS[stream]
    lay = (heldout_workspace_layouts(layouts, seed) if ws else heldout_layouts(scene, layouts, seed))
    return scene, ws, load_scene(scene, WORKSPACE_XML if ws else None), lay


def main(argv=None) -> None:
    from mjxreward.planners import ompl_adapter

    a = _args(argv or [])
    scene, workspace, s, lay = queries(a.run, a.scene, a.workspace, a.layouts, a.layouts_from)
    n = len(lay.target)
    if a.check_cost:
        cost = check_cost(s, lay)
        print(f"{'workspace' if workspace else 'scene ' + scene}: one collision check, median over "
              f"{n} layouts x 2,000 random configurations: "
              + ", ".join(f"{k} {v:.1f} us" for k, v in cost.items()))
        return
    import time

    started = time.perf_counter()
    cfg = ompl_adapter.CONFIGS[a.config]
    if a.range is not None:
        cfg = dataclasses.replace(cfg, name=f"{cfg.name}-range-{a.range:g}", range=a.range)
    cfg = _goals(cfg, a.canonical_goals)
    ompl_adapter.seed_ompl(a.ompl_seed)  # before the first query: its paths repeat with the seed
    rows = [ompl_adapter.plan(s, one_layout(lay, i), a.time_limit, seed=i, config=cfg) for i in range(n)]
    trivial = {}
    if a.baselines:
        from mjxreward.planners import baselines

        trivial = {"joint-line": [baselines.joint_line(s, one_layout(lay, i), seed=i,
                                                       canonical_goals=a.canonical_goals) for i in range(n)],
                   "cartesian-line": [baselines.cartesian_line(s, one_layout(lay, i)) for i in range(n)]}
    if a.mplib:
        from mjxreward.planners import mplib_adapter

        trivial["mplib-rrtconnect"] = mplib_adapter.plan_all(
            s, [one_layout(lay, i) for i in range(n)], a.time_limit, seed=a.ompl_seed,
            canonical_goals=a.canonical_goals)
    c_trivial = {k: compare(v, None)["ompl"] for k, v in trivial.items()}
    policy = single = hy = None
    if a.run is not None:
        from mjxreward.evaluation import evaluate_layouts

        policy = evaluate_layouts(a.run, lay, seed_index=a.seed_index,
                                  joint_paths=a.hybrid or a.records is not None)
    if policy is not None:
        # One query alone: each is charged its own batch-1 rollout, compile excluded.
        single = evaluate_layouts(a.run, lay, seed_index=a.seed_index, batch=1)["batch_seconds"]
        policy["latency"] = np.asarray(single)
    c = compare(rows, policy)
    if a.hybrid and policy is not None:
        from mjxreward.planners import hybrid as hybrid_lib

        hy = hybrid_lib.hybrid(s, [one_layout(lay, i) for i in range(n)], policy, a.time_limit,
                               config=cfg)
        c["policy_latency"] = latency_figures(single)
        c["hybrid"] = hybrid_lib.summarize(hy, policy_seconds=single)
        c["hybrid"]["reasons"] = _count(r.reason for r in hy if r.source != "policy")
    if workspace:
        counts = np.asarray(lay.active).sum(-1)
        c["by_obstacles"] = {int(k): compare([r for r, m in zip(rows, counts == k) if m],
                                             None if policy is None else _subset(policy, counts == k))
                             for k in np.unique(counts)}
    which = "workspace" if workspace else f"scene {scene}"
    held = "held-out layouts" if a.layouts_from == "heldout" else f"layouts of the {a.layouts_from} stream"
    print(f"{which}: {n} {held}, OMPL ({cfg.name}) time limit {a.time_limit} s")
    _table(c, "all layouts")
    for k, ck in c.get("by_obstacles", {}).items():
        _table(ck, f"{k} obstacle(s)")
    reasons = _count(r.reason for r in rows if not r.success)
    if reasons:
        print("OMPL failures:", reasons)
    for k, v in trivial.items():
        f = c_trivial[k]
        kind = "compiled anchor" if k.startswith("mplib") else "trivial baseline"
        print(f"{kind} {k}: success {f['success']:.3f}, median s / query "
              f"{f['seconds_per_query']:.4f}, failures {_count(r.reason for r in v if not r.success)}")
        c.setdefault("anchors" if k.startswith("mplib") else "trivial", {})[k] = f
    if "hybrid" in c:
        h = c["hybrid"]
        path = "–" if h["path_length_median"] is None else f"{h['path_length_median']:.3f} m"
        pl = c["policy_latency"]
        print(f"policy alone, one query at a time: latency median {pl['median']:.4f} s, p95 "
              f"{pl['p95']:.4f} s (compile excluded)")
        print(f"hybrid ({cfg.name} OMPL fallback): success {h['success']:.3f} ({h['from_policy']} "
              f"from the policy, {h['from_ompl']} from OMPL), median path {path}, latency median "
              f"{h['seconds_median']:.4f} s, p95 {h['seconds_p95']:.4f} s (one query at a time: "
              "its batch-1 rollout, the check and any fallback)")
    extra = {}
    for name in dict.fromkeys(a.also):
        other = _goals(ompl_adapter.CONFIGS[name], a.canonical_goals)  # every planner's goal rule
        name = other.name
        ompl_adapter.seed_ompl(a.ompl_seed)  # as if it ran alone
        extra[name] = (other, [ompl_adapter.plan(s, one_layout(lay, i), a.time_limit, seed=i, config=other)
                               for i in range(n)])
        f = compare(extra[name][1], None)["ompl"]
        print(f"also OMPL {name}: success {f['success']:.3f}, median s / query {f['seconds_per_query']:.4f}, "
              f"failures {_count(r.reason for r in extra[name][1] if not r.success)}")
        c.setdefault("also", {})[name] = f
    if a.records is not None:
        from mjxreward.bench.records import write_log

        also = {f"ompl-{k}": rows_k for k, (_, rows_k) in extra.items()}
        recs = query_records(s, lay, {f"ompl-{cfg.name}": rows, **trivial, **also}, policy, single, hy)
        cmd = "mjxreward bench planner " + " ".join(argv or [])
        write_log(a.records, recs, "planner", a.time_limit, a.ompl_seed,
                  f"{cmd}\n{which}: {n} layouts ({a.layouts_from})", properties={"layouts": n},
                  settings={f"ompl-{cfg.name}": dataclasses.asdict(cfg),
                            **{f"ompl-{k}": dataclasses.asdict(c_k) for k, (c_k, _) in extra.items()},
                            **({"mplib-rrtconnect": mplib_adapter.settings()} if a.mplib else {})},
                  total_seconds=time.perf_counter() - started)
        _records_tables(recs)
        print(f"records: {a.records}")
    if a.json is not None:
        from mjxreward.runner.rundir import stamp

        a.json.write_text(json.dumps({**c, "scene": scene, "set": which, "time_limit": a.time_limit,
                                      "config": dataclasses.asdict(cfg), "layouts_from": a.layouts_from,
                                      "seed_index": a.seed_index if a.run is not None else None,
                                      "ompl_failures": reasons, "ompl_seed": a.ompl_seed,
                                      "provenance": stamp()}, indent=2) + "\n")


def query_records(scene, layouts, planned: dict | None = None, policy=None, single=None,
                  hybrid_rows=None) -> list:
    """One :class:`~mjxreward.bench.records.QueryRecord` per (planner, layout), every
    planner charged its whole query: each of ``planned`` (``{name: [PlanResult per
    layout]}``: OMPL, the trivial baselines) its ``seconds`` (goals or IK, planning,
    simplification and the certified check); the policy its batch-1 rollout (``single``, one per query) and the
    certified check of its path (``hybrid.verify``: a success is one the check passes); the
    hybrid its rollout, check and any fallback."""
    import time

    from mjxreward.bench.records import QueryRecord, path_measures
    from mjxreward.planners import hybrid as hybrid_lib
    from mjxreward.planners.kinematics import ArmKinematics
    from mjxreward.planners.smoothness import smoothness

    n = len(np.asarray(layouts.target))
    counts = (np.asarray(layouts.active).sum(-1) if hasattr(layouts, "active")
              else np.full(n, np.asarray(layouts.obstacles).shape[-2]))
    out = []
    for i in range(n):
        lay = one_layout(layouts, i)
        kin = ArmKinematics(scene, lay, margin=0.0)
        k = int(counts[i])
        for name, rows in (planned or {}).items():
            r = rows[i]
            path = r.joint_path if r.success else None
            jl, cl = path_measures(kin, path)
            out.append(QueryRecord(name, i, k, bool(r.success), float(r.seconds),
                                   float(r.path_length), jl, cl, r.reason, *smoothness(path)))
        if policy is not None:
            t0 = time.perf_counter()
            path = hybrid_lib.proposal(policy["qpos"][i], policy["success"][i])
            if path is None:
                why = "collided" if policy["collision"][i] > 0 else "did not reach the target"
            else:
                why = hybrid_lib.verify(kin, path, lay.target)
            spent = time.perf_counter() - t0 + float(single[i])
            ok = path is not None and not why
            dense = hybrid_lib.dense_path(path) if ok else None
            jl, cl = path_measures(kin, dense)
            ee = kin.ee_path_length(dense) if ok else float("nan")
            out.append(QueryRecord("policy", i, k, ok, spent, ee, jl, cl, why, *smoothness(dense)))
        if hybrid_rows is not None:
            h = hybrid_rows[i]
            path = hybrid_lib.dense_path(h.joint_path) if h.success else None
            jl, cl = path_measures(kin, path)
            out.append(QueryRecord("hybrid", i, k, bool(h.success), float(h.seconds) + float(single[i]),
                                   float(h.path_length), jl, cl, h.reason, *smoothness(path)))
    return out


def _records_tables(records) -> None:
    """Prints the per-planner table and the paired comparisons derived from ``records``."""
    from mjxreward.bench.records import dash, paired, summarize

    print(f"{'from the per-query records':28}{'queries':>8}{'success':>9}{'path (m)':>10}"
          f"{'time median (s)':>17}{'p95 (s)':>10}{'exec. (s)':>11}{'jerk':>10}")
    for p, f in summarize(records).items():
        print(f"  {p:26}{f['queries']:>8}{f['success']:>9.3f}{dash(f['ee_path_median'], '.3f'):>10}"
              f"{f['time_median']:>17.4f}{f['time_p95']:>10.4f}{dash(f['duration_median'], '.2f'):>11}"
              f"{dash(f['jerk_median'], '.3g'):>10}")
    names = list(dict.fromkeys(r.planner for r in records))
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            c = paired(records, a, b)
            print(f"  {a} vs {b}: both {c['both']}, only {a} {c['only_a']}, only {b} {c['only_b']}, "
                  f"neither {c['neither']} (exact McNemar p = {c['mcnemar_p']:.3g})")


def _count(reasons) -> dict:
    """How often each reason occurs.

    >>> _count(["a", "b", "a"])
    {'a': 2, 'b': 1}
    """
    out: dict = {}
    for r in reasons:
        out[r] = out.get(r, 0) + 1
    return out


def _subset(policy: dict, mask) -> dict:
    """The policy's per-layout arrays on ``mask``; its rollout time pro rata."""
    out = {k: np.asarray(v)[mask] for k, v in policy.items() if k not in ("seconds", "batch_seconds")}
    out["seconds"] = policy["seconds"] * float(np.mean(mask))
    return out


def _table(c: dict, title: str) -> None:
    print(f"{title + ' (' + str(c['layouts']) + ')':24}{'success':>10}{'path (m)':>11}{'median s':>12}")
    for name in ("ompl", "policy"):
        if name in c:
            r = c[name]
            path = "–" if r["path_length_median"] is None else f"{r['path_length_median']:.3f}"
            secs = "–" if r["seconds_per_query"] is None else f"{r['seconds_per_query']:.5f}"
            print(f"  {name:22}{r['success']:>10.3f}{path:>11}{secs:>12}")
    if "policy" in c:
        from mjxreward.bench.records import dash

        print(f"  policy / OMPL: success {dash(c['success_ratio'], '.3f')}, path length (median over the "
              f"layouts both solved) {dash(c['path_ratio_median'], '.3f')}, median latency "
              + ("–" if c["latency_ratio"] is None else f"1/{c['latency_ratio']:.0f}")
              + f"; batched, {c['policy']['batch_seconds_per_query']:.5f} s per query (throughput)")
