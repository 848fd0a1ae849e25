"""Planning problems: the robot side's observed state as init, a goal scene as the goal.

The goal is the goal arrangement's relations (evaluated with the same predicates on the
human side and mapped by colour onto the robot-side cubes): which cube rests on which, which
rest on the table, which are free on top, and an empty gripper. Where a tower stands on the
table is not part of the goal.
"""

from __future__ import annotations

from collections.abc import Iterable

from unified_planning.shortcuts import Object, Problem

from batchlfd.errors import DomainError, ScenarioError
from batchlfd.scene import Arrangement, Scenario
from batchlfd.symbols import Atom, State

GOAL_PREDICATES = ("is_on_table", "is_above", "is_in_touch", "is_interactable", "is_gripper_empty")


def arrangement_state(
    scenario: Scenario, arrangement: Arrangement, side: str, device: str = "cpu"
) -> State:
    """The symbolic state of an arrangement (hand open), evaluated by the predicate kernel."""
    from batchlfd.kernels.evaluator import PredicateEvaluator
    from batchlfd.symbols import state_of

    names = scenario.cube_names
    ev = PredicateEvaluator(scenario.edges_m, scenario.robot.base_m, device=device)
    tables = ev.evaluate(arrangement.positions(names)[None], arrangement.quats(names)[None])
    return state_of(tables, 0, names)


def goal_of(state: State) -> frozenset[Atom]:
    """The goal atoms of an arrangement's state: relations only, no positions."""
    return frozenset(a for a in state if a[0] in GOAL_PREDICATES)


def scenario_goal(scenario: Scenario, goal: str, device: str = "cpu") -> frozenset[Atom]:
    if goal not in scenario.goals:
        raise ScenarioError(
            f"{scenario.source or scenario.name}: goals.{goal}: unknown goal (known: {', '.join(scenario.goals)})"
        )
    return goal_of(arrangement_state(scenario, scenario.goals[goal], "human", device))


def problem_name(domain: Problem) -> str:
    """The name to give a problem of ``domain`` so that the problem PDDLWriter writes names
    the domain as it is written (PDDLWriter writes ``(:domain <problem name>-domain)``)."""
    name = domain.name or "pddl"
    return name[: -len("-domain")] if name.endswith("-domain") else name


def build_problem(
    domain: Problem,
    cube_names: Iterable[str],
    init: State,
    goal: frozenset[Atom],
    name: str = "task",
) -> Problem:
    """A copy of the domain problem with the cubes as objects, ``init`` true (closed world:
    every other atom false) and ``goal`` as a conjunction of positive atoms."""
    problem = domain.clone()
    problem.name = name
    cube_type = next((t for t in problem.user_types if t.name == "cube"), None)
    if cube_type is None:
        raise DomainError(f"domain {domain.name}: has no type cube for the cubes")
    for c in cube_names:
        if problem.has_object(c):
            raise ScenarioError(f"cube name {c!r} collides with a domain constant")
        problem.add_object(Object(c, cube_type))

    def ground(atom: Atom):
        pred, args = atom
        for a in args:
            if not problem.has_object(a):
                raise ScenarioError(f"unknown object {a!r} in {pred}({', '.join(args)})")
        return problem.fluent(pred)(*(problem.object(a) for a in args))

    for atom in sorted(init):
        problem.set_initial_value(ground(atom), True)
    for atom in sorted(goal):
        problem.add_goal(ground(atom))
    return problem
