#!/usr/bin/env bash
# The planner comparison's OMPL side on the 3,000 workspace held-out layouts, after the
# 2026-12-23 changes: region (0.5 rad) with the trivial baselines, and tuned as before, 1 s
# per query, one process pinned to core 1, from /work/main (clean tree).
cd /work/main
out=/work/runs/heldout/out
echo "== heldout start $(date -u +%FT%TZ) $(git rev-parse --short HEAD) $(git status --short | wc -l) changed"
for c in region tuned; do
  extra=""; [ $c = region ] && extra="--baselines"
  taskset -c 1 .venv/bin/python -m mjxreward.bench planner --workspace --layouts 3000 --time-limit 1 --config $c $extra \
    --json $out/heldout_${c}_1s.json --records $out/heldout_${c}_1s.log > $out/heldout_${c}_1s.txt 2>&1
  grep -v "nanobind\|leaked\|^ - " $out/heldout_${c}_1s.txt > $out/t.tmp && mv $out/t.tmp $out/heldout_${c}_1s.txt
  echo "   $c done $(date -u +%FT%TZ)"
done
echo "== heldout end $(date -u +%FT%TZ)"
