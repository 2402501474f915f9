#!/usr/bin/env bash
# Issue 25 on the GPU machine, in one device command: the unknown-boundary benchmark, then the
# Table II one-knob runs (each a paired table2 run of the first N placements per office, the
# same placements as the committed run's first N: episode i depends only on the seed and i).
#   bash experiments/gpu_knobs.sh OUT_DIR SECONDS [N]
# bench -> OUT_DIR/bench-boundaries.json; knob runs -> OUT_DIR/knobs/<name>/ (resumable, chunks
# of 50; what finished is packed into OUT_DIR/knobs.tgz)
set -uo pipefail
out=$1 seconds=$2 n=${3:-100}
mkdir -p "$out/knobs"
deadline=$(($(date +%s) + seconds))
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
timeout 170 python experiments/bench.py --scenes office --batches 256 1024 \
  --reference-episodes 0 --boundaries both --json "$out/bench-boundaries.json"
echo "== bench: exit $?"
for knob in "scan0 --primary-scan 0" "scan6 --primary-scan 6" "radius3 --viewing-radius 3"; do
  set -- $knob
  name=$1
  shift
  left=$((deadline - $(date +%s) - 15))
  [ "$left" -gt 30 ] || break
  timeout "$left" python -m jaxsearch.cli table2 --episodes "$n" --chunk 50 --seed 0 --resume \
    --quiet --out "$out/knobs/$name" "$@"
  echo "== $name ($*): exit $?"
done
tar czf "$out/knobs.tgz" -C "$out" knobs
