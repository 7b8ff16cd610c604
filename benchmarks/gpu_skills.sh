#!/usr/bin/env bash
# Train and evaluate skills on the GPU machine (benchmarks/skills.py) and copy skills.json,
# the curriculum PNGs and each run dir (tgz, for render/eval here) to $OUT. With `fig7`
# first, run the Fig. 7 study instead (benchmarks/fig7.py; its sweep comes back without
# checkpoints).
#
# One call:   bash benchmarks/gpu_skills.sh TASK[=MINUTES]... [skills.py flags]
#             bash benchmarks/gpu_skills.sh fig7 [fig7.py flags]
# Longer than one call (the device's 10-minute limit), on a machine kept warm:
#   bash benchmarks/gpu_skills.sh --start TASK...   # install, launch detached, return
#   bash benchmarks/gpu_skills.sh --wait SECONDS    # follow the log; collect once done
# Needs the wheels in .wheels/ (bash ../shared/bench/gpu_wheels.sh .wheels) and runs from
# the repo root. The copy there has only the last landed .git under this session's tree:
# write `git rev-parse --short HEAD > REVISION` here first and carry it with .wheels, so
# skills.json names the commit it measured (MJX_SKILLS_REVISION, below).
set -euo pipefail
repo=$(pwd)
log=/tmp/skills.log
export PYTHONPATH=/tmp/site JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache PYTHONUNBUFFERED=1
[ -f REVISION ] && export MJX_SKILLS_REVISION=$(cat REVISION)

install() {
  python3 -m pip install -q --upgrade --no-index --no-deps --no-compile --target /tmp/site .wheels/*.whl
  python3 -m pip install -q --upgrade --no-index --no-deps --no-build-isolation --target /tmp/site .
  nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
  mkdir -p /tmp/results
  [ -f benchmarks/results/skills.json ] && cp benchmarks/results/skills.json /tmp/results/
  return 0
}

train() {  # run from outside the repo: the checkout's mjx_skills/ would shadow the install
  if [ "${1:-}" = fig7 ]; then
    shift
    (cd /tmp && python3 "$repo/benchmarks/fig7.py" "$@" --sweep-dir /tmp/skills/fig7 \
      --out-dir /tmp/results)
  else
    (cd /tmp && python3 "$repo/benchmarks/skills.py" "$@" --runs-dir /tmp/skills \
      --out /tmp/results/skills.json)
  fi
}

collect() {
  cp /tmp/results/* "$OUT/" 2>/dev/null || true
  [ -f "$log" ] && cp "$log" "$OUT/"
  for d in /tmp/skills/*/; do
    [ -d "$d" ] || continue
    t=$(basename "$d")
    if [ -f "$d/sweep.json" ]; then  # a study: its metrics, not its checkpoints
      tar czf "$OUT/sweep_$t.tgz" -C /tmp/skills --exclude=checkpoints --exclude=best "$t"
      continue
    fi
    # the newest rolling checkpoint and best/ (a file comes back only under 16 MiB)
    older=$(ls "$d/checkpoints" 2>/dev/null | grep -E '^[0-9]+$' | sort -n | head -n -1 || true)
    tar czf "$OUT/run_$t.tgz" -C /tmp/skills $(printf -- "--exclude=$t/checkpoints/%s " $older) "$t"
  done
}

case "${1:-}" in
  --start)
    shift
    install
    setsid nohup bash -c "$(declare -f train); repo=$repo; train $*; echo DONE \$?" \
      >"$log" 2>&1 </dev/null &
    sleep 5 && cat "$log"
    ;;
  --wait)
    end=$((SECONDS + ${2:-540}))
    while [ $SECONDS -lt $end ] && ! grep -q '^DONE' "$log"; do sleep 10; done
    grep -v '^\[.*\] it ' "$log" | tail -n 40 || true
    tail -n 3 "$log"
    collect  # what is done so far, also when the job still runs
    ;;
  *)
    install
    train "$@" 2>&1 | tee "$log"
    collect
    ;;
esac
