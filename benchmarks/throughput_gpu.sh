#!/usr/bin/env bash
# The GPU rows of BENCHMARKS.md, "Throughput": a PICK's physics step at W worlds (default
# 16384) against the bare-arm probe in the same command, with our contact gap and constraint
# rows beside Newton's defaults; and the predicate kernel at 4M configurations and 4 cubes
# beside the naive probe. Rows go to $OUT (default ./throughput-out).
#   PROBES=.../baselines bash benchmarks/throughput_gpu.sh steps
#   PROBES=.../baselines bash benchmarks/throughput_gpu.sh predicates
set -uo pipefail
out=${OUT:-./throughput-out}
w=${W:-16384}
dev=${DEVICE:-cuda:0}
py=${PYTHON:-python3}
probes=${PROBES:?PROBES=the folder of arm_mujoco_warp.py and naive_predicates_and_xpbd.py}
mkdir -p "$out"
nvidia-smi --query-gpu=name --format=csv,noheader | tee "$out/gpu.txt"
case "${1:?steps or predicates}" in
  steps)
    timeout 300 "$py" "$probes/arm_mujoco_warp.py" "$w" > "$out/probe.txt" 2>&1
    tail -3 "$out/probe.txt"
    # ours (1 cm gap, 256 rows), Newton's gap and the earlier 512 rows, each alone, and 4 IK
    # iterations a frame instead of 8
    for row in ours:  newton:contact_gap_m=0.1,constraint_count_max=512 \
               gap:contact_gap_m=0.1 rows:constraint_count_max=512 ik4:ik_iterations=4; do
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
    echo "predicates: exit $? $(tail -c 300 "$out/predicates.log" | tr '\n' ' ')" ;;
  *) echo "usage: $0 steps|predicates" >&2; exit 2 ;;
esac
