"""Time-to-90% benchmark: ``python -m mjxreward.bench converge [options]``.

Trains each algorithm x reward (default: ppo, ddpg, sac x sa, sparse on scene A, 2 seeds x
1 M env steps, 512 envs, an evaluation every 10 iterations) as one ``mjxreward train`` run
in its own process, one after the other so they do not share the cores, then prints per
run: seeds that reached the evaluation success rate ``--threshold``, the environment steps
and the wall seconds (compile included) until they first did, the steady env steps/s, the final success rate,
and the Kaplan-Meier median steps to convergence (the censored convergence profile that
the experiment specs' budgets are chosen from). Runs go to ``--out/<algorithm>-<reward>``; a finished run found
there is reported without training again (delete it to re-measure), a killed one resumes.

Not part of ``bench all``: at the defaults it takes ~30 min on 2 cores.
Figures only; nothing is asserted.
"""

from __future__ import annotations

import argparse
import pathlib
import subprocess
import sys

from mjxreward import stats
from mjxreward._xla import with_host_devices
from mjxreward.experiments.spec import read_rows


def _parse(argv):
    p = argparse.ArgumentParser(prog="python -m mjxreward.bench converge", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="A")
    p.add_argument("--algorithms", nargs="+", default=["ppo", "ddpg", "sac"])
    p.add_argument("--rewards", nargs="+", default=["sa", "sparse"])
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--timesteps", type=int, default=1_000_000)
    p.add_argument("--num-envs", type=int, default=512)
    p.add_argument("--eval-interval", type=int, default=10)
    p.add_argument("--threshold", type=float, default=0.9)
    p.add_argument("--host-devices", type=int, default=2,
                   help="XLA CPU devices the seeds are sharded over (as `make train`)")
    p.add_argument("--out", default="runs/bench-converge")
    p.add_argument("--extra", nargs=argparse.REMAINDER, default=[],
                   help="further `mjxreward train` options, e.g. --extra --grad-updates-per-step 8")
    return p.parse_args(argv)


def summarize(rows: list[dict], threshold: float) -> dict:
    """Per-run figures from ``metrics.jsonl`` rows (one per evaluation per seed)."""
    seeds = sorted({r["seed"] for r in rows})
    first, conv, budgets = {}, [], []
    for s in seeds:
        curve = sorted((r for r in rows if r["seed"] == s), key=lambda r: r["env_steps"])
        step = stats.convergence_step([r["env_steps"] for r in curve],
                                      [r["success_rate"] for r in curve], threshold)
        conv.append(step)
        budgets.append(float(curve[-1]["env_steps"]))
        if step is not None:
            first[s] = (step, next(r.get("wall_time") for r in curve if r["env_steps"] == step))
    # The censored convergence profile (a seed that never converged counts as censored at
    # its budget): what a spec's budget is chosen from.
    km = stats.kaplan_meier(*stats.censor(conv, budgets))
    last = max(r["env_steps"] for r in rows)
    final = [r["success_rate"] for r in rows if r["env_steps"] == last]
    t0 = [r.get("wall_time") for r in rows if r["env_steps"] == 0]
    t1 = [r.get("wall_time") for r in rows if r["env_steps"] == last]
    sps = None
    if t0 and t1 and t0[0] is not None and t1[0] is not None and t1[0] > t0[0]:
        sps = len(seeds) * last / (t1[0] - t0[0])
    return {"seeds": len(seeds), "converged": len(first),
            "steps": [first[s][0] for s in sorted(first)],
            "wall": [first[s][1] for s in sorted(first)],
            "final_success": sum(final) / max(len(final), 1), "steps_per_s": sps,
            "compile_s": t0[0] if t0 else None,
            "km_median": km.median, "budget": max(budgets), "km_median_ci": km.median_ci,
            "converged_by_budget": km.converged_by_budget}


def _km_text(s: dict) -> str:
    from mjxreward.experiments.claims import fmt_steps

    if s["km_median"] == float("inf"):
        return f"> {fmt_steps(s['budget'])}"
    lo, hi = s["km_median_ci"]
    return f"{fmt_steps(s['km_median'])} [{fmt_steps(lo)}, {fmt_steps(hi)}]"


def _run(a, algorithm, reward, run_dir: pathlib.Path) -> int:
    cmd = [sys.executable, "-m", "mjxreward.cli", "train", "--scene", a.scene, "--reward", reward,
           "--algorithm", algorithm, "--seeds", str(a.seeds), "--timesteps", str(a.timesteps),
           "--num-envs", str(a.num_envs), "--eval-interval", str(a.eval_interval),
           "--out", str(run_dir), *a.extra]
    if (run_dir / "config.json").exists():
        cmd = [sys.executable, "-m", "mjxreward.cli", "train", "--resume", str(run_dir)]
    with open(run_dir.parent / f"{run_dir.name}.log", "a") as log:
        return subprocess.call(cmd, stdout=log, stderr=subprocess.STDOUT,
                               env=with_host_devices(a.host_devices))


def main(argv=None) -> None:
    a = _parse(argv or [])
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"scene {a.scene}, {a.seeds} seeds x {a.timesteps:,} env steps, {a.num_envs} envs, "
          f"{a.host_devices} XLA CPU device(s); time to success rate >= {a.threshold}")
    print(f"{'algorithm':>9} {'reward':>8} {'conv.':>6} {'env steps to conv.':>24} "
          f"{'wall s to conv.':>18} {'steps/s':>8} {'1st eval s':>10} {'final':>6} "
          f"{'KM median [95%]':>24}")
    for algorithm in a.algorithms:
        for reward in a.rewards:
            run_dir = out / f"{algorithm}-{reward}"
            rows = read_rows(run_dir)
            if not rows or max(r["env_steps"] for r in rows) < a.timesteps:  # not finished
                rc = _run(a, algorithm, reward, run_dir)
                if rc != 0:
                    print(f"{algorithm:>9} {reward:>8} FAILED (exit {rc}; see {run_dir}.log)")
                    continue
                rows = read_rows(run_dir)
            s = summarize(rows, a.threshold)
            steps = ", ".join(f"{x / 1e6:.2f} M" for x in s["steps"]) or "not converged"
            wall = ", ".join(f"{x:.0f}" for x in s["wall"] if x is not None) or "-"
            sps = f"{s['steps_per_s']:,.0f}" if s["steps_per_s"] else "-"
            comp = f"{s['compile_s']:.0f}" if s["compile_s"] is not None else "-"
            print(f"{algorithm:>9} {reward:>8} {s['converged']:>2}/{s['seeds']:<3} {steps:>24} "
                  f"{wall:>18} {sps:>8} {comp:>10} {s['final_success']:>6.2f} "
                  f"{_km_text(s):>24}", flush=True)
    print("KM median: Kaplan-Meier median env steps to convergence, seeds that never "
          "converged censored at their budget (> budget: fewer than half converged).")
    print("steps/s: all seeds together, between the first and the last evaluation "
          "(evaluations included); wall s counts from the start of the run; 1st eval s is "
          "mostly compile (less where the persistent compilation cache was warm).")


if __name__ == "__main__":
    main()
