"""The first planner round of a batch, with the worker processes started lazily (by that
round) or beforehand (`Planner.start_workers`, then a pause standing in for the model build).
pyperplan, goal3, as many workers as this CPU has, that many new states in each round, 3 runs.

Usage (repo root): python benchmarks/cpu_prestart.py [PAUSE_S]
"""

import sys
import time
from importlib import resources
from pathlib import Path

from batchlfd.bench.predicates import machine_description
from batchlfd.learn.domain import build_domain
from batchlfd.pipeline import learn_from_files, robot_init_state
from batchlfd.plan.planner import Planner, default_workers
from batchlfd.plan.problem import scenario_goal
from batchlfd.scenario import load_scenario

pause_s = float(sys.argv[1]) if len(sys.argv) > 1 else 4.0
demos = sorted(Path(str(resources.files("batchlfd.scenarios").joinpath("demos"))).glob("thesis-goal*.jsonl"))
scenario = load_scenario("thesis")
domain = build_domain(learn_from_files(demos)[0].schemas)
goal = scenario_goal(scenario, "goal3")
init = robot_init_state(scenario)
workers = default_workers()
print(f"machine: {machine_description('cpu')}; {workers} workers", flush=True)
for run in range(3):
    for eager in (False, True):
        inits = [init - {a} for a in sorted(init)[2 * run : 2 * run + workers]]
        planner = Planner(domain, scenario.cube_names, "pyperplan", workers=workers)
        if eager:
            planner.start_workers(Planner.PRESTART_WORLDS)
            time.sleep(pause_s)
        t0 = time.perf_counter()
        planner.plan_many(inits, goal)
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        planner.plan_many([init - {a} for a in sorted(init)[10 + 2 * run : 10 + 2 * run + workers]], goal)
        second = time.perf_counter() - t0
        planner.close()
        print(f"run {run} {'prestarted' if eager else 'lazy      '}: first round {first:.2f} s, "
              f"second round {second:.2f} s", flush=True)
