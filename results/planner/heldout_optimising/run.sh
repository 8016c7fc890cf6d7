#!/usr/bin/env bash
# The two optimising baselines on the goal region, on the 3,000 workspace held-out
# layouts, 1 s per query, one process pinned to core 1, from the worktree /work/h-plan (clean,
# at the commit that added region-bitstar), while core 0 trains DDPG.
cd /work/h-plan
out=/work/runs/opt/out  # copied here after the run
echo "== opt start $(date -u +%FT%TZ) $(git rev-parse --short HEAD) $(git status --short | wc -l) changed"
for c in region-anytime region-bitstar; do
  taskset -c 1 /work/main/.venv/bin/python /work/runs/opt/launch.py /work/h-plan planner --workspace --layouts 3000 --time-limit 1 --config $c \
    --json $out/heldout_${c}_1s.json --records $out/heldout_${c}_1s.log > $out/heldout_${c}_1s.txt 2>&1
  grep -v "nanobind\|leaked\|^ - " $out/heldout_${c}_1s.txt > $out/t.tmp && mv $out/t.tmp $out/heldout_${c}_1s.txt
  echo "   $c done $(date -u +%FT%TZ)"
done
echo "== opt end $(date -u +%FT%TZ)"
