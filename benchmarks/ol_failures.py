"""Why do goal3 rollouts fail? One batch in one mode, then for every failed world: outcome,
each action's skill status and steps, the perturbations between actions and the failed
checks, the final true state's goal atoms missing and the state itself, the cubes' final
positions; and a summary of the failures' patterns.

Usage (repo root):
  python benchmarks/ol_failures.py WORLDS SEED JITTER_M SOLVER [DT_MS DEVICE MODE PRESET]
SOLVER: mujoco_warp or mujoco_cpu (Warp CPU device) or auto; DT_MS 4; DEVICE cpu or cuda:0;
MODE open-loop or error-handling; PRESET none or a scenario preset.
Environment: PER_KIND=40: failed worlds printed per outcome and the kinds of what its stop
saw (`dead_end_situations`); SETS="name=value,..." SimConfig overrides (e.g. box_box_ccd=1); HOLD_S=5: after
the batch, run every world on for that long and count the successes whose goal still holds
(and print the cubes before and after of those whose goal did not).
"""
import json
import os
import sys
import time
from collections import Counter

import numpy as np

from batchlfd.bench.rollouts import _learned, env_overrides, preset_spec
from batchlfd.execute.execution import Observer
from batchlfd.execute.sim.worlds import ArmWorlds, SimConfig
from batchlfd.execute.stats import run_goal
from batchlfd.kernels.evaluator import PredicateEvaluator
from batchlfd.plan.problem import scenario_goal

args = sys.argv[1:] + [None] * 8
worlds, seed, jitter, solver = int(args[0]), int(args[1]), float(args[2]), args[3]
dt_s = float(args[4] or 4.0) / 1e3
device, mode, preset = args[5] or "cpu", args[6] or "open-loop", args[7] or "none"
sc, schemas, planner = _learned("pyperplan")
kw = {} if solver == "auto" else {"solver": solver}
t = time.perf_counter()
sets = env_overrides()
sim = ArmWorlds(sc.edges_m, worlds, device=device, config=SimConfig.with_step(dt_s, **sets), **kw)
spec = preset_spec(sc, preset)
res = run_goal(sc, "goal3", schemas, worlds, spec, seed, device, 5, planner,
               sim_worlds=sim, jitter_m=jitter, modes=(mode,))[mode]
obs = sim.observe()
observer = Observer(PredicateEvaluator(sc.edges_m, sc.robot.base_m, device=device), planner.cube_names)
states = observer.states(obs, None)
goal = scenario_goal(sc, "goal3")


def text(atoms):
    return sorted(f"{p}({','.join(a)})" for p, a in atoms)


patterns, statuses, shown = Counter(), Counter(), Counter()
per_kind = int(os.environ.get("PER_KIND", "40"))  # worlds printed per outcome and seen kinds
for log in res.logs:
    w = log.world
    acts = [(e["action"], e["status"], e["steps"]) for e in log.events if e["kind"] == "action"]
    statuses.update(f"{'ok' if log.success else 'failed'} world: {a} {s}" for a, s, _ in acts if s != "done")
    if log.success:
        continue
    missing = text(goal - states[w])
    patterns[f"{log.outcome}: missing {' '.join(missing)}"] += 1
    stop = next((e for e in log.events if e["kind"] == "stop"), {})
    kind = f"{log.outcome} {'+'.join(stop.get('seen_kinds', []))}"
    if shown[kind] < per_kind:
        shown[kind] += 1
        tcp = obs.hand_pos_m[w]
        print(json.dumps({
            "world": w, "outcome": log.outcome, "reason": stop.get("reason", ""),
            "seen": stop.get("seen", []), "actions": acts,
            "hand": {"tcp_mm": [round(float(v) * 1e3, 1) for v in tcp], "closed": bool(obs.hand_closed[w]),
                     "held": int(obs.held[w]),
                     "cube_from_tcp_mm": {c: [round(float(v) * 1e3, 1) for v in obs.cube_pos_m[w, i] - tcp]
                                          for i, c in enumerate(planner.cube_names)
                                          if np.linalg.norm(obs.cube_pos_m[w, i] - tcp) < 0.08}},
            "perturbations": [f"after action {sum(x['kind'] == 'action' for x in log.events[:i])}: {e['cube']} {e['what']}"
                              for i, e in enumerate(log.events) if e["kind"] == "perturbation"],
            "failed_checks": [f"{e['check']} {e['action']}: {', '.join(e['failed'])}" for e in log.events
                              if e["kind"] == "check" and not e["ok"]],
            "missing": missing, "state": text(states[w]),
            "cube_pos_mm": {c: [round(float(v) * 1e3, 1) for v in obs.cube_pos_m[w, i]]
                            for i, c in enumerate(planner.cube_names)},
        }))  # fmt: skip
print(json.dumps({"failure_patterns": dict(patterns.most_common(12)), "printed_by_kind": dict(shown),
                  "actions_not_done": dict(statuses.most_common(12))}))
hold = {}
if float(os.environ.get("HOLD_S", "0")) > 0:
    sim.run(max(1, round(float(os.environ["HOLD_S"]) / sim.config.dt_s)), until="steps")
    after = sim.observe()
    later = observer.states(after, None)
    ok = [log.world for log in res.logs if log.success]
    hold = {"hold_s": float(os.environ["HOLD_S"]), "still_hold": sum(goal <= later[w] for w in ok), "of": len(ok)}
    for w in (w for w in ok if not goal <= later[w]):  # goals that held at the stop, not after
        print(json.dumps({"world": w, "goal_lost_in_hold": text(goal - later[w]), "cube_mm_before_after": {
            c: [[round(float(v) * 1e3, 1) for v in o.cube_pos_m[w, i]] for o in (obs, after)]
            for i, c in enumerate(planner.cube_names)}, "tcp_mm_after": [round(float(v) * 1e3, 1)
                                                                          for v in after.hand_pos_m[w]]}))
print(json.dumps({"solver": sim.solver_name, "device": device, "worlds": worlds, "seed": seed,
                  "jitter_m": jitter, "dt_ms": dt_s * 1e3, "mode": mode, "preset": preset, "sets": sets,
                  "successes": res.successes, "outcomes": dict(Counter(log.outcome for log in res.logs)),
                  "wall_s": round(time.perf_counter() - t, 1), **hold}))  # fmt: skip
