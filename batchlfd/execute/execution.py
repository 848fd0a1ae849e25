"""Did it work? Executing plans in many simulated worlds with the Fig. 3 error handling.

Per world, with error handling: goal already achieved? -> plan (through the cached
:class:`~batchlfd.plan.planner.Planner`) -> before each action check its preconditions on the
observed state -> execute -> check its postconditions -> on a failed check re-observe, rebuild
the problem from the observed state and replan; stop when the goal holds, when no plan
exists, or when the replan budget is spent. Without error handling the first plan runs
open-loop and success is judged at its end.

All worlds' predicates are evaluated in one kernel launch per check, and planning groups
worlds by observed symbolic state: one planner call per distinct state (and the cache
remembers states across rounds and runs).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields, replace

import numpy as np

from batchlfd.learn.learning import ActionSchema
from batchlfd.learn.symbolic import GroundLiteral, effects, failed, preconditions
from batchlfd.plan.planner import Planner
from batchlfd.plan.solve import PlanStep
from batchlfd.symbols import Atom, State, dead_end_situations, state_of

OUTCOMES = (
    "success",
    "unsolvable",
    "replan-budget",
    "physics",
    "planner",
    "goal-not-reached",
    "action-limit",
)


@dataclass
class WorldLog:
    """What happened in one world: events (dicts, JSON-ready) and the outcome."""

    world: int
    events: list[dict] = field(default_factory=list)
    outcome: str = ""
    replans: int = 0
    actions: int = 0
    steps: int = 0  # physics steps from the rollout's start to its stop (its world-steps)
    listener: Callable[[int, dict], None] | None = field(default=None, repr=False, compare=False)

    @property
    def success(self) -> bool:
        return self.outcome == "success"

    def add(self, kind: str, **data) -> None:
        self.events.append({"kind": kind, **data})
        if self.listener is not None:
            self.listener(self.world, self.events[-1])

    def to_json(self) -> dict:
        return {
            "world": self.world,
            "outcome": self.outcome,
            "replans": self.replans,
            "actions": self.actions,
            "events": self.events,
        }


def literal_failure(lit: GroundLiteral) -> str:
    pred, args = lit.atom
    return f"{pred}({', '.join(args)}) expected {'true' if lit.value else 'false'}"


def check_result(lits: list[GroundLiteral], state: State) -> tuple[bool, list[str]]:
    """(every literal holds, the texts of those that do not) on an observed state."""
    bad = failed(lits, state)
    return not bad, [literal_failure(b) for b in bad]


class Observer:
    """Observed symbolic states of every world, from one predicate launch; identical
    predicate rows share one State object (so grouping by state is cheap)."""

    def __init__(self, evaluator, cube_names: Sequence[str]) -> None:
        self.evaluator = evaluator
        self.cube_names = tuple(cube_names)
        self._memo: dict[bytes, State] = {}

    def states(self, obs, which: Sequence[int] | None = None) -> list[State | None]:
        """One State per world (all worlds are evaluated in one launch); with `which`, only
        those worlds' States are built and the others are None."""
        held = np.where(np.asarray(obs.held) >= 0, obs.held, -1).astype(np.int32)
        t = self.evaluator.evaluate(
            obs.cube_pos_m,
            obs.cube_quat_xyzw,
            obs.hand_pos_m,
            np.asarray(obs.hand_closed, np.int32),
            held,
        )
        w = t.batch
        rows = np.concatenate(
            [
                t.interactable,
                t.grasped,
                t.reachable,
                t.on_table,
                t.above.reshape(w, -1),
                t.in_touch.reshape(w, -1),
                t.gripper_empty[:, None],
            ],
            axis=1,
        )
        packed = np.packbits(rows, axis=1)
        out: list[State | None] = [None] * w
        for b in range(w) if which is None else which:
            key = packed[b].tobytes()
            st = self._memo.get(key)
            if st is None:
                st = state_of(t, b, self.cube_names)
                self._memo[key] = st
            out[b] = st
        return out


