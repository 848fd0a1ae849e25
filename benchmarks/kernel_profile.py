"""Where a rollout step's GPU time goes, kernel by kernel: error-handling goal3 rollouts
(`default` preset) in WORLDS worlds without a CUDA graph, every EVERY-th frame timed with
Warp's CUDA activity timing (`wp.ScopedTimer(cuda_filter=...)`), until WALL_S seconds of
rollouts after the first two frames (compilation); then the kernels by total time, with their share, launches and mean time.

Usage (repo root):  python benchmarks/kernel_profile.py WORLDS [DEVICE WALL_S EVERY DT_MS]
Environment: SETS="name=value,..." SimConfig overrides. Timed frames synchronise after each
activity, so their sum is above a graph's frame; the shares are what to read.
"""
import json
import os
import sys
import time
from collections import defaultdict

import warp as wp

from batchlfd.bench_rollouts import _learned, sim_overrides
from batchlfd.sim.perturbations import PerturbationSpec
from batchlfd.sim.worlds import ArmWorlds, SimConfig
from batchlfd.stats import run_goal

args = sys.argv[1:] + [None] * 5
worlds = int(args[0])
device = args[1] or "cuda:0"
wall_s = float(args[2] or 120)
every = int(args[3] or 20)
dt_s = float(args[4] or 4.0) / 1e3
sets = sim_overrides([kv for kv in os.environ.get("SETS", "").split(",") if kv])
sc, schemas, planner = _learned("pyperplan")
sim = ArmWorlds(sc.edges_m, worlds, device=device,
                config=SimConfig.with_step(dt_s, cuda_graph=False, **sets))
spec = PerturbationSpec.parse(sc.perturbation_presets["default"])

kernels = defaultdict(lambda: [0.0, 0])  # name -> [total ms, launches]
frames = {"timed": 0, "all": 0, "timed_wall_ms": 0.0}
plain = sim._control_and_physics
flags = wp.TIMING_KERNEL | wp.TIMING_MEMCPY | wp.TIMING_MEMSET
t_start = [None]


class Enough(Exception):
    pass


def profiled() -> None:
    frames["all"] += 1
    if frames["all"] <= 2:  # the first frames compile the kernels: not timed, not counted
        plain()
        t_start[0] = time.perf_counter()
        return
    if time.perf_counter() - t_start[0] > wall_s:
        raise Enough
    if frames["all"] % every:
        plain()
        return
    with wp.ScopedTimer("frame", print=False, synchronize=True, cuda_filter=flags) as timer:
        plain()
    frames["timed"] += 1
    frames["timed_wall_ms"] += timer.elapsed
    for r in timer.timing_results:
        k = kernels[r.name]
        k[0] += r.elapsed
        k[1] += 1


sim._control_and_physics = profiled
t0 = time.perf_counter()
try:
    res = run_goal(sc, "goal3", schemas, worlds, spec, 0, device, 5, planner, sim_worlds=sim,
                   modes=("error-handling",))
    m = res["error-handling"]
    outcome = {"successes": m.successes, "of": m.worlds, "failures": m.failures}
except Enough:
    outcome = f"stopped after {wall_s:g} s"
total = sum(v[0] for v in kernels.values())
print(json.dumps({"worlds": worlds, "device": device, "gpu": wp.get_device(device).name,
                  "dt_ms": dt_s * 1e3, "sets": sets, "frames": frames["all"],
                  "timed_frames": frames["timed"], "steps": sim.step_count,
                  "timed_frame_wall_ms": round(frames["timed_wall_ms"] / max(1, frames["timed"]), 2),
                  "activity_ms_per_timed_frame": round(total / max(1, frames["timed"]), 2),
                  "wall_s": round(time.perf_counter() - t0, 1), "outcome": outcome}))
for name, (ms, n) in sorted(kernels.items(), key=lambda kv: -kv[1][0])[:40]:
    print(f"{100 * ms / total:6.2f}%  {ms / max(1, frames['timed']):9.3f} ms/frame  "
          f"{n / max(1, frames['timed']):6.1f} launches/frame  {1e3 * ms / n:9.1f} us each  {name}")
