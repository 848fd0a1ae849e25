#!/usr/bin/env bash
# GPU measurements on the lent machine after `.gpu/install setup` or `.gpu2/install setup 3`
# (scripts/gpu_bundle.sh; see ../shared/gpu/README.md).
# PART selects what runs, so each call stays inside the device's 10-minute limit:
#   pred   predicate kernels (every method of bench_predicates) + the naive baseline
#   sweep  step throughput for SWEEP_WORLDS and each of VARIANTS ("DT_MS:name=value,..."),
#          CUDA graph only unless BOTH=1, with the frame split
#   roll   full goal3 rollouts: WORLDS, PRESET (default|none), MODES, GRAPH (1|0), DT_MS,
#          RPW (rollouts per world: > 1 refills stopped worlds), SETS ("name=value,..."),
#          JITTER (per-world random xy shift of the start towers, m), HOLD_S (5: seconds the
#          worlds stand afterwards before the goal is checked again; 0 none)
#   profile  benchmarks/kernel_profile.py: WORLDS error-handling goal3 rollouts without a graph,
#          every EVERY-th frame's CUDA activity timed, for PROF_S seconds; kernels by time
#   arm    the shared bare arm + 4 cubes mujoco-warp baseline at ARM_WORLDS
#   failures  benchmarks/ol_failures.py: WORLDS goal3 rollouts in MODE (error-handling) with
#          PRESET (default), then the failed worlds (PER_KIND of each kind) and their states
# Results go to $OUT, each file name ending in TAG.
# Plan learned the hard way: the first mujoco-warp use compiles for about 3 minutes, and a
# machine can be taken back mid-call. Compile in a short first call (PART=sweep with one small
# variant), then run rollouts with ROLL_S well inside the call; `bench_rollouts` prints a
# progress row every 15 s, so a run cut short still leaves its rate in roll$TAG.err.
# Calls of more than about a minute were taken back again and again (session 10): run long
# parts detached with benchmarks/gpu_bg.sh and fetch them with short calls.
set -u
# The installed package maps batchlfd.kernels/tui/scenarios onto top-level folders; with only
# PYTHONPATH there, links give the same layout.
ln -sfn ../kernels batchlfd/kernels
ln -sfn ../tui batchlfd/tui
ln -sfn ../scenarios batchlfd/scenarios
export PYTHONUNBUFFERED=1
nvidia-smi -L | tee "$OUT/gpu.txt"
tag=${TAG:-}
sets_args() { local IFS=,; for kv in $1; do [ -n "$kv" ] && printf -- '--set %s ' "$kv"; done; }
case "${PART:-pred}" in
  pred)
    timeout ${PRED_S:-300} python3 -m batchlfd.bench_predicates --device cuda:0 --batches ${PRED_BATCHES:-10000 100000 1000000 4000000} \
      --cubes ${PRED_CUBES:-4 8 16} --no-python --numpy-max-batch ${NUMPY_MAX:-100000} --repeat 10 --format json > "$OUT/pred$tag.json" 2> "$OUT/pred$tag.err"
    echo "predicates rc $?"
    timeout ${BASE_S:-90} python3 .gpu/baselines/naive_predicates_and_xpbd.py 16384 > "$OUT/baseline$tag.txt" 2>&1
    echo "baseline rc $?"
    grep preds "$OUT/baseline$tag.txt" ;;
  sweep)
    both="--graph-only"; [ "${BOTH:-0}" = 1 ] && both=""
    for w in ${SWEEP_WORLDS:-4096}; do
      for v in ${VARIANTS:-2:}; do
        dt=${v%%:*}; sets=$(sets_args "${v#*:}"); name="sweep_${w}_$(echo "$v" | sed 's/:/_/g; s/=/-/g; s/,/+/g')$tag"
        timeout ${SWEEP_S:-300} python3 -m batchlfd.bench_rollouts --device cuda:0 --worlds $w --sweep $both \
          --frames ${FRAMES:-20} --dt-ms $dt $sets > "$OUT/$name.json" 2> "$OUT/$name.err"
        echo "sweep $w $v rc $?"; grep '"part"' "$OUT/$name.err"
      done
    done ;;
  roll)
    graph=""; [ "${GRAPH:-1}" = 0 ] && graph="--no-graph"
    timeout ${ROLL_S:-540} python3 -m batchlfd.bench_rollouts --device cuda:0 --worlds ${WORLDS:-1024} $graph \
      --preset ${PRESET:-default} --modes ${MODES:-open-loop,error-handling} --dt-ms ${DT_MS:-2} \
      --rollouts-per-world ${RPW:-1} --start-jitter-m ${JITTER:-0} --hold-s ${HOLD_S:-5} $(sets_args "${SETS:-}") > "$OUT/roll$tag.json" 2> "$OUT/roll$tag.err"
    echo "rollouts rc $?"
    grep -v -i "linesearch\|warn_overflow" "$OUT/roll$tag.err" | tail -n 12 ;;
  failures)
    PER_KIND=${PER_KIND:-8} timeout ${FAIL_S:-300} python3 benchmarks/ol_failures.py ${WORLDS:-2048} ${SEED:-0} ${JITTER:-0} auto \
      ${DT_MS:-4} cuda:0 ${MODE:-error-handling} ${PRESET:-default} > "$OUT/failures$tag.txt" 2> "$OUT/failures$tag.err"
    echo "failures rc $?"; tail -n 2 "$OUT/failures$tag.txt" | cut -c1-600 ;;
  profile)
    SETS=${SETS:-} timeout $(( ${PROF_S:-90} + 240 )) python3 benchmarks/kernel_profile.py ${WORLDS:-16384} cuda:0 \
      ${PROF_S:-90} ${EVERY:-10} ${DT_MS:-4} > "$OUT/profile$tag.txt" 2> "$OUT/profile$tag.err"
    echo "profile rc $?"; head -n 12 "$OUT/profile$tag.txt" | cut -c1-300 ;;
  arm)
    timeout ${ARM_S:-200} python3 .gpu/baselines/arm_mujoco_warp.py ${ARM_WORLDS:-16384} > "$OUT/arm$tag.txt" 2>&1
    echo "arm baseline rc $?"; grep -v -i "linesearch\|warn_overflow" "$OUT/arm$tag.txt" | tail -n 6 ;;
esac
