"""The solver's load per physics step in the step sweep's PICK against whole goal3 rollouts.

mujoco-warp (the GPU solver) on Warp's CPU device, WORLDS worlds, 4 ms step. After every
frame (5 physics steps of 4 ms) it reads mujoco-warp's per-world constraint rows (`nefc`), the contacts (`nacon`, all worlds)
and the main solver's iterations in the frame's last step (`solver_niter`), with the bench's `SolverLoad`. Two workloads:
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

from batchlfd.bench_rollouts import SolverLoad, _learned, _warm_up
from batchlfd.sim.perturbations import PerturbationSpec
from batchlfd.sim.worlds import ArmWorlds, SimConfig
from batchlfd.stats import run_goal

worlds = int(sys.argv[1]) if len(sys.argv) > 1 else 4
frames = int(sys.argv[2]) if len(sys.argv) > 2 else 20
sc, schemas, planner = _learned("pyperplan")
sim = ArmWorlds(sc.edges_m, worlds, device="cpu", config=SimConfig.with_step(0.004), solver="mujoco_warp")
load = SolverLoad(sim)
plain_frame = sim._frame


def sampled_frame():
    plain_frame()
    load.sample()


def summary(name: str) -> dict:
    return {"workload": name, "worlds": worlds} | load.summary()


_warm_up(sim, sc)
sim._frame = sampled_frame
for _ in range(frames):
    sim.run(sim.config.substeps, until="steps")
print(json.dumps(summary(f"PICK, first {frames} frames (the step sweep)")), flush=True)
load = SolverLoad(sim)
t = time.perf_counter()
spec = PerturbationSpec.parse(sc.perturbation_presets["default"])
res = run_goal(sc, "goal3", schemas, worlds, spec, 0, "cpu", 5, planner, sim_worlds=sim, modes=("error-handling",))
row = summary("goal3 rollouts, error handling, default preset")
m = res["error-handling"]
print(json.dumps(row | {"outcomes": [log.outcome for log in m.logs], "physics_steps": m.world_steps // worlds,
                        "wall_s": round(time.perf_counter() - t, 1)}), flush=True)  # fmt: skip
