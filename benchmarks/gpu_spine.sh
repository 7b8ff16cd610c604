#!/usr/bin/env bash
# One device call: install the carried wheels, measure throughput, train locomotion for a
# few minutes (stopped by SIGTERM, which saves a checkpoint), and copy results to $OUT.
# Usage (on the GPU machine, repo root, wheels in .wheels/): bash benchmarks/gpu_spine.sh [SECONDS]
set -euo pipefail
secs=${1:-300}
python3 -m pip install -q --upgrade --no-index --no-deps --no-compile --target /tmp/site .wheels/*.whl
python3 -m pip install -q --upgrade --no-index --no-deps --no-build-isolation --target /tmp/site .
export PYTHONPATH=/tmp/site JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache
export PATH=/tmp/site/bin:$PATH
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
[ -n "${SKIP_BENCH:-}" ] || python3 benchmarks/throughput.py --out "$OUT/throughput.json"
# run the installed CLI from outside the repo (the checkout has no mjx_skills.tasks)
(cd /tmp && timeout -s TERM "$secs" python3 -m mjx_skills.cli train locomotion --preset gpu \
  --steps 400000000 --run-dir /tmp/loco) || echo "train exit $?"
cp /tmp/loco/metrics.jsonl /tmp/loco/curriculum.png /tmp/loco/config.json "$OUT/"
tar czf "$OUT/loco_checkpoint.tgz" -C /tmp/loco checkpoints