@dataclass
class View:
    """One observation of every world: the true one, what the monitor sees (noisy), and
    the monitor's symbolic states (built only for the worlds that need one)."""

    true: object
    seen: object
    states: list


def release_spots(
    cube_count: int, area_m=(0.3, 0.65, -0.35, 0.35), spacing_m: float = 0.1
) -> np.ndarray:
    xs = np.arange(area_m[0], area_m[1] + 1e-9, spacing_m)
    ys = np.arange(area_m[2], area_m[3] + 1e-9, spacing_m)
    return np.array([(x, y) for x in xs for y in ys])


def free_spot(spots: np.ndarray, cube_xy: np.ndarray, clearance_m: float) -> np.ndarray:
    """The first spot at least ``clearance_m`` from every cube's xy (a clean table place)."""
    d = np.linalg.norm(spots[:, None, :] - cube_xy[None, :, :], axis=2).min(axis=1)
    ok = np.flatnonzero(d >= clearance_m)
    return spots[ok[0]] if len(ok) else spots[int(np.argmax(d))]


class BatchExecutor:
    """Runs one goal in every world of an :class:`batchlfd.execute.sim.worlds.ArmWorlds`."""

    def __init__(
        self,
        worlds,
        planner: Planner,
        schemas: Sequence[ActionSchema],
        evaluator,
        perturber=None,
        error_handling: bool = True,
        max_replans: int = 5,
        max_actions: int = 30,
        steps_per_action: int = 4000,
        unsolvable_confirmations: int = 2,
        settle_steps: int = 0,
        on_event: Callable[[int, dict], None] | None = None,
    ) -> None:
        from batchlfd.kernels.skills import SkillKind, SkillStatus

        self.worlds = worlds
        self.planner = planner
        self.schemas = {s.name: s for s in schemas}
        self.kind_of = {s.name: int(SkillKind[s.skill.upper()]) for s in schemas}
        self.status_name = {int(v): v.name.lower() for v in SkillStatus}
        self.observer = Observer(evaluator, planner.cube_names)
        self.perturber = perturber
        self.error_handling = error_handling
        self.max_replans = max_replans
        self.max_actions = max_actions
        self.steps_per_action = steps_per_action
        # Consecutive observations with no plan before a world is declared unsolvable.
        self.unsolvable_confirmations = unsolvable_confirmations
        # ... and the dead end must still be seen this many physics steps after it was first
        # seen: a cube slid off a tower is in the air for a moment, a knocked tower settles.
        self.settle_steps = settle_steps
        self.look_steps = max(1, settle_steps // 10)  # a waiting world looks again this often
        self.on_event = on_event  # called with (world, event) as each event happens
        self.index = {c: i for i, c in enumerate(planner.cube_names)}
        self.spots = release_spots(len(planner.cube_names))
        self.planner_calls = 0
        # Wall seconds by part: simulate (skills, IK, physics), observe (observation,
        # noise, predicate launch, symbolic states), plan (planner calls, cache included),
        # decide (goal, pre- and postcondition checks, commands), reset (refilling stopped
        # worlds with new rollouts).
        self.timing = {"simulate": 0.0, "observe": 0.0, "plan": 0.0, "decide": 0.0, "reset": 0.0}
        # (pre|post, plan step, observed state) -> check result: thousands of worlds check the
        # same step on the same few states (Observer shares one State per predicate row).
        self._checks: dict[tuple[str, PlanStep, State], tuple[bool, list[str]]] = {}
        self.slot_rollout = np.arange(worlds.world_count)
        self.outcomes: Counter = Counter()  # the last run's stopped rollouts by outcome
        # The last run's unsolvable stops by what their observed state showed
        # (`dead_end_situations` kinds; "none of these" when it showed none).
        self.dead_ends: Counter = Counter()

    def _observe(self, which) -> View:
        t0 = time.perf_counter()
        obs_true = self.worlds.observe()
        obs = self.perturber.noisy(obs_true, which) if self.perturber is not None else obs_true
        view = View(obs_true, obs, self.observer.states(obs, which))
        self.timing["observe"] += time.perf_counter() - t0
        return view

    def _restart(self, worlds: np.ndarray, rollouts: np.ndarray, starts, first: int = 0) -> None:
        """Reset `worlds` to the start poses of `rollouts` (indices into `starts`), with the
        streams of rollouts `first + rollouts`."""
        self.worlds.reset_worlds(worlds, starts[0][rollouts], starts[1][rollouts])
        if self.perturber is not None:
            self.perturber.restart(worlds, first + rollouts)

    def _check(self, log: WorldLog, which: str, step: PlanStep, state: State) -> bool:
        """Check a step's pre- or postconditions on an observed state; log the result."""
        key = (which, step, state)
        result = self._checks.get(key)
        if result is None:
            schema = self.schemas[step.action]
            lits = (preconditions if which == "pre" else effects)(schema, step.args)
            result = self._checks[key] = check_result(lits, state)
        ok, failures = result
        if ok:
            log.add("check", check=which, action=step.text(), ok=True)
        else:
            log.add("check", check=which, action=step.text(), ok=False, failed=list(failures))
        return ok

    def _true_states(self, view: View, which: list[int]) -> list[State | None]:
        """The true (noise-free) states of the worlds in `which`, from the same observation."""
        if view.seen is view.true:
            return view.states
        return self.observer.states(view.true, which)

    def run(
        self,
        goal: frozenset[Atom],
        progress: Callable[[int, int], None] | None = None,
        starts: tuple[np.ndarray, np.ndarray] | None = None,
        first_rollout: int = 0,
    ) -> list[WorldLog]:
        """Run every world until it stops; each world's next action starts as soon as its
        last one ends (worlds at different actions of different plans share each step).

        With `starts` (cube positions (R, n, 3) and quaternions (R, n, 4) of R rollouts, R >=
        world count), the worlds are slots for R rollouts: world w starts with rollout w (the
        caller has reset it to starts[w]), and when a world stops it is reset to the next
        rollout not yet begun, so no world idles while rollouts remain. Returns one log per
        rollout, numbered from `first_rollout` (a shard of a larger run: the perturbations
        are those rollouts'); `slot_rollout` then says which log each world ran last.

        Every world keeps its own time: it is observed and decided for only when its action
        ends, its action's step budget is spent, its wait on a dead end is due for another
        look (every `look_steps`), or at once when a failed precondition check or a new
        rollout needs a decision. Nothing a world sees or does depends on the other worlds,
        so a rollout's events are the same whichever world runs it and whoever runs beside
        it (with physics that keeps the worlds apart, as MuJoCo C's one solver per world)."""
        from batchlfd.kernels.skills import SkillStatus

        w_count = self.worlds.world_count
        r_count = w_count if starts is None else len(starts[0])
        if r_count < w_count:
            raise ValueError(f"{r_count} rollouts for {w_count} worlds: need at least one per world")
        first = int(first_rollout)
        logs = [WorldLog(first + r, listener=self.on_event) for r in range(r_count)]
        slot = np.arange(w_count)  # the log (rollout - first_rollout) each world runs
        self.slot_rollout = slot
        if first and self.perturber is not None:
            self.perturber.restart(np.arange(w_count), first + np.arange(w_count))
        begun = w_count  # rollouts started so far
        active = np.ones(w_count, bool)
        busy = np.zeros(w_count, bool)  # a skill is commanded and not yet judged
        started = np.zeros(w_count, np.int64)  # step count at its command
        born = np.full(w_count, self.worlds.step_count, np.int64)  # step count at its rollout's start
        plans: list[tuple[PlanStep, ...] | None] = [None] * w_count
        step = np.zeros(w_count, int)
        need_plan = np.ones(w_count, bool)
        unsolvable_seen = np.zeros(w_count, int)
        unsolvable_since = np.full(w_count, -1)  # step count when the dead end was first seen
        look_at = np.full(w_count, -1, np.int64)  # a waiting world's next look (step count)
        # The commands decided at this step, sent together before the next physics step.
        kind = np.zeros(w_count, np.int32)
        cube_a = np.zeros(w_count, np.int32)
        cube_b = np.zeros(w_count, np.int32)
        place = np.zeros((w_count, 2), np.float32)
        calls_before = self.planner.calls
        self.outcomes = Counter()  # rollouts stopped so far, by outcome
        self.dead_ends = Counter()
        self._checks.clear()  # one run's observed states

        def log(w) -> WorldLog:
            return logs[slot[w]]

        def finish(w: int, outcome: str, **data) -> None:
            self.outcomes[outcome] += 1
            active[w] = False
            busy[w] = False
            look_at[w] = -1
            log(w).outcome = outcome
            log(w).steps = int(self.worlds.step_count - born[w])
            log(w).add("stop", outcome=outcome, **data)

        due = np.ones(w_count, bool)  # worlds to observe and decide for at this step
        ended = np.zeros(w_count, bool)  # among them, those whose action has just ended
        status = None
        stepped = False
        while True:
            if begun < r_count and not active.all():
                # Refill: each stopped world starts the next rollout from its start pose.
                t0 = time.perf_counter()
                free = np.flatnonzero(~active)[: r_count - begun]
                ids = np.arange(begun, begun + len(free))
                begun += len(free)
                self._restart(free, ids, starts, first)
                slot[free] = ids
                active[free], busy[free], need_plan[free], due[free] = True, False, True, True
                step[free], unsolvable_seen[free], unsolvable_since[free] = 0, 0, -1
                look_at[free], born[free] = -1, self.worlds.step_count
                for w in free:
                    plans[w] = None
                self.timing["reset"] += time.perf_counter() - t0
            if due.any():
                which = np.flatnonzero(due)
                view = self._observe(which)
                if ended.any():
                    view = self._judge(np.flatnonzero(ended), view, status, busy, started, plans,
                                       step, need_plan, log)  # fmt: skip
                self._decide(which, view, goal, active, busy, started, plans, step, need_plan,
                             unsolvable_seen, unsolvable_since, (kind, cube_a, cube_b, place),
                             log, finish)  # fmt: skip
                ended[:] = False
                # A world that is neither acting nor stopped nor waiting on a dead end (its
                # precondition check failed) is decided for again now, from a new look.
                idle = np.flatnonzero(active & ~busy & due)
                waiting = idle[unsolvable_since[idle] >= 0]
                look_at[waiting] = self.worlds.step_count + self.look_steps
                due[:] = False
                due[idle[unsolvable_since[idle] < 0]] = True
                if stepped and progress is not None:
                    progress(begun - int(active.sum()), r_count)
                stepped = False
            if due.any() or (begun < r_count and not active.all()):
                continue
            if not active.any():
                break
            new = kind != 0
            if new.any():
                if self.perturber is not None:
                    self.perturber.before_action(kind)
                self.worlds.command(kind, cube_a, cube_b, place)
                kind[:], cube_a[:], cube_b[:], place[:] = 0, 0, 0, 0
            # Simulate until some world's action ends, the oldest action's budget is spent, or
            # a waiting world's next look is due.
            waiting = active & ~busy & (look_at >= 0)
            steps = None
            if busy.any():
                steps = max(1, self.steps_per_action - int((self.worlds.step_count - started[busy]).max()))
            if waiting.any():
                to_look = max(1, int((look_at[waiting] - self.worlds.step_count).min()))
                steps = to_look if steps is None else min(steps, to_look)
            t0 = time.perf_counter()
            status = self.worlds.run(steps, until="any" if busy.any() else "steps")
            self.timing["simulate"] += time.perf_counter() - t0
            stepped = True
            elapsed = self.worlds.step_count - started
            ended = busy & ((status != SkillStatus.RUNNING) | (elapsed >= self.steps_per_action))
            due = ended | (waiting & (self.worlds.step_count >= look_at))
            look_at[due] = -1
        if progress is not None:
            progress(r_count, r_count)
        self.planner_calls += self.planner.calls - calls_before
        return logs

    def _judge(self, ended, view: View, status, busy, started, plans, step, need_plan, log) -> View:
        """The worlds in `ended` (indices) have just ended an action: log it, check its
        postconditions (with error handling), and let the perturbations move cubes between
        actions; a world whose cube was moved is observed again. Returns the view to decide on."""
        t0 = time.perf_counter()
        now = self.worlds.step_count
        for w in ended:
            s = plans[w][step[w]]
            log(w).actions += 1
            log(w).add("action", action=s.text(), status=self.status_name[int(status[w])],
                       steps=int(now - started[w]))  # fmt: skip
            if self.error_handling and not self._check(log(w), "post", s, view.states[w]):
                need_plan[w] = True
                continue
            step[w] += 1
        busy[ended] = False
        self.timing["decide"] += time.perf_counter() - t0
        if self.perturber is None:
            return view
        acted = np.zeros(self.worlds.world_count, bool)
        acted[ended] = True
        displaced, pushed = self.perturber.between_actions(acted, view.true.held)
        moved = np.flatnonzero(acted & ((displaced >= 0) | (pushed >= 0)))
        for w in moved:
            cube = displaced[w] if displaced[w] >= 0 else pushed[w]
            log(w).add("perturbation", cube=self.planner.cube_names[cube],
                       what="displaced" if displaced[w] >= 0 else "pushed out of reach")  # fmt: skip
        return merge_views(view, self._observe(moved), moved) if len(moved) else view

    def _decide(self, which, view: View, goal, active, busy, started, plans, step, need_plan,
                unsolvable_seen, unsolvable_since, commands, log, finish) -> None:  # fmt: skip
        """One decision for each world in `which` (indices) on `view`: a world whose state is
        not finite stops; the goal check; planning (one planner call per distinct observed
        state); the precondition check and the next action's command (into `commands`)."""
        t0 = time.perf_counter()
        planned_s = self.timing["plan"]
        kind, cube_a, cube_b, place = commands
        which = np.asarray(which)
        was_active = active[which].copy()
        for w in which[active[which] & ~view.true.finite[which]]:
            finish(int(w), "physics", reason="simulation state is not finite")
        idle = which[active[which] & ~busy[which]]
        # Goal check: every time with error handling; open-loop only before the first plan
        # and once the plan is used up.
        seen_goal = []
        for w in idle:
            plan_done = plans[w] is not None and step[w] >= len(plans[w])
            if self.error_handling or plans[w] is None or plan_done:
                if goal <= view.states[w]:
                    seen_goal.append(int(w))
                elif plan_done and not self.error_handling:
                    finish(int(w), "goal-not-reached")
                elif plan_done:
                    need_plan[w] = True
        # The verdict is the true state at the moment the world stops.
        true_states = self._true_states(view, seen_goal) if seen_goal else []
        for w in seen_goal:
            if goal <= true_states[w]:
                finish(w, "success")
            else:
                finish(w, "goal-not-reached", reason="observed goal, true state differs")
        # Plan, one planner call per distinct observed state (the calls run in parallel).
        to_plan = []
        for w in idle[active[idle] & need_plan[idle]]:
            # The looks of a world waiting on a dead end are one replan, logged once.
            if plans[w] is not None and unsolvable_since[w] < 0:
                log(w).replans += 1
                if log(w).replans > self.max_replans:
                    finish(int(w), "replan-budget", replans=log(w).replans - 1)
                    continue
            to_plan.append(int(w))
        t_plan = time.perf_counter()
        outs = self.planner.plan_many([view.states[w] for w in to_plan], goal)
        self.timing["plan"] += time.perf_counter() - t_plan
        for w, out in zip(to_plan, outs, strict=True):
            waiting = unsolvable_since[w] >= 0
            if not (waiting and out.status == "unsolvable"):
                log(w).add(
                    "plan",
                    status=out.status,
                    plan=[s.text() for s in out.plan],
                    cached=out.cached,
                    reason=out.reason,
                )
            if out.status == "solved":
                plans[w], step[w], need_plan[w] = out.plan, 0, False
                unsolvable_seen[w], unsolvable_since[w] = 0, -1
            elif out.status == "unsolvable":
                # A single noisy observation can show a state no action leads out of (a
                # cube seen hovering over the one it rests on), and so can a moment of
                # motion (a cube slid off a tower, still falling): look again, after the
                # world has had time to settle, before giving up.
                unsolvable_seen[w] += 1
                if unsolvable_since[w] < 0:
                    unsolvable_since[w] = self.worlds.step_count
                settled = self.worlds.step_count - unsolvable_since[w] >= self.settle_steps
                if unsolvable_seen[w] >= self.unsolvable_confirmations and settled:
                    seen = dead_end_situations(view.states[w], self.planner.cube_names)
                    kinds = sorted({kind for kind, _ in seen}) or ["none of these"]
                    self.dead_ends.update(kinds)
                    finish(int(w), "unsolvable", reason=out.reason,
                           seen=[t for _, t in seen], seen_kinds=kinds)  # fmt: skip
            elif out.status != "already-satisfied":
                finish(int(w), "planner", reason=out.reason)
        # Precondition checks, then the next action of every idle world that is ready.
        for w in idle[active[idle] & ~busy[idle] & ~need_plan[idle]]:
            if log(w).actions >= self.max_actions:
                finish(int(w), "action-limit")
                continue
            s = plans[w][step[w]]
            schema = self.schemas[s.action]
            if self.error_handling and not self._check(log(w), "pre", s, view.states[w]):
                need_plan[w] = True
                continue
            kind[w] = self.kind_of[s.action]
            cube_a[w] = self.index[s.args[0]]
            cube_b[w] = self.index[s.args[1]] if len(s.args) > 1 else -1
            if schema.skill == "release":
                place[w] = free_spot(self.spots, view.seen.cube_pos_m[w, :, :2], 0.1)
            busy[w] = True
            started[w] = self.worlds.step_count
        self._explain_stops(which[was_active & ~active[which]], view, goal, log)
        # (planning time has its own entry)
        self.timing["decide"] += time.perf_counter() - t0 - (self.timing["plan"] - planned_s)

    def _explain_stops(self, stopped, view: View, goal, log) -> None:
        """The stop event of each world that stopped here gets the true final state against
        the goal: ``goal_met`` (how many goal atoms hold) and ``goal_unmet`` (those that do
        not, as text), so a failed world's log says what was left undone."""
        stopped = [int(w) for w in stopped if view.true.finite[w]]
        if not stopped:
            return
        true = self._true_states(view, stopped)
        for w in stopped:
            event = log(w).events[-1]
            if event.get("kind") != "stop":
                continue
            unmet = sorted(goal - true[w])
            event["goal_met"] = len(goal) - len(unmet)
            event["goal_unmet"] = [f"{p}({', '.join(a)})" for p, a in unmet]


def merge_views(view: View, new: View, rows: np.ndarray) -> View:
    """`view` with the worlds `rows` (indices) taken from `new`, a later observation."""

    def merged(old, fresh):
        if old is fresh:
            return old
        out = {}
        for f in fields(old):
            a, b = getattr(old, f.name), getattr(fresh, f.name)
            if isinstance(a, np.ndarray) and a.ndim and len(a) == len(view.states):
                a = a.copy()
                a[rows] = b[rows]
            out[f.name] = a
        return replace(old, **out)

    true = merged(view.true, new.true)
    seen = true if new.seen is new.true else merged(view.seen, new.seen)
    states = list(view.states)
    for w in rows:
        states[w] = new.states[w]
    return View(true, seen, states)
