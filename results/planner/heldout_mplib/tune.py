"""The choice of mplib's shortening on the 300 planner-tuning layouts (docs/protocol.md,
"mplib's shortening"): `python results/planner/heldout_mplib/tune.py`, one core."""
import time

import numpy as np

from mjxreward.bench.planner import one_layout, queries
from mjxreward.planners import mplib_adapter as M

scene, ws, s, lay = queries(None, None, True, 300, "planner-tuning")
lays = [one_layout(lay, i) for i in range(300)]
res = {}
for sh in (0.0, 1.0):
    t = time.time()
    rs = M.plan_all(s, lays, 1.0, seed=0, shorten=sh)
    ok = np.array([r.success for r in rs])
    jl = np.array([np.linalg.norm(np.diff(r.joint_path, axis=0), axis=1).sum() if r.success else np.nan
                   for r in rs])
    res[sh] = (ok, jl, np.array([r.seconds for r in rs]))
    print(f"shorten {sh}: solved {ok.sum()} of 300, median s {np.median(res[sh][2]):.4f}, "
          f"wall {time.time() - t:.0f} s", flush=True)
both = res[0.0][0] & res[1.0][0]
for sh in res:
    print(f"shorten {sh}: median joint path on the {both.sum()} both solve {np.median(res[sh][1][both]):.3f} rad")
