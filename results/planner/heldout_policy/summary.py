"""The planner comparison with the dependable-workspace policies, from the published logs
alone: `python results/planner/heldout_policy/summary.py`.

Per policy seed (its own log: the policy, the hybrid, OMPL `region`, mplib and the two
straight lines on the same 3,000 held-out layouts), the verdict of docs/protocol.md ("The
policy's side of the planner comparison"): the hybrid beats OMPL only if the exact McNemar
test says so on every seed at 0.05 / 3; it trails OMPL if OMPL beats it on any seed at that
level. Then the issue's three goals, reported against (not thresholds): the hybrid's success
beside the best anchor's, the policy's batch-1 latency against mplib's, and the policy's
hand path against the optimisers' (anytime shortening and BIT* on the same layouts,
`../heldout_optimising`, each family against the optimisers run with its own goals).
"""
import pathlib
import sys

import numpy as np

from mjxreward.bench.records import paired, paired_lengths, read_log
from mjxreward.bench.tables import tables
from mjxreward.stats import clopper_pearson

HERE = pathlib.Path(__file__).resolve().parent
LOGS = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else HERE  # the seeds' logs (default: here)
#: The protocol's runs (canonical goals, decided after results/planner/heldout_canonical),
#: then seed 1000's earlier run with the published goals: (log prefix, OMPL's name there,
#: the optimisers' log prefix in ../heldout_optimising and their names' suffix).
FAMILIES = {"canonical goals (the protocol's)": ("heldout_canonical_policy_seed", "ompl-region-canonical",
                                                 "heldout_canonical_", "-canonical"),
            "published goals (seed 1000 only, before canonical goals)": ("heldout_policy_seed", "ompl-region",
                                                                         "heldout_", "")}
LEVEL = 0.05 / 3  # Bonferroni over the protocol's three seeds


def optimisers(prefix: str, suffix: str) -> dict:
    """The optimisers' records with one family's goals, by planner name (none if not run)."""
    logs = {f"ompl-{c}{suffix}": HERE.parent / "heldout_optimising" / f"{prefix}{c}_1s.log"
            for c in ("region-anytime", "region-bitstar")}
    return {name: read_log(log) for name, log in logs.items() if log.is_file()}


def verdict(sides: list[str]) -> str:
    """The protocol's rule over per-seed outcomes ("hybrid", "ompl" or "neither")."""
    if "ompl" in sides:
        return "the hybrid trails OMPL region"
    if len(sides) == 3 and all(s == "hybrid" for s in sides):
        return "the hybrid beats OMPL region"
    if len(sides) < 3 and "neither" in sides:
        return (f"not decided ({len(sides)} of 3 seeds benchmarked, none with OMPL ahead): 'beats' is "
                "already excluded, so 'not told apart' unless OMPL beats the hybrid on a remaining seed")
    if len(sides) < 3:
        return f"not decided: {len(sides)} of 3 seeds benchmarked, none with OMPL ahead"
    return "the hybrid and OMPL region are not told apart"


def report(prefix: str, ompl: str, opt_prefix: str, opt_suffix: str) -> list[str]:
    """Prints one family's seeds; returns each seed's side of the hybrid-OMPL comparison."""
    sides, opts = [], optimisers(opt_prefix, opt_suffix)
    for s in (1000, 1001, 1002):
        if not (LOGS / f"{prefix}{s}.log").is_file():
            continue
        recs = read_log(LOGS / f"{prefix}{s}.log")
        print(f"### seed {s}\n")
        print(tables(recs))
        c = paired(recs, "hybrid", ompl)
        side = ("neither" if c["mcnemar_p"] >= LEVEL else
                "hybrid" if c["only_a"] > c["only_b"] else "ompl")
        sides.append(side)
        print(f"\nhybrid vs {ompl}: only hybrid {c['only_a']}, only OMPL {c['only_b']}, "
              f"exact McNemar p = {c['mcnemar_p']:.3g} (level {LEVEL:.4f}): {side}")
        t = {p: np.median([r.time for r in recs if r.planner == p]) for p in ("policy", "mplib-rrtconnect")}
        print(f"policy / mplib median time per query: {t['policy']:.4f} / {t['mplib-rrtconnect']:.4f} s "
              f"({t['mplib-rrtconnect'] / t['policy']:.1f}x below mplib's)")
        for name, opt in opts.items():
            both = [r for r in recs if r.planner == "policy"] + opt
            L = paired_lengths(both, "policy", name, measure="ee_path_length")
            print(f"policy / {name} hand path, on the {L['layouts']} layouts both solved: median "
                  f"ratio {L['ratio_median']:.3f} (policy {L['a_median']:.3f} m, {name} "
                  f"{L['b_median']:.3f} m; Wilcoxon p = {L['wilcoxon_p']:.3g})")
        pol = [r.solved for r in recs if r.planner == "policy"]
        k, n = sum(pol), len(pol)
        lo, hi = clopper_pearson(k, n)
        print(f"policy alone: {k}/{n} = {k / n:.3f} [{lo:.3f}, {hi:.3f}]\n")
    return sides


if __name__ == "__main__":
    for title, (prefix, ompl, opt_prefix, opt_suffix) in FAMILIES.items():
        print(f"## {title}\n")
        sides = report(prefix, ompl, opt_prefix, opt_suffix)
        print(f"verdict ({title}): {verdict(sides)}\n")
