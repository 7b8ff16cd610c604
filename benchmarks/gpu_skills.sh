#!/usr/bin/env bash
# Train and evaluate skills on the GPU machine (benchmarks/skills.py) and bring back each
# job as $OUT/JOB.tgz (JOB: below; `skills` unless named): its skills.json, curriculum
# PNGs, log and run dirs, for render/eval here (`tar xzf JOB.tgz` gives results/, log and
# runs/). With `fig7` first, run the Fig. 7 study instead (benchmarks/fig7.py; its sweep
# comes back without checkpoints, and small, to commit, as results/fig7_part: a part of a
# study too long for one call, e.g. `fig7 --obs full`, joins the others with --report).
# With `perf` first, run the performance grid instead
# (benchmarks/throughput.py; results/throughput.json) and then MuJoCo Playground's Go1
# joystick as the peer (../shared/bench/anchor_go1.py, outside the checkout: copy it to
# .bench/ and carry that; it runs where the playground wheel is installed: carry that in .wp/
# with lxml, etils and tqdm, 13.5 MB, in the same call beside the packed wheels (--pack,
# below), or with `--carry` while the perf job runs; results/anchor_go1.json). With
# `breakdown` first, time each phase of a PPO iteration
# instead (benchmarks/breakdown.py; results/breakdown.json).
#
# One call:   bash benchmarks/gpu_skills.sh TASK[=MINUTES]... [skills.py flags]
#             bash benchmarks/gpu_skills.sh fig7 [fig7.py flags]
#             bash benchmarks/gpu_skills.sh perf [throughput.py flags, e.g. --grid --impls jax,warp]
#             bash benchmarks/gpu_skills.sh breakdown [breakdown.py flags, e.g. --tasks running_jump]
# Longer than one call (the device's 10-minute limit), on a machine kept warm:
#   bash benchmarks/gpu_skills.sh --start TASK...   # install, launch detached, return
#   bash benchmarks/gpu_skills.sh --wait SECONDS    # follow the logs; collect once all done
# Each --wait and --carry call also brings back what the jobs have done so far ($OUT/JOB.tgz,
# below): the machine can be taken back between calls, and then only that stretch is lost.
# Keep the device's calls to these two while jobs run, so every call leaves a copy here.
# Several detached jobs share the GPU when each has a name (SKILLS_JOB, default `skills`):
#   SKILLS_JOB=lr1e-3 bash benchmarks/gpu_skills.sh --start backflip --set ppo.learning_rate=1e-3
# A staged recipe (mjx_skills/stages.py) by name, or a file by its path from the repo root:
#   SKILLS_JOB=wb bash benchmarks/gpu_skills.sh --start wall_backflip=25 --recipe wall_backflip
# Each job's log, runs and results live under /tmp/jobs/NAME/ and come back as $OUT/NAME.tgz.
# GPU memory then grows on demand (no preallocation) so the jobs fit side by side; their
# times are each other's contention, an upper bound on a run alone.
# impl=warp needs warp-lang and mujoco-warp (152 MB of wheels, over one call's carry):
# `bash benchmarks/gpu_skills.sh --pack-warp WARP_WHEEL MUJOCO_WARP_WHEEL` (here) packs them
# without warp's CPU-only parts into pieces .wp/warpsite.0, .1, ... (81 MB in all); carry
# `.wp/warpsite.K` (one piece) per call to the same warm machine, e.g. with each --wait of
# a long job or `--carry`: each call keeps its piece, and the call that brings the last
# unpacks them. Other wheels in .wp/ (playground) are kept and installed the same
# way. A fresh machine's first warp run builds mujoco_warp's kernels (its first iteration
# took 144-155 s on an H100, against 11-15 s once built): `--warp-cache` brings the built
# kernel cache back as $OUT/warpcache.NN; copied into .wp/ here and carried like the warp
# pieces, it is unpacked where warp reads it. Where warp is installed, skills and fig7 runs
# train on it from 8192 envs, as `mjx-skills train` does (env.default_impl; `--set
# env.impl=jax` keeps jax).
# Needs the wheels in .wheels/ (bash ../shared/bench/gpu_wheels.sh .wheels, then rm
# .wheels/pyopengl-* .wheels/glfw-*: only rendering uses them, here it is 3.3 MB of the carry) and
# runs from the repo root. The wheels (~35.4 MB) travel packed: `bash benchmarks/gpu_skills.sh
# --pack` (here) writes .wheels/site.tar.xz (17.1 MB), and a call carries
# [".wheels/site.tar.xz", "REVISION"]. The tree (~42 MB, nearly all benchmarks/results/) leaves
# room beside it for that but not for a warp piece too: take the results out of the tree for
# the device calls (`bash benchmarks/slim_tree.sh on`, here; `off` after, before committing),
# and then one call carries site.tar.xz with .wp/warpsite.0, the next the other two pieces
# (the first call's command copies site.tar.xz to /tmp/keep/ there, and the second copies it
# back into .wheels/ before --start). Keep new committed results small all the same
# (quantised PNGs, metrics rounded to 5 significant digits, as those committed are). The
# copy there has only the last landed .git under this session's tree: write `git rev-parse
# --short HEAD > REVISION` here first and carry it with the wheels, so skills.json names
# the commit it measured
# (MJX_SKILLS_REVISION, below).
set -euo pipefail
repo=$(pwd)
job=${SKILLS_JOB:-skills}
jobs=/tmp/jobs
dir=$jobs/$job
log=$dir/log
export PYTHONPATH=/tmp/site JAX_COMPILATION_CACHE_DIR=/tmp/jax_cache PYTHONUNBUFFERED=1
[ -f REVISION ] && export MJX_SKILLS_REVISION=$(cat REVISION)

