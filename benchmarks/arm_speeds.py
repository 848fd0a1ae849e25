"""How fast the simulated arm moves in goal3 rollouts: the largest joint speed of each arm
joint and the largest TCP speed, read after every control frame, against the Doosan A0509's
rated maxima (joints 1-3: 180 deg/s, joints 4-6: 360 deg/s; TCP 1 m/s).

Usage (repo root):  python benchmarks/arm_speeds.py WORLDS [SOLVER DT_MS MODE PRESET]
SOLVER mujoco_cpu (default) or mujoco_warp (Warp's CPU device); MODE open-loop (default) or
error-handling; PRESET none (default) or a scenario preset.
Environment: SETS="name=value,..." SimConfig overrides (e.g. the skill phase durations).
"""
import json
import sys

import numpy as np

from batchlfd.bench.rollouts import _learned, env_overrides, preset_spec
from batchlfd.execute.sim.worlds import ArmWorlds, SimConfig
from batchlfd.execute.stats import run_goal

RATED_DEG_S = np.array([180.0, 180.0, 180.0, 360.0, 360.0, 360.0])
RATED_TCP_M_S = 1.0

args = sys.argv[1:] + [None] * 5
worlds = int(args[0])
solver = args[1] or "mujoco_cpu"
dt_s = float(args[2] or 4.0) / 1e3
mode, preset = args[3] or "open-loop", args[4] or "none"
sets = env_overrides()
sc, schemas, planner = _learned("pyperplan")
config = SimConfig.with_step(dt_s, **sets)
sim = ArmWorlds(sc.edges_m, worlds, device="cpu", config=config, solver=solver)
spec = preset_spec(sc, preset)

joint_max = np.zeros(6)
tcp_max = [0.0]
last_tcp = [None]
plain = sim._control_and_physics


def measured() -> None:
    plain()
    qd = sim.state_0.joint_qd.numpy().reshape(worlds, sim.dofs_per_world)[:, :6]
    np.maximum(joint_max, np.abs(qd).max(axis=0), out=joint_max)
    tcp = sim.observe().hand_pos_m
    if last_tcp[0] is not None:
        speed = np.linalg.norm(tcp - last_tcp[0], axis=1) / config.frame_dt_s
        tcp_max[0] = max(tcp_max[0], float(speed.max()))
    last_tcp[0] = tcp


sim._control_and_physics = measured
m = run_goal(sc, "goal3", schemas, worlds, spec, 0, "cpu", 5, planner, sim_worlds=sim,
             modes=(mode,))[mode]
deg = np.rad2deg(joint_max)
print(json.dumps({
    "worlds": worlds, "solver": sim.solver_name, "dt_ms": dt_s * 1e3, "mode": mode,
    "preset": preset, "sets": sets, "successes": m.successes, "of": m.worlds,
    "steps": sim.step_count,
    "joint_max_deg_s": [round(float(v), 1) for v in deg],
    "joint_share_of_rated": [round(float(v), 2) for v in deg / RATED_DEG_S],
    "tcp_max_m_s": round(tcp_max[0], 3), "tcp_share_of_rated": round(tcp_max[0] / RATED_TCP_M_S, 2),
}))
