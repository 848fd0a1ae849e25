#!/usr/bin/env bash
# Long GPU parts that outlive one device call (session 10 saw every call of more than about a
# minute taken back). On the lent machine, after `.gpu2/install setup 3`:
#   . /tmp/gpuenv && bash benchmarks/gpu_bg.sh start PART=roll WORLDS=4096 RPW=4 DT_MS=4
#   . /tmp/gpuenv && bash benchmarks/gpu_bg.sh poll     # every ~20 s: idle release is 30 s
# `start` runs benchmarks/gpu_run.sh detached with the given settings, writing to /tmp/res;
# `poll` prints the log's tail and the latest result rows, and copies /tmp/res to $OUT.
# Whether a detached job survives between calls has not been tried yet.
set -u
res=/tmp/res
case "${1:-poll}" in
  start)
    shift
    mkdir -p "$res"
    setsid nohup env OUT="$res" "$@" bash benchmarks/gpu_run.sh > "$res/job.log" 2>&1 < /dev/null &
    echo "started pid $!" ;;
  poll)
    tail -n 6 "$res/job.log" 2>/dev/null
    grep -h '"part"' "$res"/*.err 2>/dev/null | tail -n 3 | cut -c1-400
    cp "$res"/* "${OUT:?}"/ 2>/dev/null
    if pgrep -f benchmarks/gpu_run.sh > /dev/null; then echo running; else echo finished; fi ;;
  *) echo "usage: gpu_bg.sh start NAME=VALUE... | poll" >&2; exit 2 ;;
esac
