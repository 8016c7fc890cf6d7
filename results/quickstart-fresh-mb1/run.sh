#!/usr/bin/env bash
# The quick start's fresh-seed check with PPO's one-minibatch preset (docs/protocol.md, PPO
# stage 3): make train's command without --num-minibatches 4, on seeds 7000-7019, from the
# clean clone /work/h-ddpg at main, pinned to core 1. A run is stopped (SIGTERM: it
# checkpoints) once each of its seeds has an evaluation at >= 0.9: the figure, the first
# evaluation at >= 0.9, cannot change after that.
while ! grep -q "== dependable_ppo end" /work/runs/ppo3.log; do sleep 30; done
cd /work/h-ddpg
echo "== qs-mb1 start $(date -u +%FT%TZ) $(git rev-parse --short HEAD) $(git status --short | wc -l) changed"
export JAX_PLATFORMS=cpu JAX_COMPILATION_CACHE_DIR=/work/h-ddpg/.jax_cache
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
for s in 7000 7002 7004 7006 7008 7010 7012 7014 7016 7018; do
  out=/work/runs/qs-mb1/qs-$s
  [ -f $out/done ] && continue
  if [ -f $out/config.json ]; then args="--resume $out"; else args="--scene A --reward subtask --reward-param sequence_length=3 --algorithm ppo --seeds 2 --seed $s --out $out"; fi
  echo "== $s $(date -u +%FT%TZ) $args"
  taskset -c 1 .venv/bin/mjxreward train $args --quiet >> $out.log 2>&1 &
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
