#!/usr/bin/env bash
# Issue 25 on the GPU machine, in one device command: the unknown-boundary benchmark, then
# Table II in the paper-like offices (office4-9), resumable in chunks of 50 placements.
#   bash experiments/gpu_table2.sh OUT_DIR SECONDS [N]
# bench -> OUT_DIR/bench-boundaries.json; the run -> OUT_DIR/paperlike/ (what finished is packed
# into OUT_DIR/paperlike.tgz; unpack it and `--resume` continues it anywhere: episode i depends
# only on the seed and i)
set -uo pipefail
out=$1 seconds=$2 n=${3:-500}
mkdir -p "$out"
deadline=$(($(date +%s) + seconds))
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
timeout 170 python experiments/bench.py --scenes office --batches 256 1024 \
  --reference-episodes 0 --boundaries both --json "$out/bench-boundaries.json"
echo "== bench: exit $?"
left=$((deadline - $(date +%s) - 15))
if [ "$left" -gt 30 ]; then
  timeout "$left" python -m jaxsearch.cli table2 --scenes paperlike --episodes "$n" --chunk 50 \
    --seed 0 --resume --quiet --out "$out/paperlike"
  echo "== table2 paperlike: exit $?"
fi
tar czf "$out/paperlike.tgz" -C "$out" paperlike
