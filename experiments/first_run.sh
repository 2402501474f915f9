#!/usr/bin/env bash
# The README's main job cold and warm: `jaxsearch table1` twice with a fresh compilation cache.
#   bash experiments/first_run.sh [OUT_DIR=first-run] [TREE=.]
# TREE is a checkout to time (e.g. a `git worktree` of an older commit, put first on
# PYTHONPATH).  Prints one line per run (wall seconds); nothing else should run on the machine
# meanwhile (the 2-core VM's speed also drifts by 10-20% over an hour: compare trees in runs
# made one after the other).
set -u
out=$(realpath -m "${1:-first-run}")
tree=$(cd "${2:-.}" && pwd)
rm -rf "$out"
mkdir -p "$out"
for run in cold warm; do
  start=$(date +%s.%N)
  # from inside TREE: `python -m` puts the working directory before PYTHONPATH on sys.path
  (cd "$tree" && XDG_CACHE_HOME="$out/cache" PYTHONPATH="$tree" python -m jaxsearch.cli table1 \
    --out "$out/$run" >"$out/$run.log" 2>&1) || { echo "$run failed: $out/$run.log"; exit 1; }
  end=$(date +%s.%N)
  echo "$run $(python -c "print(f'{$end - $start:.0f}')") s wall ($(date -u +%H:%M) UTC)"
done
