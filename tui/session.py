"""What the TUI shows, computed before Textual takes the terminal: scenario, analysed demos,
learned schemas, the domain as a unified-planning problem and the robot's initial state.

No widgets here: the screens read a ``Session`` and call its methods.
"""

from __future__ import annotations

import threading
import warnings
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

from unified_planning.io import PDDLWriter
from unified_planning.shortcuts import Problem

from batchlfd.demo.analysis import DemoAnalysis, analyse
from batchlfd.demo.recording import load_demonstration
from batchlfd.errors import ScenarioError
from batchlfd.learn.domain import build_domain, domain_text, load_actions, read_domain
from batchlfd.learn.learning import ActionSchema, LearnedDomain
from batchlfd.pipeline import learn_from_analyses, robot_init_state
from batchlfd.plan.problem import build_problem, problem_name, scenario_goal
from batchlfd.plan.solve import NO_TIMEOUT_ENGINES, PlanOutcome, deadline_reaches_here, solve
from batchlfd.plan.workers import PlanWorkers
from batchlfd.scenario import load_scenario, with_robot
from batchlfd.scene import Scenario
from batchlfd.symbols import Atom, State

# Pyperplan warns on every call that it ignores the timeout; the warning would land in the TUI.
warnings.filterwarnings("ignore", message="Pyperplan does not support timeout")


def shipped_demos() -> list[Path]:
    root = resources.files("batchlfd.scenarios").joinpath("demos")
    return sorted(Path(str(p)) for p in root.iterdir() if p.name.endswith(".jsonl"))


def demo_paths(extra: Sequence[str | Path] = (), only: bool = False) -> list[Path]:
    """The recordings a session starts with: the shipped ones, then ``extra`` (a file given
    twice counts once); with ``only``, ``extra`` alone."""
    paths = [Path(p) for p in extra] if only else [*shipped_demos(), *map(Path, extra)]
    seen: set[Path] = set()
    out = []
    for p in paths:
        if p.resolve() not in seen:
            seen.add(p.resolve())
            out.append(p)
    return out


def action_pddl(text: str, name: str) -> str:
    """The ``(:action name ...)`` block of a PDDLWriter domain text."""
    start = text.find(f"(:action {name}\n")
    if start < 0:
        return f"; action {name} not found in the domain"
    end = text.find("(:action ", start + 1)
    block = text[start:end] if end >= 0 else text[start:].rstrip().removesuffix(")")
    return " " + block.rstrip()


