#!/usr/bin/env bash
# Long GPU parts that outlive one device call (session 10 saw every call of more than about a
# minute taken back; the device README says a process that starts its own session runs on
# until the machine goes back). On the lent machine, after `.gpu2/install setup 3`:
#   . /tmp/gpuenv && bash benchmarks/gpu_bg.sh start PLAN      # or: start NAME=VALUE...
#   . /tmp/gpuenv && bash benchmarks/gpu_bg.sh poll            # every ~20 s: idle release is 30 s
# `start` runs benchmarks/gpu_run.sh detached, once per line of PLAN (each line: NAME=VALUE
# settings for one part, shell-quoted; '#' starts a comment), or once with the given settings, writing to
# /tmp/res, from a copy of the tree in /tmp/repo. `poll` prints the log's tail and the latest result rows, and packs /tmp/res into
# $OUT/res.tgz (at most 8 files come back from a call, so one archive carries them all).
set -u
res=/tmp/res
case "${1:-poll}" in
  start)
    shift
    mkdir -p "$res"
    if [ $# -eq 1 ] && [ -f "$1" ]; then
      cp "$1" "$res/plan.txt"
    else
      echo "$*" > "$res/plan.txt"
    fi
    # Each call re-sends the working tree and drops what it does not know (the batchlfd/kernels
    # links of gpu_run.sh among them): a kernel built lazily then finds no source file (session
    # 11). The job runs from its own copy of the tree.
    # Kernels compiled for sm_90 on the CPU machine (benchmarks/cuda_cache.py), if carried.
    if [ -f .gpu2/cache.tar.xz ]; then
      kc="$HOME/.cache/warp/$(python3 -c 'import warp.config as c; print(c.version)')"
      mkdir -p "$kc" && tar xJf .gpu2/cache.tar.xz -C "$kc" && echo "kernel cache: $(ls "$kc" | wc -l) modules in $kc"
    fi
    rm -rf /tmp/repo && mkdir -p /tmp/repo
    tar -c --exclude=./.git --exclude='./.gpu2/part.*' --exclude=./.gpu2/cache.tar.xz . | tar -x -C /tmp/repo
    cd /tmp/repo
    export PYTHONPATH="/tmp/site:/tmp/repo"
    setsid nohup bash -c '
      grep -v "^\s*\(#\|$\)" "$0/plan.txt" | while read -r line; do
        echo "== $(date +%T) $line"
        eval "env OUT=\"\$0\" $line bash benchmarks/gpu_run.sh" < /dev/null
        echo "== $(date +%T) done rc $?"
      done
      echo "== plan finished"' "$res" > "$res/job.log" 2>&1 < /dev/null &
    echo "started pid $!" ;;
  poll)
    tail -n 8 "$res/job.log" 2>/dev/null
    grep -h '"part"' "$res"/*.err 2>/dev/null | tail -n 3 | cut -c1-400
    tar czf "${OUT:?}/res.tgz" -C /tmp res 2>/dev/null
    if grep -q "plan finished" "$res/job.log" 2>/dev/null; then echo finished; else echo running; fi ;;
  *) echo "usage: gpu_bg.sh start PLAN | start NAME=VALUE... | poll" >&2; exit 2 ;;
esac
