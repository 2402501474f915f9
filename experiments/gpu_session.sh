#!/usr/bin/env bash
# Device calls of issue 6 (on the device machine; JSON to $OUT):
#   bash experiments/gpu_session.sh floor     the floor, layouts x tiles at once, office
#   bash experiments/gpu_session.sh floor-short  the floor, dense tables only (one call's budget)
#   bash experiments/gpu_session.sh scenes    the abstract suite over room and office
#   bash experiments/gpu_session.sh rendered  rendered office1, attention off and on
#   bash experiments/gpu_session.sh look      the stage profile of a look (FRAMES frames, default
#                                             128; UNROLL="2 4": recognizer unrolls), then
#                                             rendered office1 at 4096 slots with the fastest AIM
#                                             histogram (OLD=dir: also the tree in dir)
#   bash experiments/gpu_session.sh batches   rendered office1 at 4096 slots (OLD=dir: also the
#                                             tree in dir), recognizer unrolls at 256 frames, then
#                                             rendered with 256-frame batches, with unroll 2, and
#                                             with the previous loop's shapes (1024, compare)
#   bash experiments/gpu_session.sh precision the scoring products' tensor-core splits: the
#                                             floor at 16384 slots per StaticConfig.score_precision,
#                                             and the reference check of room and office with each
#   bash experiments/gpu_session.sh splits    the GPU precision tests, then office at 16384
#                                             slots: the loop in float32 against all tiles at
#                                             once in float32, tf32x3 and bf16x3
#   bash experiments/gpu_session.sh kernel    the Pallas scoring kernel: the GPU tests, the floor
#                                             at 16384 slots (XLA's loop, XLA all at once in
#                                             bf16x3, the kernel in bf16x3 and float32), then
#                                             the reference check of room and office with it
#   bash experiments/gpu_session.sh fused     the kernel with the misses' update fused: the GPU
#                                             kernel tests, the isolated scoring over voxel splits
#                                             and settings (60% of beliefs updated), then the floor
#                                             at 16384 slots: XLA's default, then the kernel in
#                                             bf16x3 with 1 and the fastest voxel split, then
#                                             the reference check of the office with the latter
#                                             (SHORT=1: no tests, three settings, one split)
#   bash experiments/gpu_session.sh refill    the streamed loop refilling only its ended rows:
#                                             the floor at 16384 slots (XLA's default, the fused
#                                             kernel over 2 and 8 rounds; OLD="dirs": also the
#                                             fused kernel in each), a GPU profile of the loop,
#                                             the GPU kernel tests, then the isolated kernel
#                                             over Triton settings
#   bash experiments/gpu_session.sh settings  the fused kernel's Triton settings and XLA's command
#                                             buffers (CUDA graphs) over the loop's while and
#                                             conds: the floor at 16384 slots for each, a GPU
#                                             profile with command buffers, then the reference
#                                             check of room and office streamed through 64 slots
#   bash experiments/gpu_session.sh defaults  the kernel's defaults: the GPU kernel tests, the floor
#                                             at 16384 slots, the reference check of office and
#                                             room (400 episodes through 200 slots, tile 128)
#   bash experiments/gpu_session.sh confirm   the rendered run's trace and compile times at 4096
#                                             slots, then rendered office1 at 4096 slots
#   bash experiments/gpu_session.sh cli       `jaxsearch run` with its GPU defaults (the kernel in
#                                             bf16x3) against XLA float32: the abstract office
#                                             (16384 episodes) and rendered office1 with attention
#                                             (1024), episode by episode (compare_runs.py); the GPU
#                                             floor at 16384 slots with the kernel (OLD="dirs":
#                                             also in each), the GPU kernel tests, rendered +
#                                             attention at 4096 slots with the kernel and with XLA
#                                             (needs the mujoco wheels)
set -u
out="${OUT:-/tmp/out}"
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
case "${1:-floor}" in
floor)
    timeout 260 python experiments/floor.py --scene office --layouts dense sparse --at-once 0 \
        --slots 4096 16384 --tiles 128 --json "$out/floor-office-at-once.json"
    timeout 100 python experiments/floor.py --scene office --layouts dense --at-once 1 \
        --slots 16384 --tiles 128 --json "$out/floor-office-loop-16384.json"
    timeout 200 python experiments/bench.py --scenes floor --batches 4096 --reference-episodes 5 \
        --tile 128 --chunk 4096 --layout dense --at-once 0 --json "$out/bench-floor-scene.json"
    ;;
floor-short)
    timeout 170 python experiments/floor.py --scene office --layouts dense --at-once 0 \
        --slots 4096 16384 --tiles 128 --json "$out/floor-office-at-once.json"
    timeout 80 python experiments/floor.py --scene office --layouts dense --at-once 1 \
        --slots 16384 --tiles 128 --json "$out/floor-office-loop-16384.json"
    ;;