@dataclass
class Session:
    scenario: Scenario
    analyses: list[DemoAnalysis]
    schemas: tuple[ActionSchema, ...]
    domain: Problem
    init: State
    planner: str = "pyperplan"
    learned: LearnedDomain | None = None
    goal_atoms: dict[str, frozenset[Atom]] = field(default_factory=dict)
    timeout_s: float = 60.0
    scene_goals: tuple[str, ...] = ()  # goals read from a scene in this session (with_goal)
    # The pyperplan worker of plan(), made at its first call with the domain, cubes, planner
    # and timeout of then (none of them changes during a session); a copy
    # (dataclasses.replace) starts its own.
    _workers: PlanWorkers | None = field(default=None, init=False, repr=False)
    _workers_lock: threading.Lock = field(default_factory=threading.Lock, init=False, repr=False)

    @property
    def goals(self) -> list[str]:
        return list(self.scenario.goals)

    @property
    def schema_by_name(self) -> dict[str, ActionSchema]:
        return {s.name: s for s in self.schemas}

    def domain_text(self) -> str:
        return domain_text(self.domain)

    def goal(self, goal: str) -> frozenset[Atom]:
        if goal not in self.goal_atoms:
            self.goal_atoms[goal] = scenario_goal(self.scenario, goal)
        return self.goal_atoms[goal]

    def problem_text(self, goal: str) -> str:
        """The problem of `goal` as PDDL, naming the domain as :meth:`domain_text` writes it
        (a problem's name is its domain's: PDDLWriter refers to the domain by it)."""
        problem = build_problem(
            self.domain,
            self.scenario.cube_names,
            self.init,
            self.goal(goal),
            name=problem_name(self.domain),
        )
        return PDDLWriter(problem).get_problem()

    def plan(self, goal: str) -> PlanOutcome:
        """Plan for a goal within :attr:`timeout_s`. The TUI plans in a thread of its own,
        where :func:`solve` cannot stop pyperplan at its timeout (that takes the main thread's
        SIGALRM), so pyperplan then plans in a worker process, in that process's main thread."""
        if self.planner in NO_TIMEOUT_ENGINES and not deadline_reaches_here():
            with self._workers_lock:  # one request at a time on the worker's pipe
                if self._workers is None:
                    self._workers = PlanWorkers(
                        1, self.domain_text(), self.scenario.cube_names, self.planner, self.timeout_s
                    )
                    weakref.finalize(self, self._workers.close)
                return self._workers.solve([self.init], self.goal(goal))[0]
        return solve(
            self.domain, self.scenario.cube_names, self.init, self.goal(goal), self.planner,
            timeout_s=self.timeout_s,
        )

    def close(self) -> None:
        """End the planner worker, a plan under way in it included (its thread then gets a
        PlanningError)."""
        workers = self._workers
        if workers is None:
            return
        workers.terminate()
        if self._workers_lock.acquire(timeout=2.0):  # the planning thread has let go
            try:
                workers.close()
                self._workers = None
            finally:
                self._workers_lock.release()

    def with_recordings(self, added: Sequence[DemoAnalysis]) -> Session:
        """A new session whose demonstrations are these and ``added``, and whose domain is
        learned again from all of them (a ``--domain`` file given at start is then no longer
        used). When no added recording has a recognised skill, the domain stays as it was.
        This session, its planner worker included, is left as it is; slow (learning), so
        the TUI calls it in a worker thread. Raises RecognitionError when nothing is learned."""
        analyses = [*self.analyses, *added]
        if not any(a.recognition.episodes for a in added):
            return replace(self, analyses=analyses, goal_atoms=dict(self.goal_atoms))
        learned, analyses = learn_from_analyses(analyses)
        return replace(
            self, analyses=analyses, schemas=learned.schemas,
            domain=build_domain(list(learned.schemas)), learned=learned,
            goal_atoms=dict(self.goal_atoms),
        )  # fmt: skip

    def with_goal(self, name: str, arrangement) -> Session:
        """A new session whose scenario has goal ``name`` (an arrangement read from a scene,
        :func:`batchlfd.plan.goal_scene.goal_from_recording`); the domain stays. A goal this
        session read from a scene before under that name is replaced; a goal of the
        scenario file is not (GoalSceneError)."""
        from batchlfd.plan.goal_scene import with_goal

        atoms = {g: a for g, a in self.goal_atoms.items() if g != name}
        scenario = self.scenario
        if name in self.scene_goals:
            scenario = replace(scenario, goals={g: a for g, a in scenario.goals.items() if g != name})
        return replace(self, scenario=with_goal(scenario, name, arrangement), goal_atoms=atoms,
                       scene_goals=tuple(dict.fromkeys((*self.scene_goals, name))))  # fmt: skip

    def demo_index(self, name: str) -> int | None:
        for i, a in enumerate(self.analyses):
            if a.demo.name == name:
                return i
        return None


def load_session(
    scenario: str = "thesis",
    demos: Sequence[str | Path] | None = None,
    domain: str | Path | None = None,
    planner: str = "pyperplan",
    request: str | None = None,
    robot: str | None = None,
) -> Session:
    """Analyse the demos (one kernel launch each), learn from them unless ``domain`` is given
    (a domain.pddl; the actions.json beside it supplies the schemas), and evaluate the robot
    side's initial state and every goal. With ``request`` (a request of the scenario, as
    ``refine`` writes them) both sides start from its scene: the Record screen records a
    demonstration of it. ``robot`` (a shipped robot or a robot table) replaces the
    scenario's own: the Rollouts screen's batches run it."""
    sc = with_robot(load_scenario(scenario), robot)
    if request is not None:
        if request not in sc.requests:
            known = ", ".join(sc.requests) or "none"
            raise ScenarioError(f"{sc.source or sc.name}: no request {request!r} (requests: {known})")
        sc = sc.for_goal(request)
    paths = list(demos) if demos else shipped_demos()
    analyses = [analyse(load_demonstration(p)) for p in paths]
    learned = None
    if domain is not None:
        problem = read_domain(domain)
        actions = Path(domain).parent / "actions.json"
        schemas = tuple(load_actions(actions)) if actions.exists() else ()
    else:
        learned, analyses = learn_from_analyses(analyses)
        schemas = learned.schemas
        problem = build_domain(list(schemas))
    session = Session(sc, analyses, schemas, problem, robot_init_state(sc), planner, learned)
    for g in session.goals:
        session.goal(g)
    return session
