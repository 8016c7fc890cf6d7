#!/usr/bin/env bash
# docs/protocol.md, "OMPL's range": the five candidates on the 300 planner-tuning layouts,
# the region configuration, 1 s per query, one process pinned to core 1, from /work/main.
cd /work/main
out=/work/runs/range/out
mkdir -p $out
echo "== range tuning start $(date -u +%FT%TZ) $(git rev-parse --short HEAD) $(git status --short | wc -l) changed"
for r in 0.25 0.5 1 2 default; do
  extra=""; [ $r != default ] && extra="--range $r"
  taskset -c 1 .venv/bin/python -m mjxreward.bench planner --workspace --layouts 300 --layouts-from planner-tuning \
    --time-limit 1 --config region $extra --json $out/range_$r.json --records $out/range_$r.log > $out/range_$r.txt 2>&1
  grep -v "nanobind\|leaked\|^ - " $out/range_$r.txt > $out/range_$r.tmp && mv $out/range_$r.tmp $out/range_$r.txt
  echo "   $r done $(date -u +%FT%TZ)"; grep "ompl-region" $out/range_$r.txt | head -1
done
echo "== range tuning end $(date -u +%FT%TZ)"
