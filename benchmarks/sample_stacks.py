"""Where a long Python run spends its time: run a module as ``python -m MODULE ARGS`` with
the main thread's stack sampled every PERIOD seconds; after LIMIT seconds (or when the
module ends) print, to stderr, the share of samples in which each function was innermost
(self) and anywhere on the stack (cumulative). Native code (MuJoCo C, a kernel on Warp's CPU
device) counts for the Python frame that called it. Worker processes are not sampled.

Usage (repo root):  [PERIOD=1] [LIMIT=600] python benchmarks/sample_stacks.py MODULE ARGS...
e.g. LIMIT=720 python benchmarks/sample_stacks.py batchlfd.bench.dead_ends --presets harsh
     --stage refine --out DIR   (DIR holding before-harsh.json)
"""

import collections
import os
import runpy
import sys
import threading
import time
import traceback

period = float(os.environ.get("PERIOD", "1"))
limit = float(os.environ.get("LIMIT", "600"))
main = threading.main_thread().ident
cumulative: collections.Counter = collections.Counter()
innermost: collections.Counter = collections.Counter()
samples = [0]
t0 = time.time()


def where(frame) -> str:
    path = frame.filename
    path = path.split("site-packages/")[-1] if "site-packages" in path else os.path.relpath(path)
    return f"{path}:{frame.name}"


def report() -> None:
    n = max(1, samples[0])
    lines = [f"== {samples[0]} samples over {time.time() - t0:.0f} s", "-- self"]
    lines += [f"{100 * v / n:5.1f}%  {k}" for k, v in innermost.most_common(25)]
    lines += ["-- cumulative"] + [f"{100 * v / n:5.1f}%  {k}" for k, v in cumulative.most_common(60)]
    print("\n".join(lines), file=sys.stderr, flush=True)


def sample() -> None:
    while True:
        time.sleep(period)
        frame = sys._current_frames().get(main)
        if frame is None:
            continue
        stack = [where(f) for f in traceback.extract_stack(frame)]
        samples[0] += 1
        cumulative.update(set(stack))
        innermost[stack[-1]] += 1
        if time.time() - t0 > limit:
            report()
            os._exit(0)


threading.Thread(target=sample, daemon=True).start()
module = sys.argv[1]
sys.argv = [module, *sys.argv[2:]]
try:
    runpy.run_module(module, run_name="__main__", alter_sys=True)
finally:
    report()
