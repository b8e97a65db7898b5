#!/usr/bin/env bash
# The filter's 10^6-step stress figures: every policy through a method's filter on all eight objects,
# one skill at a time; an interrupted run resumes where it stopped. Usage: benchmarks/stress_million.sh METHOD ENVS STEPS OUT [TASK ...]
# 48 envs x 870 control steps x 8 objects x 3 policies = 1,002,240 env-steps per skill.
# SCREEN=1 also sets the grasp screen (for the methods other than tsigl-safe, which sets it itself); the
# folders then end in -screened. SETS="KEY=VALUE ..." passes each as --set (a task setting, e.g. SETS=k_max=8000);
# the folders then end in -KEYVALUE for each (-k_max8000).
set -euo pipefail
extra=() suffix=""
if [ "${SCREEN:-0}" = 1 ]; then extra=(--set grasp_screen=true) suffix="-screened"; fi
for kv in ${SETS:-}; do extra+=(--set "$kv") suffix="$suffix-${kv//=/}"; done
method=$1 envs=$2 steps=$3 out=$4; shift 4
mkdir -p "$out"
tasks=("${@:-skill2-reposition skill3-reorient}")
for task in ${tasks[@]}; do
  for policy in random bang-bang kmax; do
    dir="$out/$task-$method-$policy$suffix"
    [ -f "$dir/result.json" ] && continue
    tsigl stress --task "$task" --method "$method" --policy "$policy" --objects all \
      --envs "$envs" --steps "$steps" --seed 1 --threads 1 --no-progress --out "$dir" --resume "${extra[@]}" --json \
      > "$dir.json.tmp" && mv "$dir.json.tmp" "$dir.json"
  done
done
