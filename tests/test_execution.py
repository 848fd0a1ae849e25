"""The monitor's decisions (Fig. 3), on a kinematic stand-in for the physics and on Newton."""

from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from batchlfd.execute.execution import BatchExecutor
from batchlfd.execute.sim.worlds import Observation
from batchlfd.kernels.evaluator import PredicateEvaluator
from batchlfd.kernels.skills import SkillKind, SkillStatus
from batchlfd.learn.domain import build_domain
from batchlfd.pipeline import learn_from_files
from batchlfd.plan.planner import Planner
from batchlfd.plan.problem import scenario_goal
from batchlfd.report import event_line
from batchlfd.scenario import load_scenario
from batchlfd.symbols import dead_end_situations

DEMOS = sorted(Path(str(resources.files("batchlfd.scenarios").joinpath("demos"))).glob("thesis-goal*.jsonl"))
CARRY = np.array([0.17, 0.0, 0.2])


class KinematicWorlds:
    """Skills succeed exactly (cubes teleport); ``faults[(world, action_no)]`` runs after an action."""

    def __init__(self, scenario, world_count, faults=None, glitches=0, glitch_worlds=None):
        self.edge = 0.05
        self.world_count = world_count
        self.cube_count = len(scenario.cube_names)
        self.pos = np.repeat(scenario.robot_start.positions(scenario.cube_names)[None], world_count, 0)
        self.held = np.full(world_count, -1)
        self.actions = np.zeros(world_count, int)
        self.faults = faults or {}
        self.step_count = 0
        self.commands = []
        self.resets = []  # the worlds of every reset
        self.glitches = glitches  # the first observations show blue 8 mm above red (tracking error)
        self.glitch_worlds = slice(None) if glitch_worlds is None else list(glitch_worlds)
        z = np.zeros(world_count, int)
        self.pending = (z, z, z, np.zeros((world_count, 2)))  # no command yet

    def command(self, kind, a, b, xy):
        self.pending = (kind.copy(), a.copy(), b.copy(), xy.copy())

    def reset_worlds(self, worlds, pos, quat):
        self.pos[worlds] = pos
        self.held[worlds] = -1
        self.actions[worlds] = 0
        self.resets.append(sorted(int(w) for w in worlds))

    def run(self, max_steps, until="all"):
        kind, a, b, xy = self.pending
        self.pending = (np.zeros_like(kind), a, b, xy)
        if kind.any():
            self.commands.append(kind.copy())
        for w in np.flatnonzero(kind):
            self.apply(w, kind[w], a[w], b[w], xy[w])
        self.step_count += max_steps
        return np.where(kind != 0, SkillStatus.DONE, SkillStatus.IDLE)

    def apply(self, w, kind, a, b, xy):
        k = SkillKind(int(kind))
        if k in (SkillKind.PICK, SkillKind.UNSTACK):
            self.pos[w, a] = CARRY
            self.held[w] = a
        elif k == SkillKind.STACK:
            self.pos[w, a] = self.pos[w, b] + [0, 0, self.edge]
            self.held[w] = -1
        else:
            self.pos[w, a] = [xy[0], xy[1], self.edge / 2]
            self.held[w] = -1
        self.actions[w] += 1
        fault = self.faults.get((int(w), int(self.actions[w])))
        if fault:
            fault(self, w)

    def observe(self):
        w = self.world_count
        pos = self.pos.copy()
        if self.glitches > 0:
            self.glitches -= 1
            pos[self.glitch_worlds, 2, 2] += 0.008
        return Observation(pos, np.tile([0, 0, 0, 1.0], (w, self.cube_count, 1)),
                   np.tile(CARRY, (w, 1)), self.held >= 0, self.held.copy(), np.isfinite(self.pos).all(axis=(1, 2)))


class TimedWorlds(KinematicWorlds):
    """Each action of world w takes ``durations[w]`` steps (``None``: it never ends); ``run``
    advances like `ArmWorlds.run`, so each world keeps its own pace."""

    def __init__(self, scenario, durations, **kwargs):
        super().__init__(scenario, len(durations), **kwargs)
        self.durations = durations
        self.remaining = np.zeros(len(durations))
        self.current = [None] * len(durations)
        self.starts = []  # (step count, world) of every command

    def command(self, kind, a, b, xy):
        for w in np.flatnonzero(kind):
            self.remaining[w] = np.inf if self.durations[w] is None else self.durations[w]
            self.current[w] = (kind[w], a[w], b[w], xy[w].copy())
            self.starts.append((self.step_count, int(w)))

    def run(self, max_steps, until="all"):
        running = self.remaining > 0
        steps = min(max_steps, self.remaining[running].min()) if until == "any" else max_steps
        self.step_count += int(steps)
        self.remaining[running] -= steps
        for w in np.flatnonzero(running & (self.remaining <= 0)):
            self.apply(w, *self.current[w])
        status = np.where(self.remaining > 0, SkillStatus.RUNNING, SkillStatus.DONE)
        return np.where([c is not None for c in self.current], status, SkillStatus.IDLE)

    def reset_worlds(self, worlds, pos, quat):
        super().reset_worlds(worlds, pos, quat)
        self.remaining[worlds] = 0
        for w in worlds:
            self.current[w] = None


