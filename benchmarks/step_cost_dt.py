"""mujoco-warp physics-step cost at two step sizes, same worlds, same skill (PICK, then lift).

Usage (repo root): python benchmarks/step_cost_dt.py DEVICE WORLDS FRAMES
Times `ArmWorlds.profile_frame` (no CUDA graph, a sync around each part) over FRAMES control
frames from the start of a PICK, at 2 and 4 ms; prints ms per physics step and per frame.
"""
import sys

import numpy as np
import warp as wp

from batchlfd.bench_predicates import machine_description
from batchlfd.sim import ArmWorlds, SkillKind
from batchlfd.sim.worlds import SimConfig

device, w, frames = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
wp.init()
print("machine:", machine_description(device), flush=True)
for dt_ms in (2.0, 4.0):
    config = SimConfig.with_step(dt_ms / 1e3)
    worlds = ArmWorlds(np.full(4, 0.05), w, device=device, config=config, solver="mujoco_warp")
    worlds.command(np.full(w, SkillKind.PICK), np.zeros(w), np.full(w, -1), np.zeros((w, 2)))
    worlds.profile_frame(2)  # compile, first frames
    parts = worlds.profile_frame(frames)
    per_step = parts["physics"] / config.substeps
    print(f"dt {dt_ms:g} ms, {config.substeps} substeps: physics {1e3 * per_step:.2f} ms/step, "
          f"frame {1e3 * sum(parts.values()):.1f} ms (skills {1e3 * parts['skills']:.2f}, "
          f"ik {1e3 * parts['ik']:.2f}, physics {1e3 * parts['physics']:.1f}), "
          f"{w * config.substeps / sum(parts.values()):.0f} world-steps/s, "
          f"{w * 0.02 / sum(parts.values()):.2f} world-seconds simulated per s", flush=True)
