"""Cost of one refill round: resetting K of W worlds (ArmWorlds on mujoco-warp).

Usage (repo root): python benchmarks/reset_cost.py DEVICE K W [W ...]
Runs the current `reset_worlds`, or on code before it (commit b00b76d and older) the masked
`reset` with full-size pose arrays that refills used then. Prints the machine first.
"""
import sys
import time

import numpy as np
import warp as wp

from batchlfd.bench_predicates import machine_description
from batchlfd.sim import ArmWorlds

device, k = sys.argv[1], int(sys.argv[2])
wp.init()
print("machine:", machine_description(device))
for w in map(int, sys.argv[3:]):
    t0 = time.perf_counter()
    worlds = ArmWorlds(np.full(4, 0.05), world_count=w, device=device, solver="mujoco_warp")
    build = time.perf_counter() - t0
    obs = worlds.observe()
    pos, quat = obs.cube_pos_m, obs.cube_quat_xyzw
    rng = np.random.default_rng(0)
    times = []
    for _ in range(12):
        idx = np.sort(rng.choice(w, size=min(k, w), replace=False))
        wp.synchronize_device(device)
        t = time.perf_counter()
        if hasattr(worlds, "reset_worlds"):
            worlds.reset_worlds(idx, pos[idx], quat[idx])
        else:  # the full-array API of b00b76d and before
            p, q = np.zeros_like(pos), np.zeros_like(quat)
            q[..., 3] = 1.0
            p[idx], q[idx] = pos[idx], quat[idx]
            mask = np.zeros(w, bool)
            mask[idx] = True
            worlds.reset(p, q, mask)
        wp.synchronize_device(device)
        times.append(time.perf_counter() - t)
    api = "reset_worlds" if hasattr(worlds, "reset_worlds") else "reset(mask)"
    print(f"worlds {w} reset {len(idx)} via {api}: median {1e3 * np.median(times[2:]):.3f} ms "
          f"(build {build:.1f} s)")