@pytest.fixture(scope="module")
def setup():
    scenario = load_scenario("thesis")
    schemas = learn_from_files(DEMOS)[0].schemas
    planner = Planner(build_domain(schemas), scenario.cube_names, "pyperplan")
    evaluator = PredicateEvaluator(scenario.edges_m)
    return scenario, schemas, planner, evaluator


def knock_top_cube_off(worlds, w):
    """Someone takes the green cube off the yellow one and puts it on the table."""
    worlds.pos[w, 1] = [0.6, -0.3, 0.025]


def test_goal_reached_without_faults_and_world_stops(setup):
    scenario, schemas, planner, evaluator = setup
    worlds = KinematicWorlds(scenario, 2)
    logs = BatchExecutor(worlds, planner, schemas, evaluator).run(scenario_goal(scenario, "goal3"))
    assert [log.outcome for log in logs] == ["success", "success"]
    assert all(log.actions == 6 and log.replans == 0 for log in logs)
    # The world stops when the goal holds: nothing is commanded after the sixth action.
    assert len(worlds.commands) == 6


def test_already_satisfied_goal_runs_no_action(setup):
    scenario, schemas, planner, evaluator = setup
    worlds = KinematicWorlds(scenario, 1)
    goal = frozenset({("is_above", ("blue", "red"))})  # true at the start
    logs = BatchExecutor(worlds, planner, schemas, evaluator).run(goal)
    assert logs[0].outcome == "success" and logs[0].actions == 0 and worlds.commands == []


def test_failed_precondition_replans_from_the_observed_state(setup):
    scenario, schemas, planner, evaluator = setup
    # goal3's plan starts pick(green), stack(green, yellow), unstack(blue, red), ...
    worlds = KinematicWorlds(scenario, 2, faults={(1, 2): knock_top_cube_off})
    logs = BatchExecutor(worlds, planner, schemas, evaluator).run(scenario_goal(scenario, "goal3"))
    ok, hit = logs
    assert ok.outcome == "success" and ok.replans == 0
    assert hit.outcome == "success" and hit.replans == 1
    checks = [e for e in hit.events if e["kind"] == "check" and not e["ok"]]
    assert checks and checks[0]["check"] in ("pre", "post")
    assert any("green" in f for f in checks[0]["failed"])
    replan = [e for e in hit.events if e["kind"] == "plan"][1]
    assert replan["plan"][0] == "pick(green)"  # planned from where green really is


class OneBadLook(KinematicWorlds):
    """The observation right after action ``after`` shows the held cube on the table, as a
    tracker glitch would; the next look is right again."""

    def __init__(self, scenario, after: int):
        super().__init__(scenario, 1)
        self.after, self.bad_looks = after, 0

    def observe(self):
        obs = super().observe()
        if self.actions[0] == self.after and self.bad_looks == 0 and self.held[0] >= 0:
            self.bad_looks += 1
            obs.cube_pos_m[0, self.held[0]] = [0.6, 0.3, 0.025]
        return obs


def test_a_check_failed_on_one_look_is_believed_only_on_a_second(setup):
    """pick(green)'s postconditions fail on one glitched observation: the world looks again
    and goes on, spending no replan; the check event says it took two looks and what the
    first found. A real failure (green knocked off) still replans (the test above)."""
    scenario, schemas, planner, evaluator = setup
    worlds = OneBadLook(scenario, after=1)  # goal3 starts with pick(green)
    logs = BatchExecutor(worlds, planner, schemas, evaluator).run(scenario_goal(scenario, "goal3"))
    assert worlds.bad_looks == 1
    assert logs[0].outcome == "success" and logs[0].replans == 0 and logs[0].actions == 6
    (second,) = [e for e in logs[0].events if e["kind"] == "check" and e.get("looks") == 2]
    assert second["ok"] and second["check"] == "post" and second["action"] == "pick(green)"
    assert "is_on_table(green, table) expected false" in second["first_look_failed"]
    # Believed at once, the same glitch costs a replan.
    worlds = OneBadLook(scenario, after=1)
    logs = BatchExecutor(worlds, planner, schemas, evaluator, confirm_checks=False).run(
        scenario_goal(scenario, "goal3"))
    assert logs[0].replans == 1


def test_the_action_limit_leaves_room_for_the_replan_budget(setup):
    scenario, schemas, planner, evaluator = setup
    ex = BatchExecutor(KinematicWorlds(scenario, 1), planner, schemas, evaluator, max_replans=5)
    assert ex.max_actions == 6 * 2 * 4  # six plans of at most two actions a cube


