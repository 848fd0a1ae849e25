"""How far a four-cube tower at rest creeps (the check of tests/test_sim.py: 4 ms step, 1 s to
settle, then 4 s) for each no-slip pass and main-solver iteration count, 2 worlds on the CPU.

Usage (repo root): python benchmarks/creep_noslip.py mujoco_cpu|mujoco_warp NOSLIP,ITERATIONS ...
"""
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_sim import EDGE_M, tower_drift_m

from batchlfd.sim.worlds import ArmWorlds, SimConfig

solver = sys.argv[1]
for spec in sys.argv[2:]:
    noslip, iterations = (int(x) for x in spec.split(","))
    config = SimConfig.with_step(
        0.004, noslip_iterations=noslip, solver_iterations=iterations, solver_ls_iterations=iterations
    )
    worlds = ArmWorlds(np.full(4, EDGE_M), 2, device="cpu", config=config, solver=solver)
    t = time.perf_counter()
    drift = tower_drift_m(worlds)
    print(json.dumps({"solver": solver, "noslip": noslip, "iterations": iterations,
                      "drift_mm": round(drift * 1e3, 4), "s": round(time.perf_counter() - t, 1)}), flush=True)  # fmt: skip
