#!/usr/bin/env bash
# The performance grid on the GPU machine: benchmarks/throughput.py over tasks x sizes x
# impls in one call on one card, and MuJoCo Playground's Go1 joystick as the peer
# (../shared/bench/anchor_go1.py, which is outside the checkout: copy it to .bench/ and
# carry that; it runs when the playground wheel is installed), to $OUT.
#
#   bash benchmarks/gpu_perf.sh [throughput.py flags, e.g. --grid --impls jax,warp]
#
# Needs the wheels in .wheels/ (see gpu_skills.sh). impl=warp needs warp-lang (~150 MB,
# over one call's carry): carry it in pieces on earlier calls to the same warm machine,
# each call copying its piece to /tmp/wparts (`cp .wp/* /tmp/wparts/`); the pieces are
# named warp.0, warp.1, ... so that `cat /tmp/wparts/warp.*` is the wheel. mujoco-warp's and
# playground's wheels may be carried the same way.
set -euo pipefail
export PYTHONPATH=/tmp/site JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache PYTHONUNBUFFERED=1
if ls .wheels/*.whl >/dev/null 2>&1; then  # absent when an earlier call installed them
  python3 -m pip install -q --upgrade --no-index --no-deps --no-compile --target /tmp/site .wheels/*.whl
fi
mkdir -p /tmp/wparts && cp .wp/* /tmp/wparts/ 2>/dev/null || true
python3 -m pip install -q --upgrade --no-index --no-deps --no-build-isolation --target /tmp/site .
if ls /tmp/wparts/warp.* >/dev/null 2>&1; then
  cat /tmp/wparts/warp.* >/tmp/warp_lang-1.19.0-py3-none-manylinux_2_28_x86_64.whl
  python3 -m pip install -q --no-index --no-deps --target /tmp/site \
    /tmp/warp_lang-1.19.0-py3-none-manylinux_2_28_x86_64.whl
fi
for w in /tmp/wparts/*.whl; do
  [ -f "$w" ] && python3 -m pip install -q --no-index --no-deps --target /tmp/site "$w"
done
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
repo=$(pwd)
(cd /tmp && python3 "$repo/benchmarks/throughput.py" "$@" --out "$OUT/throughput.json") \
  2>&1 | tee "$OUT/throughput.log" | grep -v "^Module "
if [ -f .bench/anchor_go1.py ] && python3 -c "import mujoco_playground" 2>/dev/null; then
  (cd /tmp && PPO_STEPS=${PPO_STEPS:-30000000} python3 "$repo/.bench/anchor_go1.py" ppo) \
    2>&1 | tail -n 5 | tee "$OUT/peer_playground.log"
fi
