#!/usr/bin/env bash
# OMPL's region and mplib's RRT-Connect repeated with other seeds (--ompl-seed 1 and 2; seed 0
# is ../heldout_mplib) on the 3,000 workspace held-out layouts, 1 s per query, one process
# pinned to core 1, from the clean worktree /work/h-plan, while core 0 trains DDPG.
cd /work/h-plan
out=/work/runs/seeds/out
export MJXREWARD_MPLIB_PYTHON=/work/main/.venv-mplib/bin/python
echo "== seeds start $(date -u +%FT%TZ) $(git rev-parse --short HEAD) $(git status --short | wc -l) changed"
for s in 1 2; do
  taskset -c 1 /work/main/.venv/bin/python /work/runs/seeds/launch.py /work/h-plan planner --workspace --layouts 3000 --time-limit 1 --config region --mplib --ompl-seed $s \
    --json $out/heldout_seed${s}_1s.json --records $out/heldout_seed${s}_1s.log > $out/heldout_seed${s}_1s.txt 2>&1
  grep -v "nanobind\|leaked\|^ - " $out/heldout_seed${s}_1s.txt > $out/t.tmp && mv $out/t.tmp $out/heldout_seed${s}_1s.txt
  echo "   seed $s done $(date -u +%FT%TZ)"
done
echo "== seeds end $(date -u +%FT%TZ)"
