#!/usr/bin/env bash
# The GPU rows of BENCHMARKS.md, "Throughput": a PICK's physics step at W worlds (default
# 16384) against the bare-arm probe in the same command, with our contact gap and constraint
# rows beside Newton's defaults; and the predicate kernel at 4M configurations and 4 cubes
# beside the naive probe, and the per-configuration kernel's launch settings
# (benchmarks/predicate_launch_sweep.py). Rows go to $OUT (default ./throughput-out).
#   PROBES=.../baselines [ROWS="ours sparse"] bash benchmarks/throughput_gpu.sh steps
#   PROBES=.../baselines bash benchmarks/throughput_gpu.sh predicates
#   PROBES=.../baselines bash benchmarks/throughput_gpu.sh profile    # goal3 kernels, probe beside
#   DOMAIN=dir R=4 NAME=x SETS=ik_iterations=4 bash benchmarks/throughput_gpu.sh rollouts
# rollouts: goal3 error-handling (GOAL, PRESET), W worlds refilled to R rollouts each, with
# DOMAIN's actions (default: the demonstrated ones) and SimConfig overrides SETS (a,b), e.g.
# SETS=plan_while_stepping=0 for rounds that wait for their planner calls.
set -uo pipefail
out=${OUT:-./throughput-out}
w=${W:-16384}
dev=${DEVICE:-cuda:0}
py=${PYTHON:-python3}
probes=${PROBES:-}
mkdir -p "$out"
nvidia-smi --query-gpu=name --format=csv,noheader | tee "$out/gpu.txt"
case "${1:?steps or predicates}" in
  steps)
    timeout 300 "$py" "$probes/arm_mujoco_warp.py" "$w" > "$out/probe.txt" 2>&1
    tail -3 "$out/probe.txt"
    # ours (1 cm gap, 512 rows), Newton's defaults (0.1 m gap, 512 rows), 256 rows, 4 IK
    # iterations a frame instead of 8, and the sparse constraint Jacobian; ROWS="ours sparse"
    # picks some
    all="ours: newton:contact_gap_m=0.1 rows:constraint_count_max=256 ik4:ik_iterations=4
         sparse:sparse_jacobian=1"
    for row in $all; do
      [ -z "${ROWS:-}" ] || [[ " $ROWS " == *" ${row%%:*} "* ]] || continue
      name=${row%%:*}; sets=(); IFS=, read -ra kv <<< "${row#*:}"
      for x in "${kv[@]}"; do [ -n "$x" ] && sets+=(--set "$x"); done
      timeout 300 "$py" -m batchlfd.bench.rollouts --device "$dev" --dt-ms 4 --worlds "$w" --sweep \
        --graph-only --frames "${FRAMES:-20}" "${sets[@]}" > "$out/steps-$name.json" 2> "$out/steps-$name.log"
      echo "$name: exit $? $(tail -c 200 "$out/steps-$name.log" | tr '\n' ' ')"
    done ;;
  predicates)
    timeout 200 "$py" "$probes/naive_predicates_and_xpbd.py" > "$out/naive.txt" 2>&1
    tail -5 "$out/naive.txt"
    timeout 300 "$py" -m batchlfd.bench.predicates --device "$dev" --batches 4000000 --cubes 4 8 \
      --no-python --numpy-max-batch 100000 --format json > "$out/predicates.json" 2> "$out/predicates.log"
    echo "predicates: exit $? $(tail -c 300 "$out/predicates.log" | tr '\n' ' ')"
    timeout 300 "$py" benchmarks/predicate_launch_sweep.py "$dev" > "$out/launch-sweep.jsonl" 2> "$out/launch-sweep.log"
    echo "launch sweep: exit $?"; tail -n +2 "$out/launch-sweep.jsonl" | cut -c 1-160 ;;
  profile)
    timeout 300 "$py" "$probes/arm_mujoco_warp.py" "$w" > "$out/probe.txt" 2>&1
    tail -3 "$out/probe.txt"
    timeout 400 "$py" benchmarks/kernel_profile.py "$w" "$dev" "${WALL_S:-60}" 20 4 \
      > "$out/kernel-profile.txt" 2> "$out/kernel-profile.log"
    echo "profile: exit $? $(head -c 600 "$out/kernel-profile.txt")" ;;
  rollouts)
    sets=(); IFS=, read -ra kv <<< "${SETS:-}"
    for x in "${kv[@]}"; do [ -n "$x" ] && sets+=(--set "$x"); done
    name=${NAME:-rollouts}
    timeout "${LIMIT:-560}" "$py" -m batchlfd.bench.rollouts --device "$dev" --dt-ms 4 --hold-s 0 \
      --worlds "$w" --rollouts-per-world "${R:-3}" --goal "${GOAL:-goal3}" --preset "${PRESET:-default}" \
      --modes error-handling --planner pyperplan ${DOMAIN:+--domain "$DOMAIN"} "${sets[@]}" \
      > "$out/$name.out" 2> "$out/$name.json"
    echo "$name: exit $? $(grep -v '"progress"' "$out/$name.json" | tail -c 1500)" ;;
  *) echo "usage: $0 steps|predicates|profile|rollouts" >&2; exit 2 ;;
esac
