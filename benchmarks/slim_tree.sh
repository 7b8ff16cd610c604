#!/bin/bash
# A device call carries the checkout's tracked files (plus what it names), 64 MiB in all.
# benchmarks/results/ is most of the tree (~40 MB), so beside it a warp piece (~26 MiB,
# gpu_skills.sh --pack-warp) and .wheels/site.tar.xz (~16 MiB) no longer fit one call.
#   bash benchmarks/slim_tree.sh on    # results (but skills.json) out of the index, ignored
#   ... the device calls: two carry the wheels and the three warp pieces ...
#   bash benchmarks/slim_tree.sh off   # the index back as HEAD has it
# Only the index changes: the files stay on disk, and `off` (git reset) restores it. While
# on, commit only with paths (`git commit -o PATH...`), or the commit deletes the results.
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
exclude=$(git rev-parse --git-path info/exclude)
case "${1:-}" in
  on)
    git diff --cached --quiet || { echo "slim_tree.sh: the index has staged changes" >&2; exit 2; }
    git rm -r -q --cached benchmarks/results ':!benchmarks/results/skills.json'
    mkdir -p "$(dirname "$exclude")"
    printf '/benchmarks/results/*\n!/benchmarks/results/skills.json\n' >>"$exclude"
    ;;
  off)
    git reset -q
    [ -f "$exclude" ] && sed -i '\#^/benchmarks/results/\*$#d; \#^!/benchmarks/results/skills\.json$#d' "$exclude"
    ;;
  *)
    echo "usage: bash benchmarks/slim_tree.sh on|off" >&2
    exit 2
    ;;
esac
echo "tree: $(git ls-files | wc -l) files, $(git ls-files -z | du -c -B1 --files0-from=- | tail -n 1 | cut -f1) bytes"
