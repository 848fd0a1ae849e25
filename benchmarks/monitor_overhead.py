"""The executor's own cost per action (observe, plan, decide, refill) with a timed stand-in for the
physics (tests/test_execution.py TimedWorlds: each world's actions take 1,000-1,900 steps).

Usage (repo root): python benchmarks/monitor_overhead.py WORLDS ROLLOUTS
"""
import sys
import time

import numpy as np

sys.path.insert(0, "tests")
from test_execution import DEMOS, TimedWorlds, robot_starts

from batchlfd.domain import build_domain
from batchlfd.execution import BatchExecutor
from batchlfd.kernels.evaluator import PredicateEvaluator
from batchlfd.pipeline import learn_from_files
from batchlfd.planning import Planner
from batchlfd.problem import scenario_goal
from batchlfd.scenario import load_scenario

W = int(sys.argv[1])
R = int(sys.argv[2])
sc = load_scenario("thesis")
schemas = learn_from_files(DEMOS)[0].schemas
planner = Planner(build_domain(schemas), sc.cube_names, "pyperplan")
ev = PredicateEvaluator(sc.edges_m)
rng = np.random.default_rng(0)
durs = list((rng.integers(10, 20, W) * 100).astype(int))
worlds = TimedWorlds(sc, durs)
ex = BatchExecutor(worlds, planner, schemas, ev)
t = time.perf_counter()
logs = ex.run(scenario_goal(sc, "goal3"), starts=robot_starts(sc, R))
wall = time.perf_counter() - t
print(W, R, "wall", round(wall, 2), {k: round(v, 2) for k, v in ex.timing.items()}, "steps", worlds.step_count,
      "ok", sum(log.success for log in logs), "per action ms", round(1e3 * wall / sum(log.actions for log in logs), 3))
