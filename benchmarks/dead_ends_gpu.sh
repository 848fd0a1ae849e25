#!/usr/bin/env bash
# The GPU rows of BENCHMARKS.md, "Dead ends": error-handling success on goal1-3 before and
# after `refine`, in three calls of at most ten minutes on one machine (the results stay in
# $DE_DIR between them; each call packs them into $OUT, or ./de-out without it).
#   bash benchmarks/dead_ends_gpu.sh before   # default preset, demonstrated domain
#   bash benchmarks/dead_ends_gpu.sh refine   # refine on its dead ends, then the default preset again
#   bash benchmarks/dead_ends_gpu.sh harsh    # the harsh preset, before and after
#   bash benchmarks/dead_ends_gpu.sh harsh-after  # the harsh preset after only ($DE_DIR/refined)
# W (default 8192) rollouts per goal and preset; GOALS (default goal1,goal2,goal3); DEVICE
# (default cuda:0).
set -uo pipefail
dir=${DE_DIR:-/root/de}
out=${OUT:-./de-out}
mkdir -p "$dir" "$out"
run() {
  timeout "${LIMIT:-560}" "${PYTHON:-python3}" -m batchlfd.bench.dead_ends --device "${DEVICE:-cuda:0}" \
    --goals "${GOALS:-goal1,goal2,goal3}" --out "$dir" "$@"
}
case "${1:?before, refine, harsh or harsh-after}" in
  before) run --worlds "${W:-8192}" --presets default --stage before ;;
  refine) run --worlds "${W:-8192}" --presets default --stage refine &&
          run --worlds "${W:-8192}" --presets default --stage after ;;
  harsh) run --worlds "$(( ${W:-8192} / 2 ))" --presets harsh --stage before &&
         run --worlds "$(( ${W:-8192} / 2 ))" --presets harsh --stage after ;;
  harsh-after) run --worlds "$(( ${W:-8192} / 2 ))" --presets harsh --stage after ;;
  *) echo "usage: $0 before|refine|harsh|harsh-after" >&2; exit 2 ;;
esac
status=$?
tar -C "$dir" -czf "$out/dead-ends-$1.tgz" . && cp "$dir/summary.json" "$out/summary-$1.json"
exit $status
