#!/usr/bin/env bash
# Issue 25 on the GPU machine, in one device command: the unknown-boundary benchmark and as much
# of the committed Table II run as the time allows (resumable: bring WORK back and call again).
#   bash experiments/gpu_table2.sh OUT_DIR WORK_DIR SECONDS
# bench: abstract office (480k voxels), unknown against known boundaries, 256 and 1024 slots
#   -> OUT_DIR/bench-boundaries.json
# table2: office1-3, 1000 placements each (3000 paired per condition), chunks of 50 (the CPU
#   run's, so that either machine continues the other's chunks)
#   -> WORK_DIR/table2, packed into OUT_DIR/table2.tgz (with its chunks while unfinished)
set -uo pipefail
out=$1 work=$2 seconds=$3
mkdir -p "$out" "$work"
deadline=$(($(date +%s) + seconds))
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
timeout 170 python experiments/bench.py --scenes office --batches 256 1024 \
  --reference-episodes 0 --boundaries both --json "$out/bench-boundaries.json"
echo "== bench: exit $?"
left=$((deadline - $(date +%s) - 15))
timeout "$left" python -m jaxsearch.cli table2 --scenes office1 office2 office3 --episodes 1000 \
  --chunk 50 --seed 0 --resume --quiet --out "$work/table2"
echo "== table2: exit $? after $((seconds - left)) s of $seconds"
ls "$work/table2/chunks" | wc -l
tar czf "$out/table2.tgz" -C "$work" table2
