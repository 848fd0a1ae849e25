"""No dead ends: the robot practises where it got stuck, and asks for what it cannot learn.

:func:`refine` is the library call behind ``batchlfd refine``:

1. Situations (:mod:`batchlfd.plan.situations`): the unsolvable stops of a results file and
   the scenario's goals that do not plan from their start, each checked to be a dead end for
   the given actions.
2. Practice (:mod:`batchlfd.execute.practice`): every situation that can be set up is tried
   in ``PracticeSettings.trials`` worlds at once, the robot executing relaxed plans
   (:func:`batchlfd.learn.practice.relaxed`); each executed action is a trial.
3. Learning: the physically successful trials are episodes of the robot's own, learned with
   Algorithm 1 and merged by support with the demonstrated actions
   (:mod:`batchlfd.learn.merge`: a practised literal or variant needs
   ``PracticeSettings.min_successes`` trials).
4. What closed: each situation is planned again with the refined actions, and a plan is
   executed from its scene (no perturbations) in a few worlds. What practice could not close
   becomes a request for a demonstration (:mod:`batchlfd.plan.requests`).
5. Soundness: the refined actions must still behave like the four-operator blocksworld
   (:func:`batchlfd.learn.soundness.check_bisimulation`); otherwise nothing is written.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from batchlfd.config import DEFAULT_PRACTICE, PracticeSettings
from batchlfd.errors import BatchLfdError
from batchlfd.learn.merge import merge
from batchlfd.learn.practice import Trial, practice_episodes
from batchlfd.learn.schema import ActionSchema
from batchlfd.plan.situations import Situation, from_results, from_scenario
from batchlfd.scene import Scenario

# Cube counts of the soundness check of a refined domain, and random states per count.
SOUNDNESS_CUBES = (3, 4, 6)
SOUNDNESS_SAMPLES = 40
# Worlds that execute a closing plan from its situation's scene (no perturbations).
VERIFY_WORLDS = 2


class RefineError(BatchLfdError):
    """Refinement cannot go on (names the cause)."""


@dataclass(frozen=True)
class Closure:
    """What became of one situation: ``status`` ``closed`` (a plan exists now; ``plan``, the
    actions practice added or widened that it uses in ``by``, and ``reached`` of ``runs``
    executions from the scene reached the goal), ``open`` (still no plan) or ``not set up``
    (no scene to practise in); ``trials`` and ``successes`` of practice there."""

    situation: Situation
    status: str
    plan: tuple[str, ...] = ()
    by: tuple[str, ...] = ()
    trials: int = 0
    successes: int = 0
    reached: int = 0
    runs: int = 0
    why: str = ""

    def to_json(self) -> dict:
        s = self.situation
        return {
            "situation": s.name, "goal": s.goal_name, "seen": s.seen, "where": s.where,
            "kinds": list(s.kinds), "texts": list(s.texts), "status": self.status,
            "plan": list(self.plan), "by": list(self.by), "trials": self.trials,
            "successes": self.successes, "reached": self.reached, "runs": self.runs,
            "why": self.why, "state": sorted(f"{p}({', '.join(a)})" for p, a in s.state),
        }  # fmt: skip


@dataclass
class RefineResult:
    schemas: list[ActionSchema]
    closures: list[Closure]
    trials: list[Trial]
    warnings: list[str] = field(default_factory=list)
    already_planning: list[Situation] = field(default_factory=list)

    @property
    def open(self) -> list[Closure]:
        return [c for c in self.closures if c.status != "closed"]


def refine(
    schemas: Sequence[ActionSchema],
    scenario: Scenario,
    results: dict | None = None,
    device: str = "cpu",
    seed: int = 0,
    settings: PracticeSettings = DEFAULT_PRACTICE,
    planner: str = "pyperplan",
    mode: str = "default",
    dt_ms: float = 4.0,
    progress: Callable[[str, int, int], None] | None = None,
    results_name: str = "results",
) -> RefineResult:
    """Practise every dead end of `results` and of `scenario`, learn, and say what closed
    (module docstring). ``progress(stage, done, total)`` hears of the practice trials;
    `results_name` (the file) is named in errors about the results."""
    from batchlfd.execute.practice import practise
    from batchlfd.learn.domain import build_domain
    from batchlfd.plan.planner import Planner

    names = scenario.cube_names
    base = Planner(build_domain(list(schemas)), names, planner)
    try:
        situations, already = _situations(scenario, results, base, results_name)
    finally:
        base.close()
    scenes = [_scene(s, scenario) for s in situations if s.scene(scenario) is not None]
    report = (lambda d, t: progress("practice", d, t)) if progress else None
    trials = practise(scenes, schemas, names, scenario.edges_m, scenario.robot.base_m, device,
                      seed, settings, planner, dt_ms=dt_ms, progress=report,
                      robot=scenario.robot.description)  # fmt: skip
    refined, warnings = merge([*schemas, *practice_episodes(trials, names, mode)], practice=settings)
    refined = _sound(refined, schemas, warnings)
    closures = _closures(situations, refined, trials, schemas, scenario, planner)
    closures = _verify(closures, refined, scenario, device, seed, planner, dt_ms, progress)
    return RefineResult(refined, closures, trials, warnings, already)


def _scene(s: Situation, scenario: Scenario):
    """The practice scene of a situation that has one (``Situation.scene``)."""
    from batchlfd.execute.practice import Scene

    pos, quat, observed = s.scene(scenario)
    held = s.held_cube() if s.arrangement is None else None
    return Scene(s.name, s.goal, pos, quat, observed=observed, state=s.state,
                 held=None if held is None else scenario.cube_names.index(held))


def _situations(scenario: Scenario, results, base, results_name: str) -> tuple[list[Situation], list[Situation]]:
    """The dead ends for the base actions (results first, most often seen first, then the
    scenario's), and the results' stops that plan with them (another domain's dead ends)."""
    from batchlfd.pipeline import robot_init_state
    from batchlfd.plan.problem import scenario_goal

    goals = {g: scenario_goal(scenario, g) for g in scenario.goals}
    starts = {g: robot_init_state(scenario.for_goal(g)) for g in scenario.goals}
    found = (from_results(results, scenario, goals.__getitem__, starts.__getitem__, results_name)
             if results else [])  # fmt: skip
    found += from_scenario(scenario, lambda st, g: base.plan(st, g).status == "unsolvable",
                           goals.__getitem__, starts.__getitem__)  # fmt: skip
    seen: set = set()
    unique = []
    for s in found:
        if (s.goal_name, s.state) not in seen:
            seen.add((s.goal_name, s.state))
            unique.append(s)
    dead, already = [], []
    for s, out in zip(unique, plan_all(base, unique), strict=True):
        if out.status == "unsolvable":
            dead.append(s)
        elif out.status in ("solved", "already-satisfied"):
            already.append(s)
        else:
            raise RefineError(f"planning situation {s.name} ({s.where}): {out.status}: {out.reason}")
    return dead, already


def plan_all(planner, situations: Sequence[Situation]) -> list:
    """Each situation's plan, the situations of one goal planned at once in the planner's
    worker processes."""
    by_goal: dict[frozenset, list[int]] = {}
    for k, s in enumerate(situations):
        by_goal.setdefault(s.goal, []).append(k)
    outs: list = [None] * len(situations)
    for goal, ks in by_goal.items():
        for k, out in zip(ks, planner.plan_many([situations[k].state for k in ks], goal), strict=True):
            outs[k] = out
    return outs


def _unsound(schemas: Sequence[ActionSchema]) -> tuple[str, set[str]] | None:
    """The first way the actions differ from the four-operator blocksworld, and the names of
    the actions involved (those of its skill that apply there to its cubes, or of its skill
    when none does), or None."""
    from batchlfd.learn.soundness import atoms_of, check_bisimulation
    from batchlfd.learn.symbolic import applicable

    for n in SOUNDNESS_CUBES:
        cubes = [f"c{i}" for i in range(n)]
        problems = check_bisimulation(schemas, cubes, SOUNDNESS_SAMPLES, seed=n)
        if problems:
            p = problems[0]
            skill, args = p.key
            state = atoms_of([p.state], cubes)[0]
            mine = [sc for sc in schemas if sc.skill == skill]
            involved = {sc.name for sc in mine
                        if len(sc.parameters) == len(args) and applicable(sc, args, state)}  # fmt: skip
            return f"on {n} cubes: {p.problem}", involved or {sc.name for sc in mine}
    return None


def _sound(refined: list[ActionSchema], base: Sequence[ActionSchema], warnings: list[str]):
    """The refined actions, less what practice added that the four-operator blocksworld
    refutes: a practised variant that applies where blocksworld forbids its skill (or leads
    elsewhere) is left out, a demonstrated action practice widened so goes back to what was
    demonstrated; each with a warning. Raises RefineError if the demonstrated actions
    themselves are not sound."""
    before = {s.name: s for s in base}
    out = list(refined)
    while (found := _unsound(out)) is not None:
        problem, involved = found
        suspects = [s for s in out if s.name in involved and before.get(s.name) != s]
        if not suspects:
            raise RefineError(f"the demonstrated actions are not sound {problem}")
        for s in suspects:
            if s.name in before:
                out[out.index(s)] = before[s.name]
                warnings.append(f"{s.name}: practice's widening undone: the actions would not "
                                f"be sound {problem}")  # fmt: skip
            else:
                out.remove(s)
                warnings.append(f"{s.name} ({s.support_by_origin()['practice']} trials) left out: "
                                f"the actions would not be sound {problem}")  # fmt: skip
    return out


def _closures(situations, refined, trials, base, scenario, planner) -> list[Closure]:
    from batchlfd.learn.domain import build_domain
    from batchlfd.plan.planner import Planner

    before = {s.name: s.canonical() for s in base}
    changed = {s.name for s in refined if before.get(s.name) != s.canonical()}
    p = Planner(build_domain(refined), scenario.cube_names, planner)
    out = []
    try:
        results = plan_all(p, situations)
    finally:
        p.close()
    for s, res in zip(situations, results, strict=True):
        mine = [t for t in trials if t.situation == s.name]
        counts = {"trials": len(mine), "successes": sum(t.ok for t in mine)}
        if res.status == "solved":
            steps = tuple(st.text() for st in res.plan)
            by = tuple(sorted({st.action for st in res.plan if st.action in changed}))
            out.append(Closure(s, "closed", steps, by, **counts))
        elif s.scene(scenario) is None:
            out.append(Closure(s, "not set up", why=unset_reason(s), **counts))
        elif not mine:
            out.append(Closure(s, "open", why="not practised", **counts))
        else:
            fails = sorted({t.failure for t in mine if t.failure})
            why = "practice found no way to the goal" + (
                f" (failed trials: {'; '.join(fails[:3])})" if fails else "")
            out.append(Closure(s, "open", why=why, **counts))
    return out


def unset_reason(s: Situation) -> str:
    """Why no scene shows a situation."""
    if s.held_cube() is not None:
        return ("a cube is in the gripper: the results kept no poses of the stop, or the cube "
                "cannot be stood where it was held")  # fmt: skip
    if "resting on nothing" in s.kinds:
        return ("a cube rests on nothing (tilted, in a pile): no arrangement shows it, and the "
                "results kept no poses of the stop")  # fmt: skip
    if "out of reach" in s.kinds:
        return "a cube is out of the robot's reach: no arrangement in its area shows it"
    return "no arrangement shows this state"


def _verify(closures, refined, scenario, device, seed, planner, dt_ms, progress) -> list[Closure]:
    """Execute each closing plan from its scene in ``VERIFY_WORLDS`` worlds (no
    perturbations, error handling on): how often the refined actions reach the goal."""
    from dataclasses import replace

    from batchlfd.execute.practice import run_scenes

    names = scenario.cube_names
    todo = [c for c in closures if c.status == "closed" and c.situation.scene(scenario) is not None]
    if not todo:
        return closures
    scenes = [_scene(c.situation, scenario) for c in todo]
    report = (lambda d, t: progress("verify", d, t)) if progress else None
    reached = run_scenes(scenes, refined, names, scenario.edges_m, scenario.robot.base_m, device,
                         seed, VERIFY_WORLDS, planner, dt_ms=dt_ms, progress=report,
                         robot=scenario.robot.description)  # fmt: skip
    by_name = {c.situation.name: c for c in todo}
    out = []
    for c in closures:
        if c.situation.name in by_name:
            got = reached[c.situation.name]
            c = replace(c, reached=sum(got), runs=len(got))
        out.append(c)
    return out
