"""A rollout's replans at a commit of your choice: the distinct perturbed goal3 states of 200
observations (the goal3 plan's steps, a fault after 30% of them: the held cube, or a tower's
top cube, onto the table), each planned with pyperplan through `solve`, keeping the problems'
kinds from call to call where `solve` can (its `kinds`), five rounds; the states are made
here (as `batchlfd.bench.planner.perturbed_goal3_states` makes them, which older commits
lack), so the same script times a commit from before `kinds` too.

Usage (repo root, or a worktree of another commit): python benchmarks/planner_kinds.py [DOMAIN]
DOMAIN: a domain.pddl (default: the one learned from the shipped demonstrations). Prints one
JSON line: the machine, the calls a round, the least and the median seconds a call.
"""
import inspect
import json
import statistics
import sys
import time

import numpy as np

import batchlfd.plan.solve as planning
from batchlfd.bench.predicates import machine_description
from batchlfd.learn.domain import build_domain, read_domain
from batchlfd.learn.soundness import atoms_of, successors
from batchlfd.pipeline import learn_from_files, robot_init_state
from batchlfd.plan.problem import scenario_goal
from batchlfd.scenario import load_scenario


def main(argv) -> None:
    scenario = load_scenario("thesis")
    cubes, goal = scenario.cube_names, scenario_goal(scenario, "goal3")
    if argv:
        domain = read_domain(argv[0])
    else:
        from importlib import resources
        from pathlib import Path

        demos = sorted(Path(str(resources.files("batchlfd.scenarios").joinpath("demos"))).glob("thesis-*.jsonl"))
        domain = build_domain(learn_from_files(demos)[0].schemas)
    first = planning.solve(domain, cubes, robot_init_state(scenario), goal, "pyperplan")
    path = [tuple(sorted((pl.cube, pl.on) for pl in scenario.robot_start.placements))]
    for step in first.plan:
        path.append(successors(path[-1])[(step.action, step.args)])
    rng = np.random.default_rng(0)
    states = set()
    for _ in range(200):
        st = dict(path[int(rng.integers(len(path)))])
        if rng.random() < 0.3:
            held = [c for c, s in st.items() if s == "hand"]
            tops = [c for c in st if c not in st.values() and st[c] not in ("table", "hand")]
            victim = held[0] if held else (tops[int(rng.integers(len(tops)))] if tops else None)
            if victim is not None:
                st[victim] = "table"
        states.add(tuple(sorted(st.items())))
    inits = [i for i in atoms_of(sorted(states), cubes) if not goal <= i]
    kw = {"kinds": {}} if "kinds" in inspect.signature(planning.solve).parameters else {}
    planning.solve(domain, cubes, inits[0], goal, "pyperplan", **kw)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for init in inits:
            planning.solve(domain, cubes, init, goal, "pyperplan", **kw)
        times.append((time.perf_counter() - t0) / len(inits))
    print(json.dumps({"machine": machine_description("cpu"), "domain": argv[0] if argv else "demonstrated",
                      "kinds_kept": bool(kw), "calls": len(inits), "least_s": min(times),
                      "median_s": statistics.median(times)}))  # fmt: skip


if __name__ == "__main__":
    main(sys.argv[1:])
