#!/usr/bin/env bash
# Issue 27's comparison study (abstract cells) and lookahead sweep, and issue 25's last Table II
# chunks, on the GPU machine, each part within one device command's SECONDS:
#   bash experiments/gpu_policies.sh OUT_DIR SECONDS [PARTS]   (default: table2 bench study)
# table2: Table II (office1-3) resumes in results/table2; its chunks come back in
#   OUT_DIR/table2.tgz.
# bench: the policy bench with unknown boundaries -> OUT_DIR/bench-policies-unknown.json;
#   known: with known boundaries (greedy-cost first: no order effect) -> bench-policies-known.json.
# study: the study in office1-3 at 1000 placements, resumed in OUT_DIR/policies
#   (OUT_DIR/policies.tgz: unpack it and `--resume` continues it anywhere, episode i depends
#   only on the seed and i); paperlike: the same in office4-9 (OUT_DIR/paperlike.tgz).
# sweep: lookahead's H x W against its compute -> OUT_DIR/lookahead-sweep.json.
# split: where an unknown-boundary step's time goes at 1024 episodes (each part of the map
#   update timed alone; issue 25's speed) -> OUT_DIR/unknown-split.md.
# profile: the unknown-boundary iteration at 1024 episodes kernel by kernel (jax.profiler)
#   -> OUT_DIR/profile-unknown.md (its trace and HLO in OUT_DIR/profile-unknown/);
#   profile-lookahead: lookahead (H = 3, W = 8) with known boundaries at 4096 episodes
#   -> OUT_DIR/profile-lookahead.md.
# rendered: the rendered cells (attention off and on, known boundaries) in office1-3 at 1000
#   placements, resumed in results/policies-rendered (carried back and forth as untracked files;
#   OUT_DIR/rendered.tgz brings them back); rendered-paperlike: the same in office4-9, resumed in
#   results/policies-rendered-paperlike (OUT_DIR/rendered-paperlike.tgz).
# profile-ab: the unknown-boundary profile (top 12 kernels) for the tree in out/base (e.g.
#   `git archive REV jaxsearch | tar x -C out/base`, carried as out) and then for this one
#   -> OUT_DIR/profile-ab.md (PROFILE_TREES="out/a out/b" names other trees).
set -uo pipefail
out=$1 seconds=$2
shift 2
parts=${*:-table2 bench study}
mkdir -p "$out"
deadline=$(($(date +%s) + seconds))
left() { echo $((deadline - $(date +%s) - 20)); }
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
study() {  # folder, scenes...
  local dir=$1
  shift
  if [ "$(left)" -gt 60 ]; then
    timeout "$(left)" python experiments/policies.py --out "$out/$dir" --scenes "$@" \
      --episodes 1000 --chunk 250 --quiet --resume
    echo "== $dir: exit $?"
  fi
  tar czf "$out/$dir.tgz" -C "$out" "$dir"
}
rendered() {  # folder under results, scenes...
  local dir=$1
  shift
  if [ "$(left)" -gt 60 ]; then
    timeout "$(left)" python experiments/policies.py --out "results/$dir" --scenes "$@" \
      --modes rendered rendered-attention --boundaries known --episodes 1000 --chunk 500 \
      --quiet --resume
    echo "== $dir: exit $?"
  fi
}
for part in $parts; do
  case $part in
  table2)
    timeout 240 python -m jaxsearch.cli table2 --episodes 1000 --chunk 50 --seed 0 --resume \
      --quiet --out results/table2
    echo "== table2: exit $?"
    tar czf "$out/table2.tgz" --exclude paperlike --exclude knobs results/table2 ;;
  known)
    [ "$(left)" -gt 60 ] && timeout "$(left)" python experiments/bench_policies.py --scene office \
      --voxel-mm 50 --batch 4096 --policies greedy-cost greedy random sweep lookahead \
      lookahead-moves --lookahead --json "$out/bench-policies-known.json"
    echo "== known: exit $?" ;;
  bench)
    [ "$(left)" -gt 60 ] && timeout "$(left)" python experiments/bench_policies.py --scene office \
      --voxel-mm 50 --batch 1024 --boundaries unknown --lookahead \
      --json "$out/bench-policies-unknown.json"
    echo "== bench: exit $?" ;;
  study) study policies office1 office2 office3 ;;
  paperlike) study paperlike paperlike ;;
  split)
    [ "$(left)" -gt 60 ] && timeout "$(left)" python experiments/unknown_step_cost.py \
      --scene office --voxel-mm 50 --batch 1024 | tee "$out/unknown-split.md"
    echo "== split: exit $?" ;;
  profile)
    [ "$(left)" -gt 60 ] && timeout "$(left)" python experiments/profile_step.py --scene office \
      --voxel-mm 50 --batch 1024 --boundaries unknown --top 40 --out "$out/profile-unknown" \
      | tee "$out/profile-unknown.md"
    echo "== profile: exit $?" ;;
  profile-lookahead)
    [ "$(left)" -gt 60 ] && timeout "$(left)" python experiments/profile_step.py --scene office \
      --voxel-mm 50 --batch 4096 --boundaries known --policy lookahead --top 40 \
      --out "$out/profile-lookahead" | tee "$out/profile-lookahead.md"
    echo "== profile-lookahead: exit $?" ;;
  rendered) rendered policies-rendered office1 office2 office3
    tar czf "$out/rendered.tgz" results/policies-rendered ;;
  rendered-paperlike) rendered policies-rendered-paperlike paperlike
    tar czf "$out/rendered-paperlike.tgz" results/policies-rendered-paperlike ;;
  profile-ab)
    for tree in ${PROFILE_TREES:-out/base .}; do
      [ "$(left)" -gt 60 ] && echo "## $tree" && PYTHONPATH=$PWD/$tree:${PYTHONPATH:-} \
        timeout "$(left)" python experiments/profile_step.py --scene office --voxel-mm 50 \
        --batch 1024 --boundaries unknown --top 12
    done 2>&1 | tee "$out/profile-ab.md"
    echo "== profile-ab: exit $?" ;;
  sweep)
    [ "$(left)" -gt 60 ] && timeout "$(left)" python experiments/bench_policies.py --scene office \
      --voxel-mm 50 --batch 4096 --policies greedy --lookahead 1x1 1x16 2x1 2x4 2x16 3x4 3x8 3x16 4x8 4x16 \
      --json "$out/lookahead-sweep.json"
    echo "== sweep: exit $?" ;;
  *) echo "unknown part $part"; exit 2 ;;
  esac
done
