"""Planner benchmarks: the thesis's Fig. 7 (planning time against domain size), goal size,
the plan cache's effect on a large batch, and the cost of a rollout's replans.

Fig. 7 padding: an ungeneralised learner keeps a separate action for every demonstration that
differs in an irrelevant detail (here: a bystander cube that happened to be within reach).
Each padded action is a learned action with one extra cube parameter and the precondition
``is_reachable(?z)``: redundant, never needed, but the planner must ground and search it.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np

from batchlfd.learn.domain import build_domain
from batchlfd.learn.learning import ActionSchema
from batchlfd.plan.planner import Planner
from batchlfd.plan.solve import PLANNERS, PlanCache, solve


def learned_schemas() -> tuple[ActionSchema, ...]:
    from batchlfd.pipeline import learn_from_files

    demos = sorted(Path(str(resources.files("batchlfd.scenarios").joinpath("demos"))).glob("thesis-*.jsonl"))
    return learn_from_files(demos)[0].schemas


def padded(schemas, total: int) -> list[ActionSchema]:
    """The learned schemas plus redundant variants, ``total`` actions in all."""
    out = list(schemas)
    k = 0
    while len(out) < total:
        base = schemas[k % len(schemas)]
        v = k // len(schemas) + 1
        z = "?z"
        out.append(replace(
            base, name=f"{base.name}_v{v}", parameters=(*base.parameters, (z, "cube")),
            preconditions=base.preconditions | {("is_reachable", (z,), True)},
        ))
        k += 1
    return out


def fig7(planners=("enhsp", "fast-downward", "pyperplan"), sizes=(4, 8, 12, 16, 20, 24, 28, 32, 36, 40),
         runs: int = 5, timeout_s: float = 120.0) -> list[dict]:
    from batchlfd.pipeline import robot_init_state
    from batchlfd.plan.problem import scenario_goal
    from batchlfd.scenario import load_scenario

    scenario = load_scenario("thesis")
    init = robot_init_state(scenario)
    goal = scenario_goal(scenario, "goal3")
    base = learned_schemas()
    rows = []
    for planner in planners:
        for size in sizes:
            domain = build_domain(padded(base, size))
            times, status, length = [], "", 0
            for _ in range(runs):
                out = solve(domain, scenario.cube_names, init, goal, planner=planner, timeout_s=timeout_s)
                status, length = out.status, len(out.plan)
                times.append(out.time_s)
            rows.append({"planner": planner, "actions": size, "runs": runs, "status": status,
                         "plan_length": length, "mean_s": statistics.mean(times),
                         "std_s": statistics.stdev(times) if runs > 1 else 0.0,
                         "min_s": min(times), "max_s": max(times)})
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    return rows


def goal_sizes(planners=("enhsp", "fast-downward", "pyperplan"), cube_counts=(4, 8, 12, 16, 20),
               timeout_s: float = 120.0) -> list[dict]:
    """One tower of all cubes from all cubes on the table, with the learned domain."""
    from batchlfd.learn.soundness import atoms_of

    domain = build_domain(learned_schemas())
    rows = []
    for n in cube_counts:
        cubes = [f"c{i}" for i in range(n)]
        start = tuple(sorted((c, "table") for c in cubes))
        tower = tuple(sorted([(cubes[0], "table")] + [(cubes[i], cubes[i - 1]) for i in range(1, n)]))
        # More than 20 table spots are not needed: towers of the start fit the grid.
        init, goal_state = atoms_of([start, tower], cubes)
        goal = frozenset(a for a in goal_state if a[0] != "is_reachable")
        for planner in planners:
            out = solve(domain, cubes, init, goal, planner=planner, timeout_s=timeout_s)
            rows.append({"planner": planner, "cubes": n, "status": out.status, "plan_length": len(out.plan),
                         "time_s": out.time_s})
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    return rows


def perturbed_goal3_states(scenario, domain, worlds: int, seed: int = 0) -> list[tuple]:
    """Observed states of `worlds` goal3 rollouts, as (cube, what it rests on) pairs: each at a
    random step of the goal3 plan (planned with `domain` from the robot's start) and, with
    probability 0.3, just after a fault: the held cube fell onto the table, or a tower's top
    cube was knocked onto the table."""
    from batchlfd.learn.soundness import successors
    from batchlfd.pipeline import robot_init_state
    from batchlfd.plan.problem import scenario_goal

    first = solve(domain, scenario.cube_names, robot_init_state(scenario), scenario_goal(scenario, "goal3"),
                  planner="pyperplan")  # fmt: skip
    start = tuple(sorted((pl.cube, pl.on) for pl in scenario.robot_start.placements))
    path = [start]
    for step in first.plan:
        path.append(successors(path[-1])[(step.action, step.args)])
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(worlds):
        st = dict(path[int(rng.integers(len(path)))])
        if rng.random() < 0.3:
            held = [c for c, s in st.items() if s == "hand"]
            tops = [c for c in st if c not in st.values() and st[c] not in ("table", "hand")]
            victim = held[0] if held else (tops[int(rng.integers(len(tops)))] if tops else None)
            if victim is not None:
                st[victim] = "table"
        states.append(tuple(sorted(st.items())))
    return states


def cache_effect(worlds: int = 10_000, planner: str = "pyperplan", seed: int = 0) -> dict:
    """Planner calls for a batch of perturbed observed states (:func:`perturbed_goal3_states`),
    with the (domain, state, goal) cache: the batch is planned once per world through one
    cached Planner."""
    from batchlfd.learn.soundness import atoms_of
    from batchlfd.pipeline import robot_init_state
    from batchlfd.plan.problem import scenario_goal
    from batchlfd.scenario import load_scenario

    scenario = load_scenario("thesis")
    cubes = scenario.cube_names
    domain = build_domain(learned_schemas())
    goal = scenario_goal(scenario, "goal3")
    p = Planner(domain, cubes, planner, cache=PlanCache())
    p.plan(robot_init_state(scenario), goal)
    states = perturbed_goal3_states(scenario, domain, worlds, seed)
    distinct = sorted(set(states))
    atoms = dict(zip(distinct, atoms_of(distinct, cubes), strict=True))
    calls0 = p.calls
    t0 = time.perf_counter()
    outcomes = [p.plan(atoms[s], goal) for s in states]
    wall = time.perf_counter() - t0
    return {"worlds": worlds, "distinct_states": len(distinct), "planner_calls": p.calls - calls0,
            "cache_hits": p.cache.hits, "solved": sum(o.ok for o in outcomes), "wall_s": wall,
            "planner": planner}


def replan_times(domain, planner: str, states: int = 200, seed: int = 0) -> dict:
    """A rollout's replans: the distinct states among `states` perturbed goal3 observations,
    each planned once through one Planner (its problems' kinds kept from call to call, as in a
    batch), against planning each with nothing kept; mean s a call."""
    from batchlfd.learn.soundness import atoms_of
    from batchlfd.plan.problem import scenario_goal
    from batchlfd.scenario import load_scenario

    scenario = load_scenario("thesis")
    cubes, goal = scenario.cube_names, scenario_goal(scenario, "goal3")
    distinct = sorted(set(perturbed_goal3_states(scenario, domain, states, seed)))
    inits = [i for i in atoms_of(distinct, cubes) if not goal <= i]
    p = Planner(domain, cubes, planner, workers=1)
    p.plan(inits[0], goal)  # its kinds worked out, as after a batch's first plan
    p.cache.entries.clear()
    t0 = time.perf_counter()
    kept = [p.plan(i, goal) for i in inits]
    kept_s = (time.perf_counter() - t0) / len(inits)
    t0 = time.perf_counter()
    fresh = [solve(domain, cubes, i, goal, planner=planner) for i in inits]
    fresh_s = (time.perf_counter() - t0) / len(inits)
    return {"replan_states": len(inits), "replan_s": kept_s, "replan_nothing_kept_s": fresh_s,
            "replan_same_plans": [o.plan for o in kept] == [o.plan for o in fresh]}


def domain_times(domains: dict, planners=("enhsp", "fast-downward", "pyperplan"), runs: int = 5,
                 timeout_s: float = 120.0) -> list[dict]:  # fmt: skip
    """Planning time of the thesis goals from the robot's start with each domain (label ->
    schemas), e.g. the demonstrated one against its refinement (Fig. 7: more actions, slower
    planning)."""
    from batchlfd.pipeline import robot_init_state
    from batchlfd.plan.problem import scenario_goal
    from batchlfd.scenario import load_scenario

    scenario = load_scenario("thesis")
    init = robot_init_state(scenario)
    rows = []
    for label, schemas in domains.items():
        domain = build_domain(list(schemas))
        for planner in planners:
            for goal in scenario.goals:
                times, out = [], None
                for _ in range(runs):
                    out = solve(domain, scenario.cube_names, init, scenario_goal(scenario, goal),
                                planner=planner, timeout_s=timeout_s)  # fmt: skip
                    times.append(out.time_s)
                rows.append({"domain": label, "actions": len(schemas), "planner": planner,
                             "goal": goal, "status": out.status, "plan_length": len(out.plan),
                             "mean_s": statistics.mean(times),
                             "std_s": statistics.stdev(times) if runs > 1 else 0.0})  # fmt: skip
                if goal == "goal3":
                    rows[-1] |= replan_times(domain, planner)
                print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    return rows


def chart(rows: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=110)
    for planner in dict.fromkeys(r["planner"] for r in rows):
        rs = [r for r in rows if r["planner"] == planner and r["status"] == "solved"]
        x = np.array([r["actions"] for r in rs])
        m = np.array([r["mean_s"] for r in rs])
        s = np.array([r["std_s"] for r in rs])
        ax.plot(x, m, marker="o", label=planner)
        ax.fill_between(x, m - s, m + s, alpha=0.25)
    ax.set_xlabel("actions in the domain (4 learned + redundant variants)")
    ax.set_ylabel("time to plan goal3 (s), mean ± std of 5 runs")
    ax.set_yscale("log")
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title("Planning time against domain size (thesis Fig. 7)")
    fig.tight_layout()
    fig.savefig(path)


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("--planners", nargs="+", default=list(PLANNERS))
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--out", default="benchmarks/planner.json")
    ap.add_argument("--chart", default="benchmarks/planner_fig7.png")
    args = ap.parse_args()
    res = {"fig7": fig7(tuple(args.planners), runs=args.runs), "goal_sizes": goal_sizes(tuple(args.planners)),
           "cache": cache_effect()}
    print(res["cache"])
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=1))
    chart(res["fig7"], args.chart)
