"""OMPL's region and mplib's RRT-Connect over three seeds of their samplers, from the
published per-query logs: `python results/planner/heldout_seeds/seeds.py`."""
import pathlib

import numpy as np

from mjxreward.bench.records import paired, read_log
from mjxreward.stats import clopper_pearson

HERE = pathlib.Path(__file__).resolve().parent
LOGS = {0: HERE.parent / "heldout_mplib" / "heldout_mplib_1s.log",
        1: HERE / "heldout_seed1_1s.log", 2: HERE / "heldout_seed2_1s.log"}
print("| seed | planner | success of 3,000 [95%] | time per query, median / p95 (s) | median hand path (m) |")
print("|---|---|---|---|---|")
solved = {}
for seed, log in LOGS.items():
    recs = read_log(log)
    for p in ("ompl-region", "mplib-rrtconnect"):
        rs = [r for r in recs if r.planner == p]
        k = sum(r.solved for r in rs)
        lo, hi = clopper_pearson(k, len(rs))
        t = np.array([r.time for r in rs])
        path = np.median([r.ee_path_length for r in rs if r.solved])
        print(f"| {seed} | {p} | {k / len(rs):.3f} [{lo:.3f}, {hi:.3f}] | {np.median(t):.3f} / "
              f"{np.percentile(t, 95):.3f} | {path:.3f} |")
        solved.setdefault(p, []).append({r.layout for r in rs if r.solved})
    c = paired(recs, "ompl-region", "mplib-rrtconnect")
    print(f"|  | paired | only OMPL {c['only_a']}, only mplib {c['only_b']}, neither {c['neither']}, "
          f"exact McNemar p = {c['mcnemar_p']:.3g} | | |")
for p, sets in solved.items():
    every, some = set.intersection(*sets), set.union(*sets)
    print(f"{p}: solved under every seed {len(every)}, under some seed {len(some)}, of 3,000")
