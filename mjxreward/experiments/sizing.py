"""The sizing rule (:mod:`mjxreward.stats.sizing`) applied to a published table: for each
convergence claim of its spec, each claimed cell's baseline budget and seeds, from the
table's ``curves.csv`` (docs/statistics.md, "Sizing a baseline").

    python -m mjxreward.experiments.sizing table5 results/table5
"""

from __future__ import annotations

import pathlib
import sys

from mjxreward.stats.sizing import MAX_SEEDS, size_baseline


def main(argv=None) -> None:
    """Prints the rule's answer for every convergence claim of a published table."""
    from mjxreward.experiments.analysis import cell_stats
    from mjxreward.experiments.claims import claim_matches
    from mjxreward.experiments.report import read_curves
    from mjxreward.experiments.spec import cell_config, cell_name, load_spec

    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        raise SystemExit("usage: python -m mjxreward.experiments.sizing SPEC PUBLISHED_DIR")
    spec = load_spec(argv[0])
    rows, _ = read_curves(pathlib.Path(argv[1]) / "curves.csv", spec.cells())
    for claim in spec.claims:
        if claim.metric != "convergence":
            continue
        matching = [c for c in spec.cells() if c["reward"] != spec.baseline_reward
                    and claim_matches(claim, c) and rows[cell_name(c)]]
        target = 1 + claim.value / 100
        print(f"{claim.text} ({target:.3g}x, {len(matching)} cells):")
        for c in matching:
            s = cell_stats(c, rows[cell_name(c)], spec.threshold)
            cfg = cell_config(c, spec.scale("default", c["algorithm"]))
            z = size_baseline(s.survival, target, len(matching),
                              grid=cfg.eval_interval * cfg.steps_per_iteration)
            if z.budget is None:
                need = f"no budget: no cell of up to {MAX_SEEDS} seeds like this one closes its interval"
            else:
                more = "" if z.cell_seeds == s.seeds else \
                    f"the cell needs {z.cell_seeds} seeds (replicates' median c_hi); "
                need = f"{more}baseline budget {z.budget:,} steps"
            print(f"  {cell_name(c)}: {s.converged}/{s.seeds} converged, c_hi {z.c_hi:,.0f} "
                  f"(claim level {100 * z.level:.4g}%); {need}; baseline seeds {z.seeds} "
                  f"(one may converge)")


if __name__ == "__main__":
    main()
