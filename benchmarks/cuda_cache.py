"""Compile, on a CPU machine, the CUDA (sm_90: H100, H200) kernels a GPU rollout run will load,
so that a fresh GPU machine finds them in Warp's kernel cache instead of spending its first
minutes compiling (on a fresh H100 a first 4,096-world build and warm-up took 74 + 153 s
without it, a few seconds once cached).

Warp's NVRTC compiles for a CUDA architecture without a driver or GPU. This script runs the
rollout workload on Warp's CPU device with the GPU solver (mujoco-warp), and every time a
kernel launch loads a module variant it has not seen, it also compiles that module for sm_90
with the block size a CUDA launch would use (the launch's own, else the module's default).
Kernels that take another code path or block size on CUDA are not covered; the GPU compiles
those as before. The module hashes do not depend on the device, so the GPU's Warp (same
version, same sources) looks up the same file names.

Usage (repo root): [CUDA_CACHE_DIR=DIR] python benchmarks/cuda_cache.py OUT.tar.xz
(with CUDA_CACHE_DIR, that kernel cache is used and kept, so a second run is quick)
On the GPU machine: mkdir -p ~/.cache/warp/VERSION && tar xJf OUT.tar.xz -C ~/.cache/warp/VERSION
(VERSION is Warp's, printed by the script).
"""

import os
import shutil
import sys
import tarfile
import tempfile
import time

import warp as wp

ARCH = 90  # H100 / H200
keep = "CUDA_CACHE_DIR" in os.environ
wp.config.kernel_cache_dir = os.environ.get("CUDA_CACHE_DIR") or tempfile.mkdtemp(prefix="cuda-cache-")
wp.config.quiet = True
wp.init()
cache_dir = wp.config.kernel_cache_dir  # Warp adds its version to the path

from warp._src import context  # noqa: E402  (after the cache directory is set)

compiled: set[tuple[str, int]] = set()
failed: list[str] = []
plain_launch = context.launch


plain_launch_tiled = context.launch_tiled
tiled_block: list = []  # the block_dim a launch_tiled asked for, while it runs


def launch_tiled(kernel, *args, **kwargs):
    # On the CPU launch_tiled resolves block_dim to 1 before it calls launch; CUDA keeps the
    # one asked for (default 256). A tile kernel built for sm_90 with 1 thread fails (its
    # libmathdx LTO, e.g. mujoco-warp's Cholesky solves) or is not the variant the GPU loads.
    tiled_block.append(kwargs.get("block_dim"))
    try:
        return plain_launch_tiled(kernel, *args, **kwargs)
    finally:
        tiled_block.pop()


def launch(kernel, *args, block_dim=None, **kwargs):
    out = plain_launch(kernel, *args, block_dim=block_dim, **kwargs)
    module = kernel.module
    if tiled_block:
        asked = tiled_block[-1]
        cuda_block = asked if asked and asked > 0 else 256
    else:
        cuda_block = block_dim if block_dim and block_dim > 0 else module.options["block_dim"]
    key = (module.get_module_identifier(cuda_block), cuda_block)
    if key not in compiled:
        compiled.add(key)
        try:
            options = module.resolve_options(wp.config, block_dim=cuda_block)
            module._compile(None, output_arch=ARCH, use_ptx=False, options=options)
        except Exception as exc:  # reported below; the GPU compiles it then
            lines = str(exc).strip().splitlines() or [""]
            failed.append(f"{module.name}: {type(exc).__name__}: {lines[0][:160]} ... {lines[-1][:200]}")
    return out


context.launch = launch
wp.launch = launch
context.launch_tiled = launch_tiled
wp.launch_tiled = launch_tiled

import numpy as np  # noqa: E402

from batchlfd.bench.rollouts import SolverLoad, _goal_still_holds, _learned  # noqa: E402
from batchlfd.execute.sim.perturbations import PerturbationSpec  # noqa: E402
from batchlfd.execute.sim.worlds import ArmWorlds, SimConfig  # noqa: E402
from batchlfd.execute.stats import run_goal, start_poses, warm_up  # noqa: E402

out_path = sys.argv[1] if len(sys.argv) > 1 else "cuda_cache.tar.xz"
t0 = time.perf_counter()
scenario, schemas, planner = _learned("pyperplan")
sim = ArmWorlds(scenario.edges_m, 2, device="cpu", config=SimConfig.with_step(0.004), solver="mujoco_warp")
warm_up(sim, scenario, monitor=True)
spec = PerturbationSpec.parse(scenario.perturbation_presets["default"])
with SolverLoad(sim):
    # Two rollouts in two worlds' slots each: refills (reset_worlds) happen too.
    res = run_goal(scenario, "goal3", schemas, 4, spec, 0, "cpu", 5, planner, sim_worlds=sim,
                   modes=("error-handling",), batch=2)  # fmt: skip
print("rollouts:", [log.outcome for log in res["error-handling"].logs], flush=True)
_goal_still_holds(sim, scenario, "goal3", res["error-handling"], 0.1)
sim.profile_frame(1)
pos, quat = start_poses(scenario, 2, 0.0, 0)
sim.reset_worlds(np.array([1]), pos[1:], quat[1:])

version = wp.config.version
n = 0
with tarfile.open(out_path, "w:xz") as tar:
    for name in sorted(os.listdir(cache_dir)):
        files = os.listdir(os.path.join(cache_dir, name))
        if any(f.endswith(f".sm{ARCH}.cubin") for f in files):
            keep = [f for f in files if f.endswith((f".sm{ARCH}.cubin", ".meta"))]
            for f in keep:
                tar.add(os.path.join(cache_dir, name, f), arcname=f"{name}/{f}")
            n += 1
print(f"Warp {version}: {len(compiled)} module variants seen, {n} compiled for sm_{ARCH} into {out_path} "
      f"({os.path.getsize(out_path) / 2**20:.1f} MiB) in {time.perf_counter() - t0:.0f} s", flush=True)  # fmt: skip
for line in failed:
    print("not compiled:", line, flush=True)
if not keep:
    shutil.rmtree(cache_dir)
