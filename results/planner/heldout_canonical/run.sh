#!/bin/bash
# docs/protocol.md "Canonical goals": the held-out run, from the clean clone /work/pc (bcffaec's protocol, code at 33e2f81), core 0.
cd /work/pc
export JAX_PLATFORMS=cpu PYTHONPATH=/work/pc MJXREWARD_MPLIB_PYTHON=/work/pb/.venv-mplib/bin/python
out=/work/runs/canon
echo "$(date -u +%FT%TZ) start at $(git rev-parse --short HEAD), $(git status --short | wc -l) changed"
taskset -c 0 /work/pb/.venv/bin/python -m mjxreward.bench planner --workspace --layouts 3000 --time-limit 1 \
  --config region --canonical-goals --baselines --mplib --records $out/heldout_canonical_1s.log \
  --json $out/heldout_canonical_1s.json > $out/heldout_canonical_1s.txt 2>&1
echo "$(date -u +%FT%TZ) exit $?"