scenes)
    timeout 400 python experiments/bench.py --scenes room office --batches 1 1024 16384 \
        --reference-episodes 20 --tile 128 --chunk 16384 --layout "${LAYOUT:-dense}" \
        --at-once "${AT_ONCE:-0}" --json "$out/bench-abstract.json"
    ;;
rendered)
    timeout 500 python experiments/bench.py --mode rendered --scenes office1 --batches 1024 \
        --chunk 1024 --tile 128 --layout dense --at-once 0 --frames "${FRAMES:-1024}" \
        --json "$out/bench-rendered.json"
    ;;
look)
    timeout "${PROFILE_S:-200}" python experiments/profile_look.py --frames "${FRAMES:-128}" \
        --reps 5 --unroll ${UNROLL:-} --json "$out/profile-look.json" 2>&1 | grep -v "^Failed to"
    best=$(python -c "import json, sys; r = json.load(open(sys.argv[1]))['records']
c = {x['stage']: x['us_per_frame'] for x in r if x.get('us_per_frame') is not None}
w = [k[len('aim self-information ('):-1] for k in c if k.startswith('aim self-information (')]
print(min((x for x in w if x != 'auto'), key=lambda x: c[f'aim self-information ({x})']))" \
        "$out/profile-look.json" || echo auto)
    echo "fastest AIM histogram: $best"
    timeout 220 python experiments/bench.py --mode rendered --scenes office1 --batches 4096 \
        --chunk 4096 --aim-histogram "$best" --json "$out/rendered-4096.json" 2>&1 | tail -4
    if [ -n "${OLD:-}" ]; then
        (cd "$OLD" && PYTHONPATH="$PWD:${PYTHONPATH:-}" timeout 220 python experiments/bench.py \
            --mode rendered --scenes office1 --batches 4096 --chunk 4096 \
            --json "$out/rendered-4096-old.json" 2>&1 | tail -4)
    fi
    ;;
batches)
    bench="python experiments/bench.py --mode rendered --scenes office1 --batches 4096 --chunk 4096"
    timeout 200 $bench --json "$out/rendered-4096.json" 2>&1 | tail -3
    if [ -n "${OLD:-}" ]; then
        (cd "$OLD" && PYTHONPATH="$PWD:${PYTHONPATH:-}" timeout 200 $bench \
            --json "$out/rendered-4096-old.json" 2>&1 | tail -3)
    fi
    timeout 150 python experiments/profile_look.py --frames 256 --reps 5 --unroll 2 4 \
        --json "$out/profile-look-256.json" 2>&1 | grep "us/frame"
    timeout 200 $bench --frames-per-batch 256 --json "$out/rendered-4096-batch256.json" 2>&1 | tail -3
    timeout 200 $bench --template-unroll 2 --json "$out/rendered-4096-unroll2.json" 2>&1 | tail -3
    # the previous tree's loop (K = 1024 frames at once, compare histogram): the same looks?
    timeout 200 $bench --frames 1024 --frames-per-batch 1024 --aim-histogram compare \
        --json "$out/rendered-4096-fixed1024-compare.json" 2>&1 | tail -3
    ;;
precision)
    timeout 120 python -m pytest -q -p no:cacheprovider tests/test_planner.py -k precision 2>&1 | tail -2
    for prec in ${PRECISIONS:-tf32x3 bf16x3 bf16x6}; do
        for scene in room office; do
            timeout 90 python experiments/gpu_check.py --scene "$scene" --episodes 200 \
                --score-precision "$prec" 2>&1 | tail -1
        done
    done
    timeout 330 python experiments/floor.py --scene office --layouts dense --slots 16384 \
        --tiles 128 --rounds 2 --precisions highest ${PRECISIONS:-tf32x3 bf16x3 bf16x6} \
        --json "$out/floor-precision.json" 2>&1 | grep "^|"
    ;;
splits)
    timeout 120 python -m pytest -q -p no:cacheprovider tests/test_planner.py -k precision 2>&1 | tail -2
    for args in "--at-once 1" "--at-once 0 --score-precision tf32x3" \
        "--at-once 0 --score-precision bf16x3" "--at-once 0"; do
        name=$(echo "$args" | tr -d ' -')
        timeout 150 python experiments/bench.py --scenes office --batches 16384 --chunk 16384 \
            --reference-episodes 0 $args --json "$out/office-16384-$name.json" 2>&1 | grep "^| office"
    done
    ;;
