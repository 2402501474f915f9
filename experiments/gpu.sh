#!/usr/bin/env bash
# Every GPU figure of BENCHMARKS.md in one device call (about 10 minutes on an H100):
#   bash experiments/gpu.sh OUT_DIR
# needs JAX with CUDA and mujoco-mjx (see the device notes); writes JSON records into OUT_DIR.
set -uo pipefail
out=${1:-out}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
run() { echo "== $*"; timeout "${LIMIT:-300}" "$@" || echo "== failed ($?): $*"; }
run python experiments/gpu_check.py --scene office --episodes 400 --slots 200 \
  --score-kernel pallas --score-precision bf16x3
run python -m pytest -q tests/test_planner.py -k "gpu or kernel"
run python experiments/floor.py --scene office --layouts dense --slots 16384 --tiles 128 \
  --rounds 2 --precisions highest bf16x3 --kernels xla pallas --json "$out/floor.json"
run python experiments/bench.py --mode rendered --scenes office1 --batches 4096 --chunk 4096 \
  --score-kernel pallas --score-precision bf16x3 --json "$out/rendered.json"
# cli: jaxsearch run's GPU default against XLA float32, episode by episode
for mode in abstract rendered; do
  args=(--scene office --episodes 16384 --chunk 16384)
  [ "$mode" = rendered ] && args=(--mode rendered --attention --scene office1 --episodes 1024 --chunk 1024)
  run jaxsearch run "${args[@]}" --seed 0 --quiet --out "$out/$mode-default.parquet"
  run jaxsearch run "${args[@]}" --seed 0 --quiet --score-kernel xla --score-precision highest \
    --out "$out/$mode-xla.parquet"
  run python experiments/compare_runs.py "$out/$mode-default.parquet" "$out/$mode-xla.parquet"
done