def test_one_inconsistent_observation_is_looked_at_again(setup):
    scenario, schemas, planner, evaluator = setup
    worlds = KinematicWorlds(scenario, 1, glitches=1)
    logs = BatchExecutor(worlds, planner, schemas, evaluator).run(scenario_goal(scenario, "goal3"))
    plans = [e for e in logs[0].events if e["kind"] == "plan"]
    assert plans[0]["status"] == "unsolvable"  # blue seen hovering: no action applies
    assert plans[1]["status"] == "solved"
    assert logs[0].outcome == "success"


def test_persistently_inconsistent_observations_are_unsolvable(setup):
    scenario, schemas, planner, evaluator = setup
    worlds = KinematicWorlds(scenario, 1, glitches=100)
    logs = BatchExecutor(worlds, planner, schemas, evaluator).run(scenario_goal(scenario, "goal3"))
    assert logs[0].outcome == "unsolvable"
    assert worlds.commands == []
    stop = logs[0].events[-1]
    assert stop["seen_kinds"] == ["resting on nothing"]  # blue, 8 mm above red
    assert stop["seen"] == ["blue is seen resting on nothing"]


def test_a_dead_end_must_outlast_the_settle_time(setup):
    """A cube seen in the air (as when a displacement slides it off a tower) shows no plan
    for a moment; the world looks again as time passes, and plans once the scene is seen
    whole, instead of stopping "unsolvable" after two looks at the same moment."""
    scenario, schemas, planner, evaluator = setup
    worlds = KinematicWorlds(scenario, 1, glitches=3)
    logs = BatchExecutor(worlds, planner, schemas, evaluator, settle_steps=1000).run(
        scenario_goal(scenario, "goal3")
    )
    plans = [e["status"] for e in logs[0].events if e["kind"] == "plan"]
    assert plans[:2] == ["unsolvable", "solved"]  # the looks of one wait are logged once
    assert logs[0].outcome == "success"
    # One that persists stops once the settle time has passed.
    worlds = KinematicWorlds(scenario, 1, glitches=100)
    logs = BatchExecutor(worlds, planner, schemas, evaluator, settle_steps=1000).run(
        scenario_goal(scenario, "goal3")
    )
    assert logs[0].outcome == "unsolvable" and worlds.step_count >= 1000
    assert worlds.commands == []  # the arm did nothing meanwhile


def test_a_dead_end_after_a_plan_is_unsolvable_not_a_spent_replan_budget(setup):
    """A cube pushed out of reach mid-plan: the world waits out the settle time, looking
    again many times, and stops unsolvable; the looks are one replan, not many."""
    scenario, schemas, planner, evaluator = setup

    def push_away(worlds, w):
        worlds.pos[w, 2] = [0.95, 0.0, 0.025]  # blue beyond 0.9 m

    worlds = KinematicWorlds(scenario, 1, faults={(0, 3): push_away})
    logs = BatchExecutor(worlds, planner, schemas, evaluator, max_replans=2, settle_steps=1000).run(
        scenario_goal(scenario, "goal3")
    )
    assert logs[0].outcome == "unsolvable" and logs[0].replans == 1
    assert logs[0].events[-1]["seen_kinds"] == ["out of reach"]
    # The stop keeps the true poses, for practice to set the very scene up.
    poses = logs[0].events[-1]["poses"]
    assert set(poses) == set(scenario.cube_names)
    assert logs[0].events[-1]["held"] == "blue"  # this fake world pushed blue from the hand
    assert poses["blue"][:3] == pytest.approx([0.95, 0.0, 0.025]) and len(poses["blue"]) == 7


def test_a_world_waiting_on_a_dead_end_looks_again_while_others_act(setup):
    """World 1 first sees blue hovering (three looks); world 0's actions take 3,000 steps.
    World 1 looks again every tenth of the settle time, not only when world 0's action ends,
    so it plans and starts within the settle time instead of stopping at its second look."""
    scenario, schemas, planner, evaluator = setup
    worlds = TimedWorlds(scenario, [3000, 3000], glitches=3, glitch_worlds=[1])
    logs = BatchExecutor(worlds, planner, schemas, evaluator, settle_steps=1000).run(
        scenario_goal(scenario, "goal3")
    )
    assert [log.outcome for log in logs] == ["success", "success"]
    first_start = {w: step for step, w in reversed(worlds.starts)}
    assert first_start[0] == 0 and 0 < first_start[1] < 1000


def test_open_loop_does_not_recover(setup):
    scenario, schemas, planner, evaluator = setup
    worlds = KinematicWorlds(scenario, 1, faults={(0, 2): knock_top_cube_off})
    goal = scenario_goal(scenario, "goal3")
    logs = BatchExecutor(worlds, planner, schemas, evaluator, error_handling=False).run(goal)
    assert logs[0].outcome == "goal-not-reached" and logs[0].actions == 6
    # The stop says what was left undone: the true final state against the goal.
    stop = logs[0].events[-1]
    assert stop["kind"] == "stop" and stop["goal_unmet"]
    assert stop["goal_met"] + len(stop["goal_unmet"]) == len(goal)
    assert "goal not met: " in event_line(stop)


