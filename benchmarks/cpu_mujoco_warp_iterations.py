"""Does halving mujoco-warp's solver and line-search iterations change goal3 outcomes?
mujoco-warp (the GPU solver) on Warp's CPU device, 4 worlds, 4 ms step, seed 0, both modes.

Usage (repo root): python benchmarks/cpu_mujoco_warp_iterations.py ITERATIONS LS_ITERATIONS PRESET [NOSLIP]
(NOSLIP: the no-slip pass's iterations, default SimConfig's)
"""
import json
import sys
import time

from batchlfd.bench_rollouts import _learned
from batchlfd.sim.perturbations import PerturbationSpec
from batchlfd.sim.worlds import ArmWorlds, SimConfig
from batchlfd.stats import run_goal

iters, ls_iters, preset = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
noslip = int(sys.argv[4]) if len(sys.argv) > 4 else SimConfig().noslip_iterations
sc, schemas, planner = _learned("pyperplan")
config = SimConfig.with_step(0.004, solver_iterations=iters, solver_ls_iterations=ls_iters, noslip_iterations=noslip)
sim = ArmWorlds(sc.edges_m, 4, device="cpu", config=config, solver="mujoco_warp")
spec = PerturbationSpec.parse(sc.perturbation_presets[preset] if preset != "none" else "")
t = time.perf_counter()
res = run_goal(sc, "goal3", schemas, 4, spec, 0, "cpu", 5, planner, sim_worlds=sim)
for mode, m in res.items():
    print(json.dumps({"solver": "mujoco_warp (Warp CPU device)", "iterations": iters, "ls_iterations": ls_iters, "noslip_iterations": sim.noslip_iterations,
                      "preset": preset, "mode": mode, "outcomes": [log.outcome for log in m.logs],
                      "actions": [log.actions for log in m.logs], "wall_s": m.wall_s}))
print(json.dumps({"total_s": time.perf_counter() - t}))
