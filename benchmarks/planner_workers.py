"""Planner calls of one monitor round in worker processes (`Planner.plan_many`) against one
after another in this process (`Planner.plan`): goal3 from N distinct random arrangements of
the thesis's four cubes (some held), pyperplan, each planner with an empty cache.

Usage (repo root): python benchmarks/planner_workers.py [STATES] [WORKERS]
Prints one JSON line: the machine, the states of two rounds (the second: new states only, as
many as there are left), planner calls, and each way's wall seconds per round (the workers'
first round includes starting them).
"""
import json
import sys
import time

import numpy as np

from batchlfd.bench.predicates import machine_description
from batchlfd.bench.rollouts import _learned
from batchlfd.learn.soundness import atoms_of, random_state
from batchlfd.plan.planner import Planner
from batchlfd.plan.problem import scenario_goal

n = int(sys.argv[1]) if len(sys.argv) > 1 else 48
workers = int(sys.argv[2]) if len(sys.argv) > 2 else None
sc, _, base = _learned("pyperplan")
goal = scenario_goal(sc, "goal3")
rng = np.random.default_rng(0)
arrangements = list({random_state(rng, sc.cube_names, bool(rng.random() < 0.3)) for _ in range(4 * n)})[: 2 * n]
states = atoms_of(arrangements, sc.cube_names)
first, second = states[:n], states[n:]

one = Planner(base.domain, sc.cube_names, "pyperplan", workers=1)
t = time.perf_counter()
seq = [one.plan(s, goal) for s in first]
seq_s = time.perf_counter() - t
t = time.perf_counter()
for s in second:
    one.plan(s, goal)
seq_second_s = time.perf_counter() - t
many = Planner(base.domain, sc.cube_names, "pyperplan", workers=workers)
t = time.perf_counter()
par = many.plan_many(first, goal)
par_first_s = time.perf_counter() - t
t = time.perf_counter()
many.plan_many(second, goal)
par_second_s = time.perf_counter() - t
assert [(o.status, o.plan) for o in seq] == [(o.status, o.plan) for o in par]
print(json.dumps({
    "machine": machine_description("cpu"), "states": [len(first), len(second)], "planner": "pyperplan",
    "statuses": {s: sum(o.status == s for o in seq) for s in sorted({o.status for o in seq})},
    "calls": [one.calls, many.calls], "workers": many.workers,
    "in_turn_s": [round(seq_s, 3), round(seq_second_s, 3)],
    "workers_s": [round(par_first_s, 3), round(par_second_s, 3)],
}))
many.close()
