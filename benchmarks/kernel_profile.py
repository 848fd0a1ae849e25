"""Where a rollout step's GPU time goes, kernel by kernel: error-handling goal3 rollouts
(`default` preset) in WORLDS worlds, the step loop in its CUDA graph except every EVERY-th
frame, which runs outside the graph under Warp's CUDA activity timing
(`wp.ScopedTimer(cuda_filter=...)`); after WALL_S seconds of rollouts (the clock starts at
the first graph launch, after compilation), the time by the kernels' origin (mujoco-warp,
Newton, ours, Warp; memsets and copies), then every kernel by total time, with its share,
launches, mean time and origin. On the CPU (no graph, no CUDA activity) it only runs the frames.

Usage (repo root):  python benchmarks/kernel_profile.py WORLDS [DEVICE WALL_S EVERY DT_MS]
Environment: SETS="name=value,..." SimConfig overrides. A timed frame synchronises after
each activity, so its sum is above the graph's frame; the shares are what to read.
"""
import json
import re
import sys
import time
from collections import defaultdict

import warp as wp

from batchlfd.bench.rollouts import _learned, env_overrides, preset_spec
from batchlfd.execute.sim.worlds import ArmWorlds, SimConfig
from batchlfd.execute.stats import run_goal

args = sys.argv[1:] + [None] * 5
worlds = int(args[0])
device = args[1] or "cuda:0"
wall_s = float(args[2] or 120)
every = int(args[3] or 20)
dt_s = float(args[4] or 4.0) / 1e3
sets = env_overrides()
sc, schemas, planner = _learned("pyperplan")
sim = ArmWorlds(sc.edges_m, worlds, device=device, config=SimConfig.with_step(dt_s, **sets))
spec = preset_spec(sc, "default")

kernels = defaultdict(lambda: [0.0, 0])  # name -> [total ms, launches]
frames = {"timed": 0, "all": 0, "timed_wall_ms": 0.0}
flags = wp.TIMING_KERNEL | wp.TIMING_MEMCPY | wp.TIMING_MEMSET
t_start = [None]


class Enough(Exception):
    pass


def profiled_launch(graph) -> None:
    """Stands in for `wp.capture_launch` of the step graph (worlds.py launches nothing else)."""
    frames["all"] += 1
    if t_start[0] is None:
        t_start[0] = time.perf_counter()
    elif time.perf_counter() - t_start[0] > wall_s:
        raise Enough
    if frames["all"] % every:
        graph_launch(graph)
        return
    with wp.ScopedTimer("frame", print=False, synchronize=True, cuda_filter=flags) as timer:
        sim._control_and_physics()
    frames["timed"] += 1
    frames["timed_wall_ms"] += timer.elapsed
    for r in timer.timing_results:
        k = kernels[r.name]
        k[0] += r.elapsed
        k[1] += 1


graph_launch = wp.capture_launch
wp.capture_launch = profiled_launch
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


def origins() -> dict:
    """Each loaded Warp kernel's timing name (its key, made a C name, without the hash) ->
    the package that defines it: mujoco-warp, Newton, ours (kernels/, batchlfd/) or Warp."""
    from warp._src.context import user_modules

    names = {"mujoco_warp": "mujoco-warp", "newton": "Newton", "kernels": "ours",
             "batchlfd": "ours", "warp": "Warp"}  # fmt: skip
    out = {}
    for module in user_modules.values():
        for key, kernel in getattr(module, "kernels", {}).items():
            # a kernel made inside a function has a module of its own: its function's says
            top = (getattr(getattr(kernel, "func", None), "__module__", None) or "?").split(".")[0]
            out[re.sub(r"[^A-Za-z0-9_]", "_", key)] = names.get(top, top)
    return out


def origin_of(name: str, known: dict) -> str:
    if not name.startswith("forward kernel "):
        return name  # memset, memcpy DtoD, ...
    return known.get(re.sub(r"_[0-9a-f]{8}$", "", name.removeprefix("forward kernel ")), "other")


known = origins()
per_frame = max(1, frames["timed"])
groups = defaultdict(lambda: [0.0, 0, 0])  # origin -> [ms, launches, kernels]
for name, (ms, n) in kernels.items():
    g = groups[origin_of(name, known)]
    g[0] += ms
    g[1] += n
    g[2] += 1
print("by origin:")
for origin, (ms, n, count) in sorted(groups.items(), key=lambda kv: -kv[1][0]):
    print(f"{100 * ms / total:6.2f}%  {ms / per_frame:9.3f} ms/frame  {n / per_frame:6.1f} "
          f"launches/frame  {count:4d} kernels  {origin}")
print("by kernel:")
for name, (ms, n) in sorted(kernels.items(), key=lambda kv: -kv[1][0]):
    print(f"{100 * ms / total:6.2f}%  {ms / per_frame:9.3f} ms/frame  "
          f"{n / per_frame:6.1f} launches/frame  {1e3 * ms / n:9.1f} us each  "
          f"{origin_of(name, known):11s}  {name}")
