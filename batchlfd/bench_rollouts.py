"""Rollout benchmark: full goal rollouts with perturbations and error handling, timed.

Prints world-steps per second and full rollouts per minute per world count, and the machine.
Usage: ``python -m batchlfd.bench_rollouts --device cuda:0 --worlds 1024 4096 16384``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from importlib import resources
from pathlib import Path


def run_rollout_bench(device: str, worlds_list: list[int], goal: str = "goal3", preset: str = "default",
                      seed: int = 0, max_replans: int = 5, planner_name: str = "pyperplan") -> list[dict]:
    from batchlfd.domain import build_domain
    from batchlfd.pipeline import learn_from_files
    from batchlfd.planning import Planner
    from batchlfd.scenario import load_scenario
    from batchlfd.sim.perturbations import PerturbationSpec
    from batchlfd.sim.worlds import ArmWorlds
    from batchlfd.stats import run_goal, wilson_interval

    scenario = load_scenario("thesis")
    demos = sorted(Path(str(resources.files("batchlfd.scenarios").joinpath("demos"))).glob("thesis-*.jsonl"))
    schemas = learn_from_files(demos)[0].schemas
    planner = Planner(build_domain(schemas), scenario.cube_names, planner_name)
    spec = PerturbationSpec.parse(scenario.perturbation_presets[preset])
    rows = []
    for w in worlds_list:
        t0 = time.perf_counter()
        sim = ArmWorlds(scenario.edges_m, w, device=device)
        build_s = time.perf_counter() - t0
        res = run_goal(scenario, goal, schemas, w, spec, seed, device, max_replans, planner, sim_worlds=sim)
        for mode, m in res.items():
            lo, hi = wilson_interval(m.successes, m.worlds)
            rows.append({
                "worlds": w, "mode": mode, "goal": goal, "preset": preset, "build_s": round(build_s, 2),
                "wall_s": round(m.wall_s, 2), "success_rate": m.rate, "wilson95": [lo, hi],
                "world_steps_per_s": m.world_steps / m.wall_s, "rollouts_per_min": 60 * w / m.wall_s,
                "planner_calls": m.planner_calls, "cache_hits": m.cache_hits, "failures": m.failures,
                "mean_replans": m.mean_replans,
            })
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
        del sim
    return rows


if __name__ == "__main__":
    from batchlfd.bench_predicates import machine_description
    from batchlfd.kernels.evaluator import resolve_device

    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--worlds", type=int, nargs="+", default=[4])
    ap.add_argument("--goal", default="goal3")
    ap.add_argument("--preset", default="default")
    ap.add_argument("--planner", default="pyperplan")
    args = ap.parse_args()
    dev = resolve_device(args.device)
    print("machine:", machine_description(dev), flush=True)
    run_rollout_bench(dev, args.worlds, args.goal, args.preset, planner_name=args.planner)
