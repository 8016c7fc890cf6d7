#!/usr/bin/env bash
# mplib's compiled RRT-Connect beside OMPL's region on the 3,000 workspace held-out layouts,
# 1 s per query, one process pinned to core 1, from the clean worktree /work/h-plan, while
# core 0 trains DDPG.
cd /work/h-plan
out=/work/runs/mplib/out
export MJXREWARD_MPLIB_PYTHON=/work/main/.venv-mplib/bin/python
echo "== mplib start $(date -u +%FT%TZ) $(git rev-parse --short HEAD) $(git status --short | wc -l) changed"
taskset -c 1 /work/main/.venv/bin/python /work/runs/mplib/launch.py /work/h-plan planner --workspace --layouts 3000 --time-limit 1 --config region --mplib \
  --json $out/heldout_mplib_1s.json --records $out/heldout_mplib_1s.log > $out/heldout_mplib_1s.txt 2>&1
echo "rc=$?"
grep -v "nanobind\|leaked\|^ - " $out/heldout_mplib_1s.txt > $out/t.tmp && mv $out/t.tmp $out/heldout_mplib_1s.txt
echo "== mplib end $(date -u +%FT%TZ)"