kernel)
    timeout 150 python -m pytest -q -p no:cacheprovider tests/test_planner.py \
        -k "precision or kernel" 2>&1 | tail -2
    floor="python experiments/floor.py --scene office --layouts dense --slots 16384 --tiles 128"
    timeout 100 $floor --rounds 2 --json "$out/floor-xla-loop.json" 2>&1 | grep "^| dense"
    timeout 200 $floor --rounds 2 --at-once 0 --precisions bf16x3 --kernels xla pallas \
        --json "$out/floor-bf16x3.json" 2>&1 | grep "^| dense"
    timeout 100 $floor --rounds 2 --kernels pallas --json "$out/floor-pallas-highest.json" \
        2>&1 | grep "^| dense"
    for scene in room office; do
        timeout 100 python experiments/gpu_check.py --scene "$scene" --episodes 200 \
            --score-precision bf16x3 --score-kernel pallas 2>&1 | tail -1
    done
    ;;
fused)
    if [ -z "${SHORT:-}" ]; then
        timeout 80 python -m pytest -q -p no:cacheprovider tests/test_planner.py -k "kernel" \
            2>&1 | tail -2
    fi
    timeout 100 python experiments/tile_kernel_bench.py --slots 16384 --pad-to 64 \
        --precisions bf16x3 --xla-precisions --misses 0.6 --settings 64,64,4,3 64,64,4,3,4 \
        64,64,4,3,8 $([ -n "${SHORT:-}" ] || echo 64,64,4,3,4,evict_first) \
        --json "$out/tile-kernel-splits.json" 2>&1 | grep -v "^{\"name\": \"xla"
    best=$(python -c "import json, sys; r = json.load(open(sys.argv[1]))['records']
m = [x for x in r if 'misses' in x['name']]
s = min(m, key=lambda x: x['ms'])['setting'].split(',')
print(s[4] if len(s) > 4 else 1)" "$out/tile-kernel-splits.json" || echo 4)
    echo "fastest voxel splits with misses: $best"
    floor="python experiments/floor.py --scene office --layouts dense --slots 16384 --tiles 128"
    timeout 80 $floor --rounds 2 --json "$out/floor-xla.json" 2>&1 | grep "^| dense"
    splits=$(echo 1 "$best" | tr ' ' '\n' | sort -un)
    [ -n "${SHORT:-}" ] && splits="$best"
    for n in $splits; do
        timeout 80 $floor --rounds 2 --precisions bf16x3 --kernels pallas --voxel-splits "$n" \
            --json "$out/floor-fused-splits$n.json" 2>&1 | grep "^| dense"
    done
    timeout 70 python experiments/gpu_check.py --scene office --episodes 200 \
        --score-precision bf16x3 --score-kernel pallas --voxel-splits "$best" 2>&1 | tail -1
    ;;
refill)
    floor="python experiments/floor.py --scene office --layouts dense --slots 16384 --tiles 128"
    fast="--precisions bf16x3 --kernels pallas"
    timeout 80 $floor --rounds 2 --json "$out/floor-xla.json" 2>&1 | grep "^| dense"
    timeout 80 $floor --rounds 2 $fast --json "$out/floor-fused.json" 2>&1 | grep "^| dense"
    for dir in ${OLD:-}; do  # earlier trees, for ratios in the same call
        (cd "$dir" && PYTHONPATH="$PWD" timeout 80 $floor --rounds 2 $fast \
            --json "$out/floor-fused-$(basename "$dir").json" 2>&1 | grep "^| dense")
    done
    timeout 90 $floor --rounds 8 $fast --json "$out/floor-fused-rounds8.json" 2>&1 \
        | grep "^| dense"
    timeout 80 python experiments/profile_loop.py --slots 16384 --rounds 2 --tile 128 \
        --score-kernel pallas --score-precision bf16x3 --top 25 \
        --json "$out/profile-loop-fused.json" 2>&1 | tail -60
    timeout 80 python -m pytest -q -p no:cacheprovider tests/test_planner.py -k "kernel" \
        2>&1 | tail -2
    timeout 120 python experiments/tile_kernel_bench.py --slots 16384 --pad-to 64 \
        --precisions bf16x3 --xla-precisions --misses 0.6 --settings 64,64,4,3,8 \
        64,64,4,3,8,evict_first 128,64,4,3,8 128,64,8,3,8 \
        64,64,8,3,8 64,64,4,4,8 64,64,4,2,8 64,128,4,3,8 32,64,4,3,8 \
        --json "$out/tile-kernel-settings.json" 2>&1 | grep -v "^{"
    ;;
