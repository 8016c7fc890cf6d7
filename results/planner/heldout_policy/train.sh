#!/bin/bash
# Planner policies (docs/protocol.md, amended 25e5bed): three one-seed runs of dependable-workspace, one core.
cd /work/pp
export JAX_PLATFORMS=cpu JAX_COMPILATION_CACHE_DIR=/work/pp/.jax_cache
for S in 1000 1001 1002; do
  d=keep/planner_policies/seed$S
  if [ -f $d/summary.json ]; then echo "seed $S done"; continue; fi
  echo "$(date -u +%FT%TZ) seed $S start"
  if ls $d/checkpoints/* >/dev/null 2>&1; then
    taskset -c 1 .venv/bin/mjxreward train --resume $d
  else
    mkdir -p keep/planner_policies
    taskset -c 1 .venv/bin/mjxreward train --preset dependable-workspace --seeds 1 --seed $S --out $d
  fi
  echo "$(date -u +%FT%TZ) seed $S exit $?"
done
