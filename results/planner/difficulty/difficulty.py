"""Every planner's success on the 3,000 held-out layouts by difficulty, from the published
per-query logs: `python results/planner/difficulty/difficulty.py` (reads only the logs)."""
import pathlib

from mjxreward.bench.records import by_difficulty, read_log
from mjxreward.stats import clopper_pearson

HERE = pathlib.Path(__file__).resolve().parent
LOGS = {"heldout_fair/heldout_region_1s.log": "", "heldout_fair/heldout_tuned_1s.log": "",
        "heldout_optimising/heldout_region-anytime_1s.log": "",
        "heldout_optimising/heldout_region-bitstar_1s.log": "",
        "heldout_mplib/heldout_mplib_1s.log": " (heldout_mplib's run)"}


def published_records():
    """Every record of the five logs; the rerun of OMPL `region` named apart."""
    records = []
    for log, tag in LOGS.items():
        for r in read_log(HERE.parent / log):
            records.append(r._replace(planner=r.planner + tag) if r.planner == "ompl-region" else r)
    return records


if __name__ == "__main__":
    d = by_difficulty(published_records())
    print(f"{d['layouts']} layouts: {d['straight']} straight (the joint line solves them), {d['search']} "
          f"need search; solved by no planner: {len(d['unsolved_by_all'])} {d['unsolved_by_all']}")
    print("| planner (1 s) | straight layouts | layouts that need search [95%] |")
    print("|---|---|---|")
    for p, f in d["planners"].items():
        (ks, ns), (kh, nh) = f["straight"], f["search"]
        lo, hi = clopper_pearson(kh, nh)
        print(f"| {p} | {ks}/{ns} ({ks / ns:.3f}) | {kh}/{nh} ({kh / nh:.3f}) [{lo:.3f}, {hi:.3f}] |")
