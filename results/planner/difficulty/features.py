"""Every planner's success on the 3,000 held-out workspace layouts by the target's distance
from the hand's home position and by the clearance of the best path, from the published
per-query logs: `python results/planner/difficulty/features.py` (reads the logs and the
seeded layouts; trains and plans nothing).

The bins are the feature's terciles over the 3,000 layouts (fixed before any success was
read: a rule, not a choice). The best path's clearance is the largest, over every planner's
solved path of a layout, of that path's smallest clearance.
"""
import pathlib
import sys

import numpy as np

from mjxreward.bench.records import best_clearance, by_feature
from mjxreward.envs.heldout import heldout_workspace_layouts
from mjxreward.envs.scene import load_scene
from mjxreward.stats import clopper_pearson

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from difficulty import published_records  # noqa: E402  (the same five logs)

records = published_records()
n = len({r.layout for r in records})
lay = heldout_workspace_layouts(n)
home = np.asarray(load_scene("A").home_ee)
features = {
    "target distance from the hand's home position (m)":
        {i: float(d) for i, d in enumerate(np.linalg.norm(np.asarray(lay.target) - home, axis=-1))},
    "clearance of the best path (m)": best_clearance(records),
}
for name, values in features.items():
    v = np.array(list(values.values()))
    edges = [float(v.min()), *np.quantile(v, [1 / 3, 2 / 3]).tolist(), float(v.max())]
    d = by_feature(records, values, edges)
    print(f"\n{name}: {len(v)} layouts, terciles")
    print("| planner (1 s) | " + " | ".join(f"[{lo:.3f}, {hi:.3f}] ({k} layouts)" for lo, hi, k in d["bins"]) + " |")
    print("|---|" + "---|" * len(d["bins"]))
    for p, tally in d["planners"].items():
        cells = []
        for s, k in tally:
            lo, hi = clopper_pearson(s, k)
            cells.append(f"{s}/{k} ({s / k:.3f}) [{lo:.3f}, {hi:.3f}]")
        print(f"| {p} | " + " | ".join(cells) + " |")
