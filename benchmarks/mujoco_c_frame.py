"""A control frame on MuJoCo C, two ways, in one process: every substep through
SolverMuJoCo.step (`substeps_on_mujoco_data=False`), and the later substeps on MuJoCo's own
data (the default). WORLDS worlds each PICK a cube for FRAMES frames (4 ms step, 5 substeps a
frame, IK and phase kernels included); prints the machine, ms a frame for each, and how far
apart the cubes and the hand end (m).

Usage (repo root):  python benchmarks/mujoco_c_frame.py [WORLDS FRAMES REPEATS]
"""

import json
import sys
import time
import warnings

import numpy as np

from batchlfd.bench.predicates import machine_description
from batchlfd.execute.sim import ArmWorlds, SkillKind
from batchlfd.execute.sim.worlds import SimConfig

warnings.filterwarnings("ignore", message="MuJoCo dependency version mismatch")
args = [int(a) for a in sys.argv[1:]] + [16, 100, 3][len(sys.argv) - 1:]
worlds, frames, repeats = args[:3]


def run(on_data: bool) -> tuple[float, object]:
    sim = ArmWorlds(np.full(4, 0.05), worlds, device="cpu", solver="mujoco_cpu",
                    config=SimConfig.with_step(0.004, substeps_on_mujoco_data=on_data))  # fmt: skip
    sim.command(np.full(worlds, int(SkillKind.PICK)), np.arange(worlds) % 4,
                np.zeros(worlds, np.int32), np.zeros((worlds, 2)))  # fmt: skip
    sim.run(sim.config.substeps, until="steps")  # compiled, first frame
    t0 = time.perf_counter()
    for _ in range(frames):
        sim.run(sim.config.substeps, until="steps")
    return 1e3 * (time.perf_counter() - t0) / frames, sim.observe()


times = {True: [], False: []}
last = {}
for _ in range(repeats):
    for on_data in (False, True):
        ms, obs = run(on_data)
        times[on_data].append(ms)
        last[on_data] = obs
print(json.dumps({
    "machine": machine_description("cpu"), "worlds": worlds, "frames": frames, "repeats": repeats,
    "ms_a_frame_every_substep_through_solver": round(min(times[False]), 2),
    "ms_a_frame_substeps_on_mujoco_data": round(min(times[True]), 2),
    "speedup": round(min(times[False]) / min(times[True]), 2),
    "cube_pos_max_diff_m": float(np.abs(last[True].cube_pos_m - last[False].cube_pos_m).max()),
    "hand_pos_max_diff_m": float(np.abs(last[True].hand_pos_m - last[False].hand_pos_m).max()),
}))
