"""The robot's own trials: relaxed plans executed from dead-end scenes, in many worlds at once.

Each scene (a dead end, set up in simulation; one with a cube in the gripper has that cube
taken and lifted where it stands first) is tried in ``trials`` worlds, its cubes
jittered per world by up to ``PracticeSettings.jitter_m`` (a scene of observed poses, where
cubes may lean on each other, is shifted as a whole). Every world plans with the relaxed
actions (:func:`batchlfd.learn.practice.relaxed`; in a scene where a cube rests on nothing,
also with where a cube rests left open) towards the goal the robot was after and runs the
Fig. 3 loop (no perturbations: the trials are of the skills themselves);
every action it executes becomes a :class:`~batchlfd.learn.practice.Trial` with the observed
states before and after and its physical verdict. Scenes of one goal run as one batch, a
world that stops taking the next trial.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from batchlfd.config import DEFAULT_PRACTICE, PracticeSettings
from batchlfd.learn.practice import Trial, physical_failure, relaxed
from batchlfd.learn.schema import ActionSchema
from batchlfd.learn.symbolic import applicable
from batchlfd.plan.solve import PlanStep
from batchlfd.symbols import Atom, State, resting_on_nothing

# A practice plan is short (a dead end a few moves from the goal): more actions than this, or
# more replans, and the trial run stops (its transitions so far still count).
PRACTICE_MAX_ACTIONS = 16
PRACTICE_MAX_REPLANS = 3


@dataclass(frozen=True)
class Scene:
    """A dead end set up in simulation: its name, the goal the robot was after, the cubes'
    poses in the robot's workspace frame, (n, 3) [m] and (n, 4) (x, y, z, w); whether they
    were observed (not realised from an arrangement), and the observed state of the dead
    end, where known: where a cube rests on nothing in it, practice leaves the support
    preconditions open (:func:`batchlfd.learn.practice.relaxed`). ``held``: the index of
    a cube the dead end had in the gripper; the scene stands it on what it was held over,
    and each world takes it there and lifts it straight up (``SkillKind.TAKE``) before the
    trials begin."""

    name: str
    goal: frozenset[Atom]
    cube_pos_m: np.ndarray
    cube_quat_xyzw: np.ndarray
    observed: bool = False  # poses seen at a dead end (cubes may lean): jittered as a whole
    state: State | None = None
    held: int | None = None


def practise(
    scenes: Sequence[Scene],
    schemas: Sequence[ActionSchema],
    cube_names: Sequence[str],
    edges_m: np.ndarray,
    base_m=(0.0, 0.0, 0.0),
    device: str = "cpu",
    seed: int = 0,
    settings: PracticeSettings = DEFAULT_PRACTICE,
    planner: str = "pyperplan",
    max_worlds: int | None = None,
    dt_ms: float = 4.0,
    progress: Callable[[int, int], None] | None = None,
    robot: str = "a0509",
) -> list[Trial]:
    """Try every scene ``settings.trials`` times with the relaxed actions (a goal with fewer
    trials than the worlds simulated at once gets a few more); returns the trials in scene
    order. `max_worlds` caps the worlds simulated at once (default: the trials of the goal
    with the most scenes); `robot` the robot that practises (a name or a robot table)."""
    domains = [relaxed(schemas), relaxed(schemas, support=True)]
    skill_of = {s.name: s.skill for s in domains[0]}
    index = {c: i for i, c in enumerate(cube_names)}
    edges = np.asarray(edges_m, dtype=np.float64)
    out: dict[int, list[Trial]] = {k: [] for k in range(len(scenes))}

    def record(k: int, t) -> None:
        skill = skill_of[t.step.action]
        moved = index[t.step.args[0]]
        onto = index[t.step.args[1]] if skill == "stack" else -1
        failure = physical_failure(
            skill, moved, onto, t.status, t.poses_before.cube_pos_m, t.poses_after.cube_pos_m,
            t.poses_after.held, edges, settings.moved_m,
        )  # fmt: skip
        out[k].append(Trial(scenes[k].name, len(out[k]), skill, tuple(t.step.args), t.before,
                            t.after, failure))  # fmt: skip

    openings = [opened(domains[0], domains[1], cube_names, sc.state) if sc.state else ()
                for sc in scenes]  # fmt: skip
    support_open = [int(bool(sc.state and resting_on_nothing(sc.state, cube_names))) for sc in scenes]
    _run(scenes, domains, support_open, cube_names, edges, base_m,
         device, seed, settings.trials, planner, max_worlds, dt_ms, progress, settings.jitter_m,
         record, robot, openings)  # fmt: skip
    return [t for k in range(len(scenes)) for t in out[k]]


def opened(
    plain: Sequence[ActionSchema], loose: Sequence[ActionSchema], cube_names: Sequence[str],
    state: State,
) -> tuple[PlanStep, ...]:  # fmt: skip
    """The ground actions on a cube resting on nothing in `state` that `loose` (the support
    left open) allows there and `plain` does not: a scene's trials begin with these, one each
    in turn (such a cube is what no plan of the plain relaxed actions touches)."""
    unsupported = set(resting_on_nothing(state, cube_names))
    out = []
    for a, b in zip(plain, loose, strict=True):
        for args in itertools.permutations(cube_names, len(b.parameters)):
            if args[0] in unsupported and applicable(b, args, state) and not applicable(a, args, state):
                out.append(PlanStep(b.name, args))
    return tuple(out)


def _take_in_place(sim, cube: np.ndarray, max_steps: int) -> np.ndarray:
    """Every world takes its cube `cube[w]` where it lies and lifts it straight up (TAKE):
    a scene that begins with that cube in the gripper, over what it stood on. Returns the
    worlds (W,) bool where it did: the skill done, that cube in the hand."""
    from batchlfd.kernels.skills import SkillKind, SkillStatus

    w = sim.world_count
    sim.command(np.full(w, int(SkillKind.TAKE)), cube, np.zeros(w, np.int32), np.zeros((w, 2)))
    status = sim.run(max_steps, until="all")
    return (status == SkillStatus.DONE) & (sim.observe().held == cube)


def run_scenes(
    scenes: Sequence[Scene],
    schemas: Sequence[ActionSchema],
    cube_names: Sequence[str],
    edges_m: np.ndarray,
    base_m=(0.0, 0.0, 0.0),
    device: str = "cpu",
    seed: int = 0,
    worlds: int = 2,
    planner: str = "pyperplan",
    dt_ms: float = 4.0,
    progress: Callable[[int, int], None] | None = None,
    jitter_m: float = DEFAULT_PRACTICE.jitter_m,
    robot: str = "a0509",
) -> dict[str, list[bool]]:
    """Execute each scene's goal with `schemas` as they are (no relaxation, no
    perturbations, error handling on) in `worlds` worlds; whether each run reached it, by
    scene name."""
    return _run(scenes, [schemas], [0] * len(scenes), cube_names,
                np.asarray(edges_m, dtype=np.float64), base_m, device, seed, worlds, planner, None,
                dt_ms, progress, jitter_m, None, robot)  # fmt: skip


def _run(scenes, domains, domain_of, cube_names, edges, base_m, device, seed, per_scene, planner,
         max_worlds, dt_ms, progress, jitter_m, record, robot, openings=None) -> dict[str, list[bool]]:  # fmt: skip
    """Each scene in `per_scene` worlds or more, scenes of one goal and domain (the actions
    ``domains[domain_of[k]]`` for scene k) in one batch; `record(k, transition)` hears of
    every executed action of scene k; the i-th run of scene k begins with action
    ``openings[k][i % len]`` where it has any. Returns the runs' successes."""
    from batchlfd.execute.execution import BatchExecutor
    from batchlfd.execute.sim.worlds import ArmWorlds, SimConfig
    from batchlfd.execute.stats import ACTION_BUDGET_S, SETTLE_S, rollout_uniform
    from batchlfd.kernels.evaluator import PredicateEvaluator
    from batchlfd.learn.domain import build_domain
    from batchlfd.plan.planner import Planner

    reached: dict[str, list[bool]] = {sc.name: [] for sc in scenes}
    if not scenes or per_scene < 1:
        return reached
    by_goal: dict[tuple, list[int]] = {}
    for k, sc in enumerate(scenes):  # a scene with a cube in the gripper is set up apart
        by_goal.setdefault((sc.goal, domain_of[k], sc.held is not None), []).append(k)
    largest = max(len(v) for v in by_goal.values()) * per_scene
    slots = min(largest, max_worlds or largest)
    config = SimConfig.with_step(dt_ms / 1e3, robot=robot)
    sim = ArmWorlds(edges, slots, device=device, config=config)
    evaluator = PredicateEvaluator(edges, base_m, device=device)
    steps_per_action = round(ACTION_BUDGET_S / config.dt_s)

    def count_of(ks: list[int], held: bool) -> int:
        """Trials of a group: every world of the simulation runs one (a goal with fewer
        trials than worlds gets a few more of its scenes'); a group set up with a cube in
        the gripper runs in whole batches, as the set-up cannot follow a refill."""
        n = max(len(ks) * per_scene, slots)
        return -(-n // slots) * slots if held else n

    total = sum(count_of(ks, held) for (_g, _d, held), ks in by_goal.items())
    done_before = 0
    planners = {d: Planner(build_domain(list(domains[d])), cube_names, planner)
                for d in sorted(set(domain_of))}  # fmt: skip
    try:
        for (goal, d, held), ks in by_goal.items():
            schemas, plan = domains[d], planners[d]
            count = count_of(ks, held)
            scene_of = np.array(ks)[np.arange(count) // per_scene % len(ks)]
            pos = np.stack([scenes[k].cube_pos_m for k in scene_of]).astype(np.float64)
            quat = np.stack([scenes[k].cube_quat_xyzw for k in scene_of]).astype(np.float64)
            u = rollout_uniform(seed, np.arange(done_before, done_before + count), 2 * len(edges))
            shift = (2.0 * u.reshape(count, len(edges), 2) - 1.0) * jitter_m
            whole = np.array([scenes[k].observed for k in scene_of])
            shift[whole] = shift[whole][:, :1]  # an observed scene moves as one
            pos[:, :, :2] += shift
            batches = [np.arange(b, b + slots) for b in range(0, count, slots)] if held else [np.arange(count)]
            for rows in batches:
                sim.reset(pos[rows[:slots]], quat[rows[:slots]])
                # A world whose set-up did not leave the cube in the hand runs on, but its
                # trials and its run are not the scene's: they began from another state.
                set_up = np.ones(len(rows), bool)
                if held:
                    set_up = _take_in_place(sim, np.array([scenes[k].held for k in scene_of[rows]]),
                                            steps_per_action)  # fmt: skip
                on_transition = None
                if record is not None:
                    def on_transition(t, of=scene_of[rows], ok=set_up):
                        if ok[t.rollout]:
                            record(int(of[t.rollout]), t)
                first = None
                if openings is not None and any(openings[k] for k in ks):
                    def first(r, rows=rows, of=scene_of[rows]):
                        ways = openings[int(of[r])]
                        return ways[int(rows[r]) % per_scene % len(ways)] if ways else None
                ex = BatchExecutor(
                    sim, plan, schemas, evaluator, None, error_handling=True,
                    max_replans=PRACTICE_MAX_REPLANS, max_actions=PRACTICE_MAX_ACTIONS,
                    steps_per_action=steps_per_action,
                    settle_steps=round(SETTLE_S / config.dt_s), on_transition=on_transition,
                    openings=first,
                )  # fmt: skip
                report = None
                if progress is not None:
                    report = lambda d, _t, base=done_before + int(rows[0]): progress(base + d, total)  # noqa: E731
                starts = (pos[rows], quat[rows]) if len(rows) > slots else None
                logs = ex.run(goal, progress=report, starts=starts)
                for r, log in enumerate(logs):
                    if set_up[r]:
                        reached[scenes[int(scene_of[rows[r]])].name].append(bool(log.success))
            done_before += count
    finally:
        for p in planners.values():
            p.close()
    return reached