def test_a_successful_stop_meets_every_goal_atom(setup):
    scenario, schemas, planner, evaluator = setup
    goal = scenario_goal(scenario, "goal3")
    logs = BatchExecutor(KinematicWorlds(scenario, 1), planner, schemas, evaluator).run(goal)
    stop = logs[0].events[-1]
    assert logs[0].outcome == "success" and stop["goal_unmet"] == [] and stop["goal_met"] == len(goal)


def test_replan_budget_is_enforced(setup):
    scenario, schemas, planner, evaluator = setup
    faults = {(0, k): knock_top_cube_off for k in range(2, 40)}  # green never stays on yellow
    worlds = KinematicWorlds(scenario, 1, faults=faults)
    logs = BatchExecutor(worlds, planner, schemas, evaluator, max_replans=2).run(scenario_goal(scenario, "goal3"))
    assert logs[0].outcome == "replan-budget"


class UndoesEachFirstStack(KinematicWorlds):
    """Someone takes each cube off the one it was first stacked on and puts it aside: one
    fault after another, each undoing one step of the tower."""

    def __init__(self, scenario, world_count):
        super().__init__(scenario, world_count)
        self.undone = set()

    def apply(self, w, kind, a, b, xy):
        super().apply(w, kind, a, b, xy)
        if SkillKind(int(kind)) == SkillKind.STACK and int(a) not in self.undone:
            self.pos[w, a] = [0.6, -0.3 + 0.12 * len(self.undone), 0.025]
            self.undone.add(int(a))


def test_the_replan_budget_counts_replans_since_the_goal_last_came_closer(setup):
    """Three faults, each recovered from with the tower one cube higher before the next: a
    budget of two replans is not spent, as two replans in a row without progress are not."""
    scenario, schemas, planner, evaluator = setup
    worlds = UndoesEachFirstStack(scenario, 1)
    logs = BatchExecutor(worlds, planner, schemas, evaluator, max_replans=2).run(scenario_goal(scenario, "goal3"))
    assert logs[0].outcome == "success" and logs[0].replans == len(worlds.undone) == 3


class TakesTheTowerDown(KinematicWorlds):
    """Once blue is on green on yellow, someone takes the tower down (a setback); then, as
    it is built again, the stacks in `undo` (counted from the first) are undone one by one:
    faults one after another while the tower grows again, below what it had reached."""

    def __init__(self, scenario, undo=(3, 5), every=False):
        super().__init__(scenario, 1)
        self.names = list(scenario.cube_names)
        self.undo, self.every, self.stacks = set(undo), every, 0

    def aside(self, w, *cubes):
        for k, c in enumerate(cubes):
            self.pos[w, self.names.index(c)] = [0.6, -0.3 + 0.12 * k, 0.025]

    def apply(self, w, kind, a, b, xy):
        super().apply(w, kind, a, b, xy)
        if SkillKind(int(kind)) != SkillKind.STACK:
            return
        self.stacks += 1
        if self.names[int(a)] == "blue" and (self.every or self.stacks == 2):
            self.aside(w, "green", "blue")
        elif self.stacks in self.undo:
            self.aside(w, self.names[int(a)])


def test_the_replan_budget_measures_progress_from_the_last_setback(setup):
    """After the tower is taken down, building it up again is progress although it stays
    below what it had reached: two faults during the rebuild, each recovered from with the
    tower one cube higher, do not spend a budget of two replans with the setback's own."""
    scenario, schemas, planner, evaluator = setup
    worlds = TakesTheTowerDown(scenario)
    logs = BatchExecutor(worlds, planner, schemas, evaluator, max_replans=2).run(scenario_goal(scenario, "goal3"))
    assert logs[0].outcome == "success" and logs[0].replans == 3 and worlds.stacks == 7


def test_a_loop_that_undoes_its_progress_ends_at_the_action_limit(setup):
    """A tower taken down each time it reaches three cubes grows again after every setback,
    so the replan budget never runs out: the action limit ends the loop."""
    scenario, schemas, planner, evaluator = setup
    worlds = TakesTheTowerDown(scenario, undo=(), every=True)
    ex = BatchExecutor(worlds, planner, schemas, evaluator, max_replans=2)
    logs = ex.run(scenario_goal(scenario, "goal3"))
    assert logs[0].outcome == "action-limit" and logs[0].actions == ex.max_actions
    assert logs[0].replans >= 3  # more than the budget, each after a setback
    assert logs[0].events[-1]["reason"] == f"the limit of {ex.max_actions} actions, goal not reached"


