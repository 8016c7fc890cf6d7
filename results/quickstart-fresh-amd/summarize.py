"""Per-seed table of the quick start's fresh-seed runs (the format of results/quickstart-fresh/summary.txt)."""
import json, pathlib, sys
from mjxreward.stats.exact import clopper_pearson

root = pathlib.Path(sys.argv[1])
lines, k, n = [], 0, 0
for run in sorted(root.glob("qs-*")):
    if not run.is_dir():
        continue
    base = int(run.name.split("-")[1])
    rows = [json.loads(l) for l in (run / "metrics.jsonl").read_text().splitlines()]
    clock = max(r.get("wall_time", 0) for r in rows)
    for s in sorted({r["seed"] for r in rows}):
        mine = sorted((r for r in rows if r["seed"] == s), key=lambda r: r["env_steps"])
        hit = next((r["env_steps"] for r in mine if r["success_rate"] >= 0.9), None)
        last = mine[-1]
        n += 1; k += hit is not None
        lines.append(f"{s if s >= base else base + s}  {'yes' if hit is not None else 'no ':3s}  {hit if hit is not None else '-':>9}  "
                     f"last {last['env_steps']:9d} success {last['success_rate']:.2f} dist {last['final_distance']:.3f} "
                     f"contact {last['collision_rate']:.2f}  run clock {clock:.0f} s")
lo, hi = clopper_pearson(k, n)
lines.append(f"converged {k}/{n} [{lo:.3f}, {hi:.3f}]")
print("\n".join(lines))
