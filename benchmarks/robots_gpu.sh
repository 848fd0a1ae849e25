#!/usr/bin/env bash
# The GPU rows of BENCHMARKS.md, "Robots": the step time of each robot against the bare-arm
# probe on the same card, and goal3 error-handling success and rollouts/min per robot, with
# the hand-built arm of the code before robot descriptions (an archive of commit 55b09be
# unpacked in $OLD, default .oldarm, with its package layout linked) beside them.
#   PROBE=.../arm_mujoco_warp.py bash benchmarks/robots_gpu.sh steps   # probe + a PICK's step, every robot
#   bash benchmarks/robots_gpu.sh rollouts ROBOT...   # goal3, error handling; 'old' = hand-built
# W (default 16384) worlds; DEVICE (default cuda:0). Rows go to $OUT (default ./robots-out).
set -uo pipefail
out=${OUT:-./robots-out}
old=${OLD:-.oldarm}
w=${W:-16384}
dev=${DEVICE:-cuda:0}
py=${PYTHON:-python3}
mkdir -p "$out"
# The old tree importable from its root with its installed layout (the subpackages that
# pyproject.toml maps onto other folders linked into place).
[ -d "$old" ] && "$py" - "$old" <<'PY'
import os, sys, pathlib, tomllib
root = pathlib.Path(sys.argv[1]).resolve()
cfg = tomllib.loads((root / "pyproject.toml").read_text())
for pkg, d in cfg["tool"]["setuptools"]["package-dir"].items():
    link = root.joinpath(*pkg.split("."))
    if link.resolve() != (root / d).resolve() and not link.is_symlink():
        link.symlink_to(os.path.relpath(root / d, link.parent))
PY
bench() {  # bench NAME ROBOT ARGS...: one bench rollouts run, its JSON in $out/NAME.json
  local name=$1 robot=$2; shift 2
  if [ "$robot" = old ]; then
    (cd "$old" && PYTHONPATH="$PWD:${PYTHONPATH:-}" timeout "${LIMIT:-560}" "$py" -m batchlfd.bench.rollouts \
      --device "$dev" --dt-ms 4 "$@") > "$out/$name.json" 2> "$out/$name.log"
  else
    timeout "${LIMIT:-560}" "$py" -m batchlfd.bench.rollouts --device "$dev" --dt-ms 4 --robot "$robot" "$@" \
      > "$out/$name.json" 2> "$out/$name.log"
  fi
  echo "$name: exit $? $(tail -c 300 "$out/$name.log" | tr '\n' ' ')"
}
case "${1:?steps or rollouts}" in
  steps)
    nvidia-smi --query-gpu=name --format=csv,noheader | tee "$out/gpu.txt"
    timeout 300 "$py" "${PROBE:?PROBE=the bare-arm probe arm_mujoco_warp.py}" "$w" > "$out/probe.txt" 2>&1
    tail -5 "$out/probe.txt"
    for r in a0509 old panda; do
      bench "steps-$r" "$r" --worlds "$w" --sweep --graph-only --frames ${FRAMES:-20}
    done ;;
  rollouts)
    shift
    for r in "$@"; do
      bench "goal3-$r" "$r" --worlds "$w" --goal goal3 --modes error-handling --hold-s 0
    done ;;
  *) echo "usage: $0 steps | rollouts ROBOT..." >&2; exit 2 ;;
esac