install() {
  mkdir -p "$dir/results"
  [ -f benchmarks/results/skills.json ] && cp benchmarks/results/skills.json "$dir/results/"
  [ -f /tmp/site/.installed ] && return 0  # an earlier job on this machine installed it
  if [ -f .wheels/site.tar.xz ]; then  # the wheels unpacked and packed again (--pack)
    python3 -c 'import sys, tarfile; tarfile.open(sys.argv[1]).extractall(sys.argv[2], filter="tar")' \
      .wheels/site.tar.xz /tmp/site  # Python's lzma: no xz binary needed there
  else
    python3 -m pip install -q --upgrade --no-index --no-deps --no-compile --target /tmp/site .wheels/*.whl
  fi
  python3 -m pip install -q --upgrade --no-index --no-deps --no-build-isolation --target /tmp/site .
  nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
  touch /tmp/site/.installed
}

keep_pieces() {  # the wheels carried in .wp/ so far, kept outside the checkout
  mkdir -p /tmp/wparts && cp .wp/* /tmp/wparts/ 2>/dev/null || true
  ls -la /tmp/wparts
}

install_extras() {  # warp once all its pieces came (--pack-warp); any other carried wheel once
  if ls /tmp/wparts/warpsite.* >/dev/null 2>&1 && [ ! -f /tmp/site/.warp ]; then
    cat /tmp/wparts/warpsite.* >/tmp/warpsite.tar.xz
    if python3 -c "$UNPACK_WHOLE" /tmp/warpsite.tar.xz /tmp/site; then
      touch /tmp/site/.warp
    else
      echo "warp: $(ls /tmp/wparts/warpsite.* | wc -l) pieces so far"
    fi
  fi
  # warp's kernel cache from an earlier machine (--warp-cache, below): the first run then
  # skips building mujoco_warp's kernels, ~130 s of a cold first iteration on an H100
  if ls /tmp/wparts/warpcache.* >/dev/null 2>&1 && [ ! -f /tmp/.warpcache ]; then
    cat /tmp/wparts/warpcache.* >/tmp/warpcache.tar.xz
    mkdir -p "$HOME/.cache/warp"
    if python3 -c "$UNPACK_WHOLE" /tmp/warpcache.tar.xz "$HOME/.cache/warp"; then
      touch /tmp/.warpcache
    else
      echo "warp's kernel cache: $(ls /tmp/wparts/warpcache.* | wc -l) pieces so far"
    fi
  fi
  for w in /tmp/wparts/*.whl; do
    [ -f "$w" ] && [ ! -f "$w.done" ] || continue
    python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site "$w"
    touch "$w.done"
  done
  python3 -c "import warp, mujoco_warp; print('warp', warp.__version__)" 2>/dev/null || true
}

train() {  # run from outside the repo: the checkout's mjx_skills/ would shadow the install
  if [ "${1:-}" = perf ]; then
    shift
    (cd /tmp && python3 "$repo/benchmarks/throughput.py" "$@" --out "$dir/results/throughput.json")
    if [ -f "$repo/.bench/anchor_go1.py" ] && python3 -c "import mujoco_playground" 2>/dev/null; then
      (cd /tmp && OUT="$dir/results" PPO_STEPS=${PPO_STEPS:-30000000} \
        python3 "$repo/.bench/anchor_go1.py" ppo)
      python3 "$repo/benchmarks/peer.py" "$dir/results/throughput.json" \
        "$dir/results/anchor_go1.json" || true
    fi
  elif [ "${1:-}" = breakdown ]; then
    shift
    (cd /tmp && python3 "$repo/benchmarks/breakdown.py" "$@" --out "$dir/results/breakdown.json")
  elif [ "${1:-}" = fig7 ]; then
    shift
    (cd /tmp && python3 "$repo/benchmarks/fig7.py" "$@" --sweep-dir "$dir/runs/fig7" \
      --out-dir "$dir/results" --archive "$dir/results/fig7_part")
  else
    (cd /tmp && python3 "$repo/benchmarks/skills.py" "$@" --runs-dir "$dir/runs" \
      --out "$dir/results/skills.json")
  fi
}

collect() {  # each job as one file, $OUT/JOB.tgz (a call brings back 8 files: 8 jobs), with
  # its results, log and runs: of a run the newest rolling checkpoint and best/ (for
  # render/eval here), of a study its metrics (a file comes back only under 16 MiB)
  for j in "$jobs"/*/; do
    [ -d "$j" ] || continue
    skip=()
    for d in "$j"runs/*/; do
      [ -d "$d" ] || continue
      t=$(basename "$d")
      if [ -f "$d/sweep.json" ]; then
        skip+=(--exclude="runs/$t/*/checkpoints" --exclude="runs/$t/*/best")
        continue
      fi
      for c in $(ls "$d/checkpoints" 2>/dev/null | grep -E '^[0-9]+$' | sort -n | head -n -1); do
        skip+=(--exclude="runs/$t/checkpoints/$c")
      done
    done
    parts=$(cd "$j" && ls -d results log runs 2>/dev/null || true)
    # a running job's log and metrics grow while tar reads them: its exit 1 ("file changed
    # as we read it") still leaves a whole archive; only worse (2) fails the call
    tar czf "$OUT/$(basename "$j").tgz" -C "$j" ${skip[@]+"${skip[@]}"} $parts || [ $? -eq 1 ]
  done
}

all_done() {  # every started job's log ends with DONE
  for l in "$jobs"/*/log; do grep -q '^DONE' "$l" || return 1; done
}

