#!/usr/bin/env bash
# One device call: install the carried wheels, train and evaluate skills (benchmarks/skills.py),
# and copy skills.json, the curriculum PNGs and each run dir (tgz, for render/eval here) to $OUT.
# Usage (GPU machine, repo root, wheels in .wheels/): bash benchmarks/gpu_skills.sh TASK... [--minutes M]
set -euo pipefail
repo=$(pwd)
python3 -m pip install -q --upgrade --no-index --no-deps --no-compile --target /tmp/site .wheels/*.whl
python3 -m pip install -q --upgrade --no-index --no-deps --no-build-isolation --target /tmp/site .
export PYTHONPATH=/tmp/site JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
[ -f benchmarks/results/skills.json ] && cp benchmarks/results/skills.json "$OUT/skills.json"
# run from outside the repo: the checkout's mjx_skills/ would shadow the installed package
(cd /tmp && python3 "$repo/benchmarks/skills.py" "$@" --runs-dir /tmp/skills --out "$OUT/skills.json")
for d in /tmp/skills/*/; do
  t=$(basename "$d")
  tar czf "$OUT/run_$t.tgz" -C /tmp/skills "$t"
done