def test_a_spent_replan_budget_says_how_close_the_goal_came(setup):
    scenario, schemas, planner, evaluator = setup
    faults = {(0, k): knock_top_cube_off for k in range(2, 40)}  # green never stays on yellow
    logs = BatchExecutor(KinematicWorlds(scenario, 1, faults=faults), planner, schemas, evaluator,
                         max_replans=2).run(scenario_goal(scenario, "goal3"))  # fmt: skip
    stop = logs[0].events[-1]
    assert logs[0].outcome == "replan-budget" and logs[0].replans == 3
    goal = scenario_goal(scenario, "goal3")
    assert stop["reason"].startswith("2 replans since the goal last came closer (") and f"of {len(goal)} goal atoms)" in stop["reason"]


def test_unreachable_cube_makes_the_world_unsolvable(setup):
    scenario, schemas, planner, evaluator = setup

    def push_away(worlds, w):
        worlds.pos[w, 2] = [0.95, 0.0, 0.025]  # blue beyond 0.9 m

    worlds = KinematicWorlds(scenario, 1, faults={(0, 3): push_away})
    logs = BatchExecutor(worlds, planner, schemas, evaluator).run(scenario_goal(scenario, "goal3"))
    assert logs[0].outcome == "unsolvable"
    assert "blue out of the robot's reach" in logs[0].events[-1]["reason"]
    assert logs[0].events[-1]["seen_kinds"] == ["out of reach"]


def test_a_cube_left_touching_another_sideways_is_named_at_the_unsolvable_stop(setup):
    """The learned Pick takes a cube touching nothing: a cube pushed against another on the
    table leaves no plan, and the stop says what the observed state showed."""
    scenario, schemas, planner, evaluator = setup

    def push_beside_yellow(worlds, w):
        worlds.pos[w, 1] = worlds.pos[w, 3] + [0.0505, 0.0, 0.0]  # green against yellow

    worlds = KinematicWorlds(scenario, 1, faults={(0, 1): push_beside_yellow})
    executor = BatchExecutor(worlds, planner, schemas, evaluator)
    logs = executor.run(scenario_goal(scenario, "goal3"))
    assert logs[0].outcome == "unsolvable"
    assert logs[0].events[-1]["seen"] == ["green touches yellow side by side"]
    assert executor.dead_ends == {"side by side": 1}


def test_nan_world_is_marked_physics_and_others_go_on(setup):
    scenario, schemas, planner, evaluator = setup

    def explode(worlds, w):
        worlds.pos[w, 0] = np.nan

    worlds = KinematicWorlds(scenario, 2, faults={(0, 1): explode})
    logs = BatchExecutor(worlds, planner, schemas, evaluator).run(scenario_goal(scenario, "goal3"))
    assert logs[0].outcome == "physics" and logs[1].outcome == "success"


def test_each_world_starts_its_next_action_when_its_last_one_ends(setup):
    scenario, schemas, planner, evaluator = setup
    worlds = TimedWorlds(scenario, [100, 300])
    logs = BatchExecutor(worlds, planner, schemas, evaluator).run(scenario_goal(scenario, "goal3"))
    assert [log.outcome for log in logs] == ["success", "success"]
    fast = [t for t, w in worlds.starts if w == 0]
    slow = [t for t, w in worlds.starts if w == 1]
    assert fast == [100 * k for k in range(6)]  # never waits for the slow world
    assert slow == [300 * k for k in range(6)]
    assert [e["steps"] for e in logs[0].events if e["kind"] == "action"] == [100] * 6


def test_an_action_past_its_step_budget_is_judged_and_replanned(setup):
    scenario, schemas, planner, evaluator = setup
    worlds = TimedWorlds(scenario, [None, 100])
    logs = BatchExecutor(worlds, planner, schemas, evaluator, steps_per_action=500, max_replans=1).run(
        scenario_goal(scenario, "goal3")
    )
    stuck, ok = logs
    assert ok.outcome == "success"
    actions = [e for e in stuck.events if e["kind"] == "action"]
    assert actions[0]["status"] == "running" and actions[0]["steps"] == 500
    assert stuck.outcome == "replan-budget"


class ShowsGoal:
    """A perturber whose noisy observation shows blue on the table (it rests on red)."""

    def before_action(self, kind):
        pass

    def between_actions(self, acted, held=None):
        n = len(acted)
        return np.full(n, -1), np.full(n, -1)

    def noisy(self, obs, which=None):
        pos = obs.cube_pos_m.copy()
        pos[:, 2] = [0.6, 0.3, 0.025]
        return replace(obs, cube_pos_m=pos)


def test_the_verdict_is_the_true_state_when_the_world_stops(setup):
    scenario, schemas, planner, evaluator = setup
    worlds = KinematicWorlds(scenario, 1)
    goal = frozenset({("is_on_table", ("blue", "table"))})
    logs = BatchExecutor(worlds, planner, schemas, evaluator, perturber=ShowsGoal()).run(goal)
    assert logs[0].outcome == "goal-not-reached"
    assert logs[0].events[-1]["reason"] == "observed goal, true state differs"


