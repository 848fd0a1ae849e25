import json
import time

from batchlfd.bench_rollouts import _learned
from batchlfd.sim.perturbations import PerturbationSpec
from batchlfd.sim.worlds import ArmWorlds, SimConfig
from batchlfd.stats import run_goal

sc, schemas, planner = _learned("pyperplan")
sim = ArmWorlds(sc.edges_m, 2, device="cpu", config=SimConfig.with_step(0.004), solver="mujoco_warp")
spec = PerturbationSpec.parse(sc.perturbation_presets["default"])
t = time.perf_counter()
res = run_goal(sc, "goal3", schemas, 4, spec, 0, "cpu", 5, planner, sim_worlds=sim, modes=("error-handling",), batch=2)
m = res["error-handling"]
print(json.dumps({"solver": "mujoco_warp (Warp CPU device)", "slots": 2, **m.to_json(with_worlds=False), "slot_rollout": m.slot_rollout,
                  "outcomes": [log.outcome for log in m.logs], "actions": [log.actions for log in m.logs], "total_s": time.perf_counter() - t}))
