#!/usr/bin/env bash
# Every GPU measurement in one command, on the lent machine after `.gpu/install setup`
# (see ../shared/gpu/README.md). Results go to $OUT. WORLDS and ROLL_S tune the rollout part.
set -u
# The installed package maps batchlfd.kernels/tui/scenarios onto top-level folders; with only
# PYTHONPATH there, links give the same layout.
ln -sfn ../kernels batchlfd/kernels
ln -sfn ../tui batchlfd/tui
ln -sfn ../scenarios batchlfd/scenarios
export PYTHONUNBUFFERED=1
nvidia-smi -L | tee "$OUT/gpu.txt"
if [ "${SKIP_PRED:-0}" != 1 ]; then
  timeout 240 python3 -m batchlfd.bench_predicates --device cuda:0 --batches ${PRED_BATCHES:-10000 100000 1000000 4000000} \
    --cubes 4 8 16 --no-python --numpy-max-batch ${NUMPY_MAX:-100000} --repeat 10 --format json > "$OUT/pred.json" 2> "$OUT/pred.err"
  echo "predicates rc $?"
  timeout ${BASE_S:-120} python3 .gpu/baselines/naive_predicates_and_xpbd.py > "$OUT/baseline.txt" 2>&1
  echo "baseline rc $?"
fi
timeout "${ROLL_S:-300}" python3 -m batchlfd.bench_rollouts --device cuda:0 --worlds ${WORLDS:-1024} \
  > "$OUT/roll.txt" 2>&1
echo "rollouts rc $?"
tail -n 15 "$OUT/roll.txt"