@pytest.mark.slow
def test_newton_world_reaches_goal2_in_both_modes():
    """One Newton world (MuJoCo C on CPU), no perturbations: the plan executes on the arm and
    both the open-loop and the error-handling run reach goal2."""
    from batchlfd.execute.sim.perturbations import PerturbationSpec
    from batchlfd.execute.stats import run_goal

    scenario = load_scenario("thesis")
    schemas = learn_from_files(DEMOS)[0].schemas
    planner = Planner(build_domain(schemas), scenario.cube_names, "pyperplan")
    res = run_goal(scenario, "goal2", schemas, 1, PerturbationSpec(), 0, "cpu", 5, planner)
    assert res["open-loop"].successes == 1 and res["error-handling"].successes == 1


@pytest.mark.slow
def test_a_newton_world_that_steps_while_the_host_decides_takes_the_same_actions():
    """`SimConfig.decide_while_stepping` (on CUDA by default), here on MuJoCo C: each
    command comes one status period after the look it was decided on, the world steps
    on meanwhile, and the rollout takes the same actions to goal2 as one that waits."""
    from batchlfd.execute.sim.perturbations import PerturbationSpec
    from batchlfd.execute.sim.worlds import ArmWorlds, SimConfig
    from batchlfd.execute.stats import run_goal

    scenario = load_scenario("thesis")
    schemas = learn_from_files(DEMOS)[0].schemas
    planner = Planner(build_domain(schemas), scenario.cube_names, "pyperplan")
    runs = {}
    for stepping in (False, True):
        sim = ArmWorlds(scenario.edges_m, 1, config=SimConfig(decide_while_stepping=int(stepping)))
        assert sim.decides_while_stepping is stepping
        res = run_goal(scenario, "goal2", schemas, 1, PerturbationSpec(), 0, "cpu", 5, planner,
                       sim_worlds=sim, modes=("error-handling",))["error-handling"]  # fmt: skip
        assert res.successes == 1
        runs[stepping] = res.logs[0]
    actions = {k: [e["action"] for e in log.events if e["kind"] == "action"] for k, log in runs.items()}
    assert actions[True] == actions[False] and actions[True]
    # One control frame (the status period on the CPU) later each command, and the stop.
    frame = SimConfig().substeps
    assert runs[True].steps - runs[False].steps == (len(actions[True]) + 1) * frame
    assert ArmWorlds(scenario.edges_m, 1).decides_while_stepping is False  # CPU default


@pytest.mark.slow
def test_a_newton_world_that_plans_while_stepping_reaches_the_goal_with_the_same_actions():
    """`SimConfig.plan_while_stepping` (on CUDA by default) with pyperplan in two worker
    processes, here on MuJoCo C: the world holds still while its calls run and reaches goal2
    with the actions of a world whose rounds wait for them, each call counted once."""
    from batchlfd.execute.sim.perturbations import PerturbationSpec
    from batchlfd.execute.sim.worlds import ArmWorlds, SimConfig
    from batchlfd.execute.stats import run_goal

    scenario = load_scenario("thesis")
    schemas = learn_from_files(DEMOS)[0].schemas
    runs = {}
    for plans in (False, True):
        planner = Planner(build_domain(schemas), scenario.cube_names, "pyperplan", workers=2)
        config = SimConfig(decide_while_stepping=1, plan_while_stepping=int(plans))
        sim = ArmWorlds(scenario.edges_m, 1, config=config)
        assert sim.plans_while_stepping is plans
        res = run_goal(scenario, "goal2", schemas, 1, PerturbationSpec(), 0, "cpu", 5, planner,
                       sim_worlds=sim, modes=("error-handling",))["error-handling"]  # fmt: skip
        assert res.successes == 1
        runs[plans] = (res.logs[0], planner.calls)
        planner.close()
    actions = {k: [e["action"] for e in log.events if e["kind"] == "action"] for k, (log, _) in runs.items()}
    assert actions[True] == actions[False] and actions[True]
    assert runs[True][1] == runs[False][1] == 1  # goal2 from the start: one call
    # The call outlasts a control frame here: the world waits whole frames for it.
    waited = runs[True][0].steps - runs[False][0].steps
    assert waited >= 0 and waited % SimConfig().substeps == 0


def test_events_are_reported_as_they_happen(setup):
    scenario, schemas, planner, evaluator = setup
    seen = []
    worlds = KinematicWorlds(scenario, 2)
    logs = BatchExecutor(
        worlds, planner, schemas, evaluator, on_event=lambda w, ev: seen.append((w, ev))
    ).run(scenario_goal(scenario, "goal3"))
    for w in range(2):
        assert [ev for v, ev in seen if v == w] == logs[w].events
    assert seen[-1][1]["kind"] == "stop"


