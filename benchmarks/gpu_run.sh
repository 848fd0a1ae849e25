#!/usr/bin/env bash
# GPU measurements on the lent machine after `.gpu/install setup` or `.gpu2/install setup 3`
# (scripts/gpu_bundle.sh; see ../shared/gpu/README.md).
# PART selects what runs, so each call stays inside the device's 10-minute limit:
#   pred   predicate kernels (both thread strategies, both layouts) + the naive baseline
#   sweep  step throughput with and without CUDA graph for SWEEP_WORLDS, frame split
#   roll   full goal3 rollouts: WORLDS, PRESET (default|none), MODES, GRAPH (1|0)
# Results go to $OUT.
set -u
# The installed package maps batchlfd.kernels/tui/scenarios onto top-level folders; with only
# PYTHONPATH there, links give the same layout.
ln -sfn ../kernels batchlfd/kernels
ln -sfn ../tui batchlfd/tui
ln -sfn ../scenarios batchlfd/scenarios
export PYTHONUNBUFFERED=1
nvidia-smi -L | tee "$OUT/gpu.txt"
case "${PART:-pred}" in
  pred)
    timeout 300 python3 -m batchlfd.bench_predicates --device cuda:0 --batches ${PRED_BATCHES:-10000 100000 1000000 4000000} \
      --cubes 4 8 16 --no-python --numpy-max-batch ${NUMPY_MAX:-100000} --repeat 10 --format json > "$OUT/pred.json" 2> "$OUT/pred.err"
    echo "predicates rc $?"
    timeout ${BASE_S:-90} python3 .gpu/baselines/naive_predicates_and_xpbd.py 16384 > "$OUT/baseline.txt" 2>&1
    echo "baseline rc $?"
    grep preds "$OUT/baseline.txt" ;;
  sweep)
    for w in ${SWEEP_WORLDS:-1024 4096 16384}; do
      timeout ${SWEEP_S:-400} python3 -m batchlfd.bench_rollouts --device cuda:0 --worlds $w --sweep --frames ${FRAMES:-20} \
        > "$OUT/sweep_$w.json" 2> "$OUT/sweep_$w.err"
      echo "sweep $w rc $?"; grep '"part"' "$OUT/sweep_$w.err"
    done ;;
  roll)
    graph=""; [ "${GRAPH:-1}" = 0 ] && graph="--no-graph"
    timeout ${ROLL_S:-540} python3 -m batchlfd.bench_rollouts --device cuda:0 --worlds ${WORLDS:-1024} $graph \
      --preset ${PRESET:-default} --modes ${MODES:-open-loop,error-handling} > "$OUT/roll.json" 2> "$OUT/roll.err"
    echo "rollouts rc $?"
    grep -v -i "linesearch\|warn_overflow" "$OUT/roll.err" | tail -n 12 ;;
esac
