#!/usr/bin/env bash
# The quick start's fresh-seed check after MJX's physics became one exported module
# (docs/protocol.md, "After the physics became one exported module", written before these
# runs): results/quickstart-fresh-mb1/run.sh's command, seeds and stopping rule, from the
# clean clone /tmp/fr1225o at a89ae4e, both cores (two XLA CPU devices), nothing else
# running. A run is stopped (SIGTERM: it checkpoints) once each of its seeds has an
# evaluation at >= 0.9: the figure, the first evaluation at >= 0.9, cannot change after that.
while ! grep -q "^EXIT" /tmp/fr1225o.log 2>/dev/null; do sleep 15; done  # the clone's CI first
cd /tmp/fr1225o
echo "== qs-physics start $(date -u +%FT%TZ) $(git rev-parse --short HEAD) $(git status --short | wc -l) changed"
export JAX_PLATFORMS=cpu JAX_COMPILATION_CACHE_DIR=/tmp/fr1225o/.jax_cache
export XLA_FLAGS="--xla_force_host_platform_device_count=2"
converged() {  # every seed of the run has reached 0.9, or the run is done
  python3 - "$1" <<'PY'
import json, sys
try:
    rows = [json.loads(l) for l in open(sys.argv[1] + "/metrics.jsonl")]
except OSError:
    sys.exit(1)
seeds = {r["seed"] for r in rows}
hit = {r["seed"] for r in rows if r["success_rate"] >= 0.9}
sys.exit(0 if len(seeds) == 2 and hit == seeds else 1)
PY
}
mkdir -p /tmp/qs-physics
for s in 7000 7002 7004 7006 7008 7010 7012 7014 7016 7018; do
  out=/tmp/qs-physics/qs-$s
  [ -f $out/done ] && continue
  if [ -f $out/config.json ]; then args="--resume $out"; else args="--scene A --reward subtask --reward-param sequence_length=3 --algorithm ppo --seeds 2 --seed $s --out $out"; fi
  echo "== $s $(date -u +%FT%TZ) $args"
  .venv/bin/mjxreward train $args --quiet >> $out.log 2>&1 &
  pid=$!
  while kill -0 $pid 2>/dev/null; do
    sleep 10
    if converged $out; then echo "   both seeds at 0.9: SIGTERM $(date -u +%FT%TZ)"; kill -TERM $pid; wait $pid; break; fi
  done
  wait $pid 2>/dev/null
  touch $out/done
  tail -2 $out.log | cut -c1-300
done
echo "ALL DONE $(date -u +%FT%TZ)"
