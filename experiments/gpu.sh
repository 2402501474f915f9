#!/usr/bin/env bash
# Every GPU figure of BENCHMARKS.md (not yet timed as a whole; run it in parts, each of which
# should fit one 10-minute device command):
#   bash experiments/gpu.sh OUT_DIR [check floor rendered cli]   (default: all four)
# check: decisions against the NumPy reference and the GPU-only tests; floor: the abstract
# office at 16384 slots, XLA float32 and the Pallas kernel in bf16x3, against the bandwidth
# floor; rendered: office1 at 4096 episodes, attention off and on; cli: jaxsearch run's GPU
# default against XLA float32, episode by episode.  Needs JAX with CUDA and mujoco-mjx.
set -uo pipefail
out=${1:-out}
shift || true
parts=${*:-check floor rendered cli}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
run() { echo "== $*"; timeout "${LIMIT:-300}" "$@" || echo "== failed ($?): $*"; }
for part in $parts; do
  case $part in
  check)
    run python experiments/gpu_check.py --scene office --episodes 400 --slots 200 \
      --score-kernel pallas --score-precision bf16x3
    run python -m pytest -q -p no:cacheprovider tests/test_planner.py tests/test_tile_kernel.py \
      tests/test_depth_map.py ;;
  floor)
    for k in "highest xla" "bf16x3 pallas"; do
      set -- $k
      run python experiments/floor.py --scene office --layouts dense --slots 16384 --tiles 128 \
        --rounds 2 --precisions "$1" --kernels "$2" --json "$out/floor-$2.json"
    done ;;
  rendered)
    run python experiments/bench.py --mode rendered --scenes office1 --batches 4096 \
      --chunk 4096 --score-kernel pallas --score-precision bf16x3 --json "$out/rendered.json" ;;
  cli)
    for mode in abstract rendered; do
      args=(--scene office --episodes 16384 --chunk 16384)
      [ "$mode" = rendered ] && args=(--mode rendered --attention --scene office1 \
        --episodes 1024 --chunk 1024)
      run python -m jaxsearch.cli run "${args[@]}" --seed 0 --quiet --out "$out/$mode-default.parquet"
      run python -m jaxsearch.cli run "${args[@]}" --seed 0 --quiet --score-kernel xla \
        --score-precision highest --out "$out/$mode-xla.parquet"
      run python experiments/compare_runs.py "$out/$mode-default.parquet" "$out/$mode-xla.parquet"
    done ;;
  *) echo "unknown part $part"; exit 2 ;;
  esac
done
