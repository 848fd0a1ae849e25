"""The solver's load per physics step in the step sweep's PICK against whole goal3 rollouts.

mujoco-warp (the GPU solver) on Warp's CPU device, WORLDS worlds, 4 ms step. After every
frame (10 physics steps) it reads mujoco-warp's per-world constraint rows (`nefc`), the contacts (`nacon`, all worlds)
and the main solver's iterations in the frame's last step (`solver_niter`). Two workloads:
the first FRAMES frames of a PICK in every world, as `bench rollouts --sweep` times them, and
whole goal3 rollouts with error handling and the `default` preset, as `bench rollouts` times
them. The counts do not depend on the device; their cost does. (On CUDA, mujoco-warp repeats
its solver iteration inside a graph while any world is still solving, so a batch pays its
slowest world's iteration count every step.)

Usage (repo root): python benchmarks/constraint_load.py [WORLDS] [FRAMES]
"""
import json
import sys
import time

import numpy as np

from batchlfd.bench_rollouts import _learned, _warm_up
from batchlfd.sim.perturbations import PerturbationSpec
from batchlfd.sim.worlds import ArmWorlds, SimConfig
from batchlfd.stats import run_goal

worlds = int(sys.argv[1]) if len(sys.argv) > 1 else 4
frames = int(sys.argv[2]) if len(sys.argv) > 2 else 20
sc, schemas, planner = _learned("pyperplan")
sim = ArmWorlds(sc.edges_m, worlds, device="cpu", config=SimConfig.with_step(0.004), solver="mujoco_warp")
data = sim.solver.mjw_data
samples: list[tuple[np.ndarray, int, np.ndarray]] = []
plain_frame = sim._frame


def sampled_frame():
    plain_frame()
    samples.append((data.nefc.numpy().copy(), int(data.nacon.numpy()[0]), data.solver_niter.numpy().copy()))


def summary(name: str) -> dict:
    nefc = np.stack([s[0] for s in samples])
    niter = np.stack([s[2] for s in samples])
    nacon = np.array([s[1] for s in samples])
    return {
        "workload": name, "worlds": worlds, "frames_sampled": len(samples),
        "nefc_mean": float(nefc.mean()), "nefc_max": int(nefc.max()),
        "contacts_per_world_mean": float(nacon.mean() / worlds), "contacts_per_world_max": float(nacon.max() / worlds),
        "solver_iterations_mean": float(niter.mean()), "solver_iterations_worst_world_mean": float(niter.max(axis=1).mean()),
        "solver_iterations_max": int(niter.max()),
        # per world and frame: how often the main solver took k iterations
        "solver_iterations_histogram": {int(k): int(c) for k, c in zip(*np.unique(niter, return_counts=True), strict=True)},
    }  # fmt: skip


sim._frame = sampled_frame
_warm_up(sim, sc)
samples.clear()
for _ in range(frames):
    sim.run(sim.config.substeps, until="steps")
print(json.dumps(summary(f"PICK, first {frames} frames (the step sweep)")), flush=True)
samples.clear()
t = time.perf_counter()
spec = PerturbationSpec.parse(sc.perturbation_presets["default"])
res = run_goal(sc, "goal3", schemas, worlds, spec, 0, "cpu", 5, planner, sim_worlds=sim, modes=("error-handling",))
row = summary("goal3 rollouts, error handling, default preset")
m = res["error-handling"]
print(json.dumps(row | {"outcomes": [log.outcome for log in m.logs], "physics_steps": m.world_steps // worlds,
                        "wall_s": round(time.perf_counter() - t, 1)}), flush=True)  # fmt: skip
