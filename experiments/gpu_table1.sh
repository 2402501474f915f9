#!/usr/bin/env bash
# Issue 24's Table I at scale on the GPU machine: paired rendered searches, study placement.
#   bash experiments/gpu_table1.sh OUT_DIR WORK_DIR SECONDS PART...
# PART (each resumes what WORK_DIR already holds, so a later call continues a cut one):
#   paperlike   office4-9, 500 placements each (3000 per condition)  -> results/table1-paperlike
#   study       office1-3, 1000 placements each (3000 per condition) -> results/table1-study
#   ablate-support | ablate-projection | ablate-saliency | ablate-edges | ablate-basis
#               office4-9, 100 placements each, one fix switched off (support admissible,
#               projection point, saliency rule product, frame edges ignored, AIM basis 21px)
# Every part stops at the shared deadline (SECONDS from the start); each part's folder is packed
# into OUT_DIR/NAME.tgz (its chunks too when it is unfinished, to resume from them).
set -uo pipefail
out=$1 work=$2 seconds=$3
shift 3
mkdir -p "$out" "$work"
deadline=$(($(date +%s) + seconds))
export PYTHONUNBUFFERED=1
for part in "$@"; do
  extra=()
  case $part in
  paperlike) scenes=(paperlike) n=500 chunk=500 ;;
  study) scenes=(office1 office2 office3) n=1000 chunk=500 ;;
  ablate-support) scenes=(paperlike) n=100 chunk=100 extra=(--support admissible) ;;
  ablate-projection) scenes=(paperlike) n=100 chunk=100 extra=(--projection point) ;;
  ablate-saliency) scenes=(paperlike) n=100 chunk=100 extra=(--saliency-rule product) ;;
  ablate-edges) scenes=(paperlike) n=100 chunk=100 extra=(--frame-edges ignored) ;;
  ablate-basis) scenes=(paperlike) n=100 chunk=100 extra=(--aim-basis 21px) ;;
  *) echo "unknown part $part"; exit 2 ;;
  esac
  left=$((deadline - $(date +%s)))
  [ "$left" -le 20 ] && { echo "== $part: no time left"; continue; }
  echo "== $part: ${scenes[*]} x $n, ${left} s left"
  start=$(date +%s)
  timeout "$left" python -m jaxsearch.cli table1 --scenes "${scenes[@]}" --episodes "$n" \
    --chunk "$chunk" --placement study --seed 0 --resume --quiet --out "$work/$part" "${extra[@]}"
  rc=$?
  echo "== $part: exit $rc after $(($(date +%s) - start)) s"
  if [ "$rc" -eq 0 ]; then
    tar czf "$out/$part.tgz" -C "$work" --exclude chunks "$part"
  else
    tar czf "$out/$part.tgz" -C "$work" "$part"
  fi
done
