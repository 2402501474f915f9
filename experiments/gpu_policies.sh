#!/usr/bin/env bash
# Issue 27's comparison study (abstract cells, office1-3) and issue 25's last Table II chunks on
# the GPU machine, in one device command:
#   bash experiments/gpu_policies.sh OUT_DIR SECONDS
# Table II (office1-3) resumes in results/table2 (its new chunks come back in
# OUT_DIR/table2.tgz); the study resumes in OUT_DIR/policies (OUT_DIR/policies.tgz: unpack it
# and `--resume` continues it anywhere, episode i depends only on the seed and i); the policy
# bench with unknown boundaries -> OUT_DIR/bench-policies-unknown.json.
set -uo pipefail
out=$1 seconds=$2
mkdir -p "$out"
deadline=$(($(date +%s) + seconds))
left() { echo $((deadline - $(date +%s) - 20)); }
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
timeout 240 python -m jaxsearch.cli table2 --episodes 1000 --chunk 50 --seed 0 --resume --quiet \
  --out results/table2
echo "== table2: exit $?"
tar czf "$out/table2.tgz" --exclude paperlike --exclude knobs results/table2
if [ "$(left)" -gt 60 ]; then
  timeout 90 python experiments/bench_policies.py --scene office --voxel-mm 50 --batch 1024 \
    --boundaries unknown --lookahead --json "$out/bench-policies-unknown.json"
  echo "== bench: exit $?"
fi
if [ "$(left)" -gt 60 ]; then
  timeout "$(left)" python experiments/policies.py --out "$out/policies" --scenes office1 \
    office2 office3 --episodes 1000 --chunk 250 --quiet --resume
  echo "== policies: exit $?"
fi
tar czf "$out/policies.tgz" -C "$out" policies