def robot_starts(scenario, count):
    pos = np.repeat(scenario.robot_start.positions(scenario.cube_names)[None], count, 0)
    return pos, np.tile([0, 0, 0, 1.0], (count, len(scenario.cube_names), 1))


def test_a_world_that_stops_takes_the_next_rollout_at_once(setup):
    scenario, schemas, planner, evaluator = setup
    worlds = TimedWorlds(scenario, [100, 300])
    ex = BatchExecutor(worlds, planner, schemas, evaluator)
    logs = ex.run(scenario_goal(scenario, "goal3"), starts=robot_starts(scenario, 5))
    assert [log.world for log in logs] == [0, 1, 2, 3, 4]
    assert all(log.outcome == "success" and log.actions == 6 for log in logs)
    # The fast world never idles: rollouts 0, 2, 3 back to back, then 4 (it is the first
    # free world when both stop at step 1800); the slow one runs rollout 1 only.
    assert [t for t, w in worlds.starts if w == 0] == [100 * k for k in range(24)]
    assert [t for t, w in worlds.starts if w == 1] == [300 * k for k in range(6)]
    assert worlds.resets == [[0], [0], [0]]
    assert ex.slot_rollout.tolist() == [4, 1]


def test_the_last_busy_rollouts_are_left_for_a_batch_of_their_own(setup):
    scenario, schemas, planner, evaluator = setup
    worlds = TimedWorlds(scenario, [100, 300])
    ex = BatchExecutor(worlds, planner, schemas, evaluator)
    logs = ex.run(scenario_goal(scenario, "goal3"), starts=robot_starts(scenario, 5),
                  rollout_ids=np.arange(10, 15), tail_worlds=1)  # fmt: skip
    assert [log.world for log in logs] == [10, 11, 12, 13, 14]  # numbered by their ids
    # Once all five have begun and one world is busy, the run stops: rollout 1 (on the slow
    # world) finished, and the fast world's last one is left unfinished for another batch.
    assert ex.unfinished == [4] and logs[4].outcome == ""
    assert all(log.outcome == "success" for k, log in enumerate(logs) if k != 4)


@pytest.mark.slow
def test_the_tail_run_again_in_its_own_batch_gives_the_same_rollouts():
    """MuJoCo C, the default perturbations: six goal1 rollouts on four worlds, the last ones
    busy at two busy worlds run again in a batch of their own, are the rollouts of the run
    without that, event for event."""
    from batchlfd.bench.rollout_setup import _learned, preset_spec
    from batchlfd.execute.stats import run_goal

    scenario, schemas, planner = _learned("pyperplan")
    spec = preset_spec(scenario, "default")
    runs = [run_goal(scenario, "goal1", schemas, 6, spec, 3, "cpu", 5, planner, batch=4,
                     modes=("error-handling",), tail_worlds=t)["error-handling"] for t in (0, 2)]  # fmt: skip
    whole, tailed = runs
    assert whole.tail_batches == [] and tailed.tail_batches and tailed.tail_batches[0]["worlds"] <= 2
    def seen(log):  # the second run finds its plans in the planner's cache
        return {**log.to_json(), "events": [{k: v for k, v in e.items() if k != "cached"} for e in log.events]}

    assert [seen(log) for log in tailed.logs] == [seen(log) for log in whole.logs]
    assert tailed.slot_steps > tailed.world_steps and tailed.busy_fraction < 1


def test_a_refilled_world_starts_from_its_rollouts_start_pose(setup):
    scenario, schemas, planner, evaluator = setup
    goal = scenario_goal(scenario, "goal3")
    done = KinematicWorlds(scenario, 1)
    BatchExecutor(done, planner, schemas, evaluator).run(goal)
    pos, quat = robot_starts(scenario, 3)
    pos[1] = done.pos[0]  # rollout 1 starts with goal3 already built
    logs = BatchExecutor(KinematicWorlds(scenario, 1), planner, schemas, evaluator).run(
        goal, starts=(pos, quat)
    )
    assert [log.outcome for log in logs] == ["success"] * 3
    assert [log.actions for log in logs] == [6, 0, 6]


def test_fewer_rollouts_than_worlds_is_an_error(setup):
    scenario, schemas, planner, evaluator = setup
    with pytest.raises(ValueError, match="1 rollouts for 2 worlds"):
        BatchExecutor(KinematicWorlds(scenario, 2), planner, schemas, evaluator).run(
            scenario_goal(scenario, "goal3"), starts=robot_starts(scenario, 1)
        )


class FaultArrays:
    """The part of ArmWorlds a Perturber's `before_action` writes to."""

    def __init__(self, world_count):
        import warp as wp

        self.world_count, self.cube_count, self.device = world_count, 4, "cpu"
        self.fault = wp.zeros(world_count, dtype=wp.int32, device="cpu")
        self.place_offset_m = wp.zeros(world_count, dtype=wp.vec2, device="cpu")


