#!/bin/bash
# The planner benchmark per planner-policy seed with canonical goals (docs/protocol.md, decided after
# results/planner/heldout_canonical), from the clean clone /work/pb, core 0, as each seed's training finishes.
cd /work/pb
export JAX_PLATFORMS=cpu JAX_COMPILATION_CACHE_DIR=/work/pb/.jax_cache MJXREWARD_MPLIB_PYTHON=/work/pb/.venv-mplib/bin/python
out=/work/runs/pp-bench
for S in 1000 1001 1002; do
  run=/work/pp/keep/planner_policies/seed$S
  name=heldout_canonical_policy_seed$S
  [ -f $out/$name.log ] && continue
  while [ ! -f $run/summary.json ]; do sleep 60; done
  echo "$(date -u +%FT%TZ) bench seed $S (canonical goals) start at $(git rev-parse --short HEAD), $(git status --short | wc -l) changed"
  taskset -c 0 .venv/bin/python -m mjxreward.bench planner --run $run --seed-index 0 --layouts 3000 \
    --time-limit 1 --config region --canonical-goals --hybrid --baselines --mplib --records $out/$name.log.part \
    --json $out/$name.json > $out/$name.txt 2>&1
  rc=$?
  [ $rc = 0 ] && mv $out/$name.log.part $out/$name.log
  echo "$(date -u +%FT%TZ) bench seed $S exit $rc"
done