pack() {  # here, not there: .wheels/*.whl unpacked as an install lays them out (none has a
  # .data dir or a script to generate), in one xz tar: 17.1 MB against the wheels' 35.4
  local tmp
  tmp=$(mktemp -d)
  for w in .wheels/*.whl; do unzip -q -o "$w" -d "$tmp"; done  # keeps the files' modes
  tar -C "$tmp" -cf - . | xz -9e -T0 >.wheels/site.tar.xz
  rm -rf "$tmp"
  ls -la .wheels/site.tar.xz
}

pack_warp() {  # here: the warp-lang and mujoco-warp wheels given, unpacked without what only
  # warp's CPU device needs (bin/warp-clang.so: the GPU compiles with warp.so's NVRTC) or its
  # tests and examples, in one xz tar (81 MB against the wheels' 152), split into equal
  # pieces .wp/warpsite.0, .1, ...: as few as fit one each beside the tree under a call's
  # 64 MiB, less 1 MiB to spare (the device counts the files' disk blocks: du, not ls)
  local tmp tree room pieces
  tmp=$(mktemp -d)
  for w in "$@"; do unzip -q -o "$w" -d "$tmp"; done
  rm -rf "$tmp"/warp/bin/warp-clang.so "$tmp"/warp/tests "$tmp"/warp/examples
  mkdir -p .wp && rm -f .wp/warpsite.*
  tar -C "$tmp" -cf - . | xz -9e -T0 >"$tmp.xz"
  tree=$(git ls-files -z | du -c -B1 --files0-from=- | tail -n 1 | cut -f1)
  room=$(((63 << 20) - tree))
  pieces=$((($(stat -c %s "$tmp.xz") + room - 1) / room))
  split -n "$pieces" -d -a 1 "$tmp.xz" .wp/warpsite.
  rm -rf "$tmp" "$tmp.xz"
  ls -la .wp/warpsite.*
}

# a whole xz tar (all its pieces came: a short one ends early) unpacked, else exit 1
UNPACK_WHOLE='
import lzma, sys, tarfile
try:
    with lzma.open(sys.argv[1]) as f:
        while f.read(1 << 24):
            pass
except (EOFError, lzma.LZMAError):
    sys.exit(1)
tarfile.open(sys.argv[1]).extractall(sys.argv[2], filter="tar")
'

[ "${1:-}" = --pack ] && { pack; exit 0; }
[ "${1:-}" = --pack-warp ] && { shift; pack_warp "$@"; exit 0; }
keep_pieces >/dev/null
case "${1:-}" in
  --carry)  # keep this call's .wp/ pieces (installed once the project is); say how the
    # running jobs are doing. A perf job started earlier finds a playground carried here.
    keep_pieces
    [ -f /tmp/site/.installed ] && install_extras
    for l in "$jobs"/*/log; do
      if [ -f "$l" ]; then echo "== $l"; tail -n 2 "$l"; fi
    done
    collect  # as --wait does: a machine taken back later loses only what came after
    ;;
  --warp-cache)  # warp's kernel cache, as this machine's runs built it, back in pieces
    # under a returned file's 16 MiB, $OUT/warpcache.00, .01, ...: copy them into .wp/ here
    # and carry them (one a call, as the warp pieces) to a later machine with the same warp
    python3 -c 'import sys, tarfile; tarfile.open(sys.argv[1], "w:xz").add(sys.argv[2], ".")' \
      /tmp/warpcache.tar.xz "$HOME/.cache/warp"
    split -b 15M -d -a 2 /tmp/warpcache.tar.xz "$OUT/warpcache."
    du -sh "$HOME/.cache/warp" && ls -la "$OUT"
    ;;
  --start)
    shift
    install
    install_extras  # warp where all its pieces came: a job's new runs then train on it
    export XLA_PYTHON_CLIENT_PREALLOCATE=false  # room for the other jobs
    setsid nohup bash -c "$(declare -f train); repo=$repo dir=$dir; train $*; echo DONE \$?" \
      >"$log" 2>&1 </dev/null &
    sleep 5 && cat "$log"
    ;;
  --wait)
    end=$((SECONDS + ${2:-540}))
    while [ $SECONDS -lt $end ] && ! all_done; do sleep 10; done
    for l in "$jobs"/*/log; do
      echo "== $l"
      grep -v '^\[.*\] it ' "$l" | tail -n 12 || true
      tail -n 2 "$l"
    done
    collect  # what is done so far, also when a job still runs
    ;;
  *)
    install
    install_extras  # warp where all its pieces came: a job's new runs then train on it
    train "$@" 2>&1 | tee "$log"
    collect
    ;;
esac