def test_a_rollouts_perturbations_do_not_depend_on_the_world_running_it():
    from batchlfd.execute.sim.perturbations import PerturbationSpec, Perturber

    spec = PerturbationSpec(placement_error=(0.5, 0.02), grasp_failure=(0.5, 0.0))
    kinds = np.array([SkillKind.STACK, SkillKind.PICK] * 16, np.int32)
    by_world = Perturber(FaultArrays(32), spec, seed=3)
    by_world.before_action(kinds)
    swapped = FaultArrays(32)
    p = Perturber(swapped, spec, seed=3)
    order = (np.arange(32) + 2) % 32  # each world runs the rollout of a world with its kind
    p.restart(np.arange(32), order)
    p.before_action(kinds)
    ref_fault, ref_off = by_world.worlds.fault.numpy(), by_world.worlds.place_offset_m.numpy()
    assert np.array_equal(swapped.fault.numpy(), ref_fault[order])
    assert np.array_equal(swapped.place_offset_m.numpy(), ref_off[order])
    assert (ref_fault != 0).any() and (np.abs(ref_off) > 0).any()  # something was drawn


def test_only_the_worlds_whose_observation_is_used_draw_new_noise():
    from batchlfd.execute.sim.perturbations import PerturbationSpec, Perturber

    p = Perturber(FaultArrays(2), PerturbationSpec(observation_noise=(1.0, 0.01)), seed=1)
    obs = Observation(np.zeros((2, 4, 3)), np.tile([0, 0, 0, 1.0], (2, 4, 1)), np.zeros((2, 3)),
                      np.zeros(2, bool), np.full(2, -1), np.ones(2, bool))  # fmt: skip
    first = p.noisy(obs, which=[1]).cube_pos_m
    second = p.noisy(obs).cube_pos_m
    assert np.abs(first).max() > 0
    assert np.array_equal(first[0], second[0])  # world 0's counter did not advance
    assert not np.array_equal(first[1], second[1])


def test_progress_rows_carry_the_time_split_and_outcomes_so_far(setup, capsys):
    """A bench run cut short keeps where the time went and how the stopped rollouts ended."""
    import json

    from batchlfd.bench.rollouts import _progress_reporter

    scenario, schemas, planner, evaluator = setup
    worlds = TimedWorlds(scenario, [100, 300])
    ex = BatchExecutor(worlds, planner, schemas, evaluator)
    report = _progress_reporter({"part": "rollouts"}, "error-handling", worlds, 0.0)
    logs = ex.run(
        scenario_goal(scenario, "goal3"), starts=robot_starts(scenario, 5),
        progress=lambda done, total: report("goal3", "error-handling", done, total, ex),
    )  # fmt: skip
    rows = [json.loads(line) for line in capsys.readouterr().err.splitlines()]
    assert all(row["part"] == "progress" for row in rows)
    assert [row["outcomes"].get("success", 0) for row in rows] == [row["done"] for row in rows]
    assert any(0 < row["done"] < 5 for row in rows)
    assert rows[-1]["done"] == 5 and rows[-1]["outcomes"] == {"success": 5}
    assert rows[-1]["timing_s"] == {k: round(v, 3) for k, v in ex.timing.items()}
    assert dict(ex.outcomes) == {"success": len(logs)}


def test_dead_end_situations_names_each_kind_once_per_cube_or_pair():
    """A cube in the air (resting on nothing and out of reach) and two cubes side by side:
    each kind once, the cubes' kinds before the pairs'; a cube on another cube is none of them."""
    cubes = ["red", "green", "blue", "pink"]
    state = frozenset({
        ("is_on_table", ("red", "table")), ("is_reachable", ("red",)),
        ("is_on_table", ("green", "table")), ("is_reachable", ("green",)),
        ("is_in_touch", ("red", "green")), ("is_in_touch", ("green", "red")),
        ("is_above", ("pink", "red")), ("is_in_touch", ("pink", "red")),
        ("is_reachable", ("pink",)),
    })  # fmt: skip
    assert dead_end_situations(state, cubes) == [
        ("resting on nothing", "blue is seen resting on nothing"),
        ("out of reach", "blue is out of reach"),
        ("side by side", "red touches green side by side"),
    ]


def test_dead_end_situations_names_a_cube_held_above_another():
    """A Stack that stopped short: blue in the gripper, above red but not touching it. The
    held cube rests on nothing only when not held; a held cube clear of the others is none."""
    cubes = ["red", "blue", "green"]
    state = frozenset({
        ("is_on_table", ("red", "table")), ("is_reachable", ("red",)),
        ("is_on_table", ("green", "table")), ("is_reachable", ("green",)),
        ("is_grasped", ("blue",)), ("is_reachable", ("blue",)),
        ("is_above", ("blue", "red")),
    })  # fmt: skip
    assert dead_end_situations(state, cubes) == [("held above a cube", "blue is held above red")]
    clear = state - {("is_above", ("blue", "red"))}
    assert dead_end_situations(clear, cubes) == []