settings)
    floor="python experiments/floor.py --scene office --layouts dense --slots 16384 --tiles 128"
    fast="--rounds 2 --precisions bf16x3 --kernels pallas"
    graphs="--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL"
    timeout 70 $floor $fast --json "$out/floor-fused.json" 2>&1 | grep "^| dense"
    timeout 70 $floor $fast --num-stages 2 --json "$out/floor-fused-stages2.json" 2>&1 \
        | grep "^| dense"
    timeout 70 $floor $fast --lanes 128 --num-warps 8 --json "$out/floor-fused-lanes128.json" \
        2>&1 | grep "^| dense"
    timeout 70 $floor $fast --lanes 128 --num-warps 8 --num-stages 2 \
        --json "$out/floor-fused-lanes128-stages2.json" 2>&1 | grep "^| dense"
    XLA_FLAGS="$graphs" timeout 90 $floor $fast --json "$out/floor-fused-graphs.json" 2>&1 \
        | grep "^| dense\|rror" | head -5
    XLA_FLAGS="$graphs" timeout 70 python experiments/profile_loop.py --slots 16384 --rounds 2 \
        --tile 128 --score-kernel pallas --score-precision bf16x3 --top 12 \
        --json "$out/profile-loop-graphs.json" 2>&1 | grep -v "^W1\|^I1" | tail -16
    check="python experiments/gpu_check.py --episodes 200 --slots 64 --score-precision bf16x3"
    timeout 60 $check --scene office --score-kernel pallas 2>&1 | tail -1
    timeout 60 $check --scene room --score-kernel pallas 2>&1 | tail -1
    XLA_FLAGS="$graphs" timeout 60 $check --scene office --score-kernel pallas 2>&1 | tail -1
    ;;
defaults)
    timeout 90 python -m pytest -q -p no:cacheprovider tests/test_planner.py -k "kernel" \
        2>&1 | tail -2
    timeout 80 python experiments/floor.py --scene office --layouts dense --slots 16384 \
        --tiles 128 --rounds 2 --precisions bf16x3 --kernels pallas \
        --json "$out/floor-fused.json" 2>&1 | grep "^| dense"
    check="python experiments/gpu_check.py --score-precision bf16x3 --score-kernel pallas"
    timeout 80 $check --scene office --episodes 400 --slots 200 2>&1 | tail -1
    timeout 60 $check --scene room --episodes 400 --slots 200 2>&1 | tail -1
    ;;
confirm)
    timeout 150 python experiments/compile_time.py --slots 4096 --json "$out/compile-time-4096.json"
    timeout 200 python experiments/bench.py --mode rendered --scenes office1 --batches 4096 \
        --chunk 4096 --json "$out/rendered-4096.json" 2>&1 | tail -3
    ;;
cli)
    xla="--score-kernel xla --score-precision highest"
    for run in "abstract office ${ABSTRACT:-16384}" "rendered office1 ${RENDERED:-1024}"; do
        set -- $run
        extra=""
        [ "$1" = rendered ] && extra="--attention"
        for scoring in auto xla; do
            opts=""
            [ "$scoring" = xla ] && opts="$xla"
            timeout 170 python -m jaxsearch.cli run --mode "$1" --scene "$2" --episodes "$3" \
                --chunk "$3" --quiet $extra $opts --out "$out/$1-$scoring.parquet" 2>&1 \
                | grep -v "^Failed to" | tail -4
            python -c "import json, sys; m = json.load(open(sys.argv[1])); c = m['config']
print(sys.argv[2], {k: c[k] for k in ('score_kernel', 'score_precision', 'view_layout')},
      f\"{m['wall_s']:.1f} s\")" "$out/$1-$scoring.json" "$1 $scoring"
        done
        python experiments/compare_runs.py "$out/$1-auto.parquet" "$out/$1-xla.parquet" \
            --json "$out/compare-$1.json"
    done
    floor="python experiments/floor.py --scene office --layouts dense --slots 16384 --tiles 128"
    fast="--rounds 2 --precisions bf16x3 --kernels pallas"
    timeout 80 $floor $fast --json "$out/floor-fused.json" 2>&1 | grep "^| dense"
    for dir in ${OLD:-}; do  # earlier trees, for ratios in the same call
        (cd "$dir" && PYTHONPATH="$PWD:${PYTHONPATH:-}" timeout 80 $floor $fast \
            --json "$out/floor-fused-$(basename "$dir").json" 2>&1 | grep "^| dense")
    done
    timeout 330 python -m pytest -q -p no:cacheprovider tests/test_planner.py tests/test_tile_kernel.py \
        -k "kernel or precision" 2>&1 | tail -15
    bench="python experiments/bench.py --mode rendered --scenes office1 --batches ${SLOTS:-4096}"
    bench="$bench --chunk ${SLOTS:-4096}"
    timeout 120 $bench --score-kernel pallas --score-precision bf16x3 \
        --json "$out/rendered-4096-kernel.json" 2>&1 | grep "^| office1"
    timeout 100 $bench --json "$out/rendered-4096-xla.json" 2>&1 | grep "^| office1"
    ;;
esac
