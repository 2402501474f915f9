#!/usr/bin/env bash
# Repeat the tests that draw fresh random inputs, each time with new seeds, to show none flakes:
#   bash experiments/flake_runs.sh [N=20] [LOG_DIR=flake-logs] [extra pytest args, e.g. -m "not slow"]
# One line per repetition (its pytest summary); a failing repetition keeps its log, whose
# report names each failed test's seed and the command that replays it (tests/conftest.py).
# FLAKE_WORKERS (default 2) sets pytest-xdist's worker count. FLAKE_FIRST=K numbers the
# repetitions from K (a run continued in a later session at the same commit, in a worktree:
# `git worktree add DIR COMMIT`; benchmarks/flake-runs.md keeps each commit's lines).
set -u
n=${1:-20}
logs=${2:-flake-logs}
shift 2 || shift $#
mkdir -p "$logs"
# one compilation cache for all repetitions: the seeds change, the programs mostly do not
export JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-$(realpath "$logs")/jit-cache}
failed=0
first=${FLAKE_FIRST:-1}
for i in $(seq "$first" $((first + n - 1))); do
  log="$logs/run-$i.log"
  python -m pytest -q -n "${FLAKE_WORKERS:-2}" --dist loadscope --fresh-seeds-only -p no:cacheprovider "$@" \
    tests >"$log" 2>&1
  rc=$?
  echo "repetition $i: exit $rc: $(tail -n 1 "$log")"
  if [ "$rc" -ne 0 ]; then failed=$((failed + 1)); grep -h "replay:" "$log"; else rm "$log"; fi
done
echo "$failed of $n repetitions failed at $(git rev-parse --short HEAD 2>/dev/null || cat COMMIT 2>/dev/null)"
[ "$failed" -eq 0 ]
