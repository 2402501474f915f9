#!/usr/bin/env bash
# One device call: the GPU floor (both layouts, two tiles) and the abstract suite.
#   bash experiments/gpu_session.sh   (on the device machine; writes JSON to $OUT)
set -u
out="${OUT:-/tmp/out}"
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
timeout 330 python experiments/floor.py --scene office --layouts sparse dense \
    --slots 4096 16384 --tiles 128 512 --json "$out/floor-office.json"
timeout 200 python experiments/bench.py --scenes room office floor --batches 1 1024 16384 \
    --reference-episodes 20 --tile "${TILE:-128}" --chunk 16384 --json "$out/bench-abstract.json"
