#!/bin/bash
# The planner benchmark per planner-policy seed (docs/protocol.md, amended 25e5bed), from the
# clean clone /work/pb, core 0, as each seed's training finishes.
cd /work/pb
export JAX_PLATFORMS=cpu JAX_COMPILATION_CACHE_DIR=/work/pb/.jax_cache MJXREWARD_MPLIB_PYTHON=/work/pb/.venv-mplib/bin/python
out=/work/runs/pp-bench
for S in 1000 1001 1002; do
  run=/work/pp/keep/planner_policies/seed$S
  [ -f $out/heldout_policy_seed$S.log ] && continue
  while [ ! -f $run/summary.json ]; do sleep 60; done
  echo "$(date -u +%FT%TZ) bench seed $S start at $(git rev-parse --short HEAD), $(git status --short | wc -l) changed"
  taskset -c 0 .venv/bin/python -m mjxreward.bench planner --run $run --seed-index 0 --layouts 3000 \
    --time-limit 1 --config region --hybrid --baselines --mplib --records $out/heldout_policy_seed$S.log.part \
    --json $out/heldout_policy_seed$S.json > $out/heldout_policy_seed$S.txt 2>&1
  rc=$?
  [ $rc = 0 ] && mv $out/heldout_policy_seed$S.log.part $out/heldout_policy_seed$S.log
  echo "$(date -u +%FT%TZ) bench seed $S exit $rc"
done
