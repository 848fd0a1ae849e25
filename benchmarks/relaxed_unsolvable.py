"""CPU: the planner's time on the observed states a results file's rollouts found no plan from,
with the relaxed check (batchlfd.plan.relaxed) and with the search alone.

    python benchmarks/relaxed_unsolvable.py RESULTS.json[.gz] ACTIONS.json[.gz] [GOAL]

Prints one JSON line: the distinct unsolvable states, how many the relaxation proves
unsolvable, and the seconds of both ways over those (pyperplan, one process; every call
builds its problem, so the relaxed check's time includes that).
"""

import gzip
import json
import sys
import time

from batchlfd.bench.predicates import machine_description
from batchlfd.learn.domain import build_domain, load_actions, schema_from_json
from batchlfd.plan.problem import scenario_goal
from batchlfd.plan.relaxed import RelaxedReach
from batchlfd.plan.situations import parse_atom
from batchlfd.plan.solve import solve
from batchlfd.scenario import load_scenario


class _Search:
    def reaches(self, init, goal):
        return True


def main() -> None:
    path, domain_path = sys.argv[1], sys.argv[2]
    goal_name = sys.argv[3] if len(sys.argv) > 3 else "goal3"
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt") as f:
        data = json.load(f)
    scenario = load_scenario(data.get("scenario", "thesis"))
    cubes = scenario.cube_names
    goal = scenario_goal(scenario, goal_name)
    states = set()
    for world in data["goals"][goal_name]["error-handling"]["per_world"]:
        for e in world.get("events", []):
            if e["kind"] == "plan" and e["status"] == "unsolvable" and "state" in e:
                states.add(frozenset(parse_atom(t) for t in e["state"]))
    if domain_path.endswith(".gz"):  # a results directory keeps its actions packed
        with gzip.open(domain_path, "rt") as f:
            schemas = [schema_from_json(d) for d in json.load(f)["actions"]]
    else:
        schemas = load_actions(domain_path)
    domain = build_domain(schemas)
    relaxed = RelaxedReach(domain, cubes)
    proved = [s for s in states if not relaxed.reaches(s, goal)]
    t0 = time.perf_counter()
    for s in proved:
        assert solve(domain, cubes, s, goal, "pyperplan", kinds={}).status == "unsolvable"
    t1 = time.perf_counter()
    for s in proved:
        searched = solve(domain, cubes, s, goal, "pyperplan", kinds={("relaxed", cubes): _Search()})
        assert searched.status == "unsolvable", "the relaxation proved a state the search solves"
    t2 = time.perf_counter()
    print(json.dumps({"machine": machine_description("cpu"), "results": path, "domain": domain_path,
                      "goal": goal_name, "unsolvable_states": len(states), "proved_by_relaxation": len(proved),
                      "their_seconds_with_relaxed_check": round(t1 - t0, 3),
                      "their_seconds_search_alone": round(t2 - t1, 3)}))  # fmt: skip


if __name__ == "__main__":
    main()
