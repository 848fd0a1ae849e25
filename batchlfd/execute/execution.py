"""Did it work? Executing plans in many simulated worlds with the Fig. 3 error handling.

Per world, with error handling: goal already achieved? -> plan (through the cached
:class:`~batchlfd.plan.planner.Planner`) -> before each action check its preconditions on the
observed state -> execute -> check its postconditions -> on a failed check re-observe, rebuild
the problem from the observed state and replan; stop when the goal holds, when no plan
exists, or when the replan budget is spent. A check that fails is believed only when a second
look, a few frames later, fails too: one noisy observation or a cube still settling costs no
replan. Without error handling the first plan runs open-loop and success is judged at its
end.

The loop of :meth:`BatchExecutor.run` reads like the figure: `_refill` (new rollouts into
stopped worlds), `_observe`, `_check_effects` (the actions that just ended), `_decide`
(`_check_goal`, `_replan`, `_check_preconditions_and_command`), `_execute` (simulate until
some world's action ends).

All worlds' predicates are evaluated in one kernel launch per check, and planning groups
worlds by observed symbolic state: one planner call per distinct state (and the cache
remembers states across rounds and runs).

Every event a world's log gets is JSON-ready and carries ``t_s``, the rollout's simulated
time; perturbations are logged when they fire (kind, action, cube, magnitude, where the cube
went), replans with the observed state that caused them, and the stop with the true final
state against the goal (README, "Statistics results").
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from batchlfd.execute.monitor import Observer, View, check_result, merge_views
from batchlfd.execute.perturbation_log import PerturbationLog, xyz
from batchlfd.execute.slots import (
    DOUBT_POST,
    DOUBT_PRE,
    Slots,
    against_spot,
    free_spot,
    release_against,
    release_spots,
)
from batchlfd.execute.worldlog import OUTCOMES, WorldLog
from batchlfd.learn.learning import ActionSchema
from batchlfd.learn.symbolic import effects, preconditions
from batchlfd.plan.planner import Planner
from batchlfd.plan.solve import PlanStep
from batchlfd.symbols import Atom, State, atom_text, dead_end_situations

__all__ = ["OUTCOMES", "BatchExecutor", "Observer", "Transition", "View", "WorldLog",
           "merge_views"]  # fmt: skip


# What the replan budget counts, as results files name it: the replans since an action's
# checked effects left more goal atoms holding than the rollout had seen since its last
# setback (a replan from fewer goal atoms than that). "since-goal-progress" measured from the
# most the rollout had ever seen; files without the name counted every replan.
REPLAN_BUDGET = "since-goal-progress-from-setbacks"


@dataclass(frozen=True)
class Poses:
    """One world's true poses: cube_pos_m (n, 3), cube_quat_xyzw (n, 4), held (cube index or
    -1), hand_pos_m (3,)."""

    cube_pos_m: np.ndarray
    cube_quat_xyzw: np.ndarray
    held: int
    hand_pos_m: np.ndarray


def _poses(obs, w: int) -> Poses:
    return Poses(obs.cube_pos_m[w].copy(), obs.cube_quat_xyzw[w].copy(), int(obs.held[w]),
                 obs.hand_pos_m[w].copy())  # fmt: skip


@dataclass(frozen=True)
class Transition:
    """One executed action of one rollout: the observed states before (at its command) and
    after (when it ended), the true poses then, and how the skill ended (``done``,
    ``failed``, ``running`` when its budget ran out)."""

    rollout: int
    step: PlanStep
    before: State
    after: State
    poses_before: Poses
    poses_after: Poses
    status: str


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
        max_actions: int | None = None,
        steps_per_action: int = 4000,
        unsolvable_confirmations: int = 2,
        settle_steps: int = 0,
        on_event: Callable[[int, dict], None] | None = None,
        recorder=None,
        on_transition: Callable[[Transition], None] | None = None,
        confirm_checks: bool = True,
        openings: Callable[[int], PlanStep | None] | None = None,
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
        # The replan budget counts the replans since the goal last came closer: an action
        # whose postconditions held left more goal atoms holding than the rollout had seen
        # since its last setback (a replan from a state with fewer goal atoms than that,
        # as when a push takes a tower down). A loop of failures spends it; a rollout that
        # recovers from one fault after another while its goal grows does not, also when
        # it grows again from below what it had once reached.
        self.max_replans = max_replans
        # The action limit stops a loop the replan budget cannot see (checks that pass while
        # the goal never comes) and bounds every rollout: (budget + 1) plans of at most two
        # actions per cube.
        self.max_actions = (
            (max_replans + 1) * 2 * len(planner.cube_names) if max_actions is None else max_actions
        )
        # A failed check is believed on a second look (`look_steps` later): one noisy
        # observation, or a cube still settling, costs no replan.
        self.confirm_checks = confirm_checks
        self.steps_per_action = steps_per_action
        # Consecutive observations with no plan before a world is declared unsolvable.
        self.unsolvable_confirmations = unsolvable_confirmations
        # ... and the dead end must still be seen this many physics steps after it was first
        # seen: a cube slid off a tower is in the air for a moment, a knocked tower settles.
        self.settle_steps = settle_steps
        self.look_steps = max(1, settle_steps // 10)  # a waiting world looks again this often
        self.on_event = on_event  # called with (world, event) as each event happens
        # A `batchlfd.execute.replay.PoseRecorder`: poses of chosen rollouts, frame by frame.
        self.recorder = recorder
        # Called with each action's Transition as the action ends (practice learns from them).
        self.on_transition = on_transition
        # Practice: `openings(rollout)` is the action a rollout tries first instead of its
        # first plan (then it plans as any other), or None.
        self.openings = openings
        self._before: dict[int, tuple] = {}  # world -> (state, poses) at its last command
        self.perturbation_log = None
        if perturber is not None:
            self.perturbation_log = PerturbationLog(
                perturber, worlds, planner.cube_names, self._log
            )
        self.index = {c: i for i, c in enumerate(planner.cube_names)}
        self.spots = release_spots(len(planner.cube_names))
        # A learned Release that leaves its cube against another (release_against) is
        # commanded with that cube and the spot in front of its freest face.
        self.against = {s.name: release_against(s) for s in schemas}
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
        self._goal: frozenset[Atom] = frozenset()
        self._logs: list[WorldLog] = []
        self._s: Slots | None = None
        self._status_period = 1  # physics steps between the worlds' skill status reads

    # -- one run --------------------------------------------------------------------------

    def run(
        self,
        goal: frozenset[Atom],
        progress: Callable[[int, int], None] | None = None,
        starts: tuple[np.ndarray, np.ndarray] | None = None,
        first_rollout: int = 0,
        rollout_ids: np.ndarray | None = None,
        tail_worlds: int = 0,
    ) -> list[WorldLog]:
        """Run every world until it stops; each world's next action starts as soon as its
        last one ends (worlds at different actions of different plans share each step).

        With `starts` (cube positions (R, n, 3) and quaternions (R, n, 4) of R rollouts, R >=
        world count), the worlds are slots for R rollouts: world w starts with rollout w (the
        caller has reset it to starts[w]), and when a world stops it is reset to the next
        rollout not yet begun, so no world idles while rollouts remain. Returns one log per
        rollout, numbered from `first_rollout` (a shard of a larger run: the perturbations
        are those rollouts'), or numbered `rollout_ids` (one id per rollout); `slot_rollout`
        then says which log each world ran last.

        With `tail_worlds`, the run stops once every rollout has begun and at most that many
        worlds are still busy: the logs of those rollouts are left unfinished and their
        indices are in `unfinished` (the caller runs them again, from their start, in a
        batch sized to them: a rollout's events do not depend on the batch).

        Every world keeps its own time: it is observed and decided for only when its action
        ends, its action's step budget is spent, its wait on a dead end is due for another
        look (every `look_steps`), or at once when a failed precondition check or a new
        rollout needs a decision. Where the worlds read their skill status only every few
        frames (CUDA), every simulate call starts and ends on that grid, counted from this
        run's start, so a world learns of its own action's end at the same point of its own
        timeline whatever the others do. Nothing a world sees or does depends on the other
        worlds, so a rollout's events are the same whichever world runs it and whoever runs
        beside it (with physics that keeps the worlds apart, as MuJoCo C's one solver per
        world)."""
        w_count = self.worlds.world_count
        r_count = w_count if starts is None else len(starts[0])
        if r_count < w_count:
            raise ValueError(
                f"{r_count} rollouts for {w_count} worlds: need at least one per world"
            )
        first = int(first_rollout)
        ids = first + np.arange(r_count) if rollout_ids is None else np.asarray(rollout_ids, np.int64)
        if ids.shape != (r_count,):
            raise ValueError(f"{len(ids)} rollout ids for {r_count} rollouts")
        self._ids = ids
        self.unfinished: list[int] = []
        self._goal = goal
        self._logs = [WorldLog(int(ids[r]), listener=self.on_event) for r in range(r_count)]
        # Every simulate call starts and ends on the worlds' status-read grid (a fake
        # world without one reads every step).
        start_grid = getattr(self.worlds, "start_status_grid", None)
        self._status_period = start_grid() if start_grid is not None else 1
        self._overlap = bool(getattr(self.worlds, "decides_while_stepping", False))
        # (a planner that plans in this process only, or a stand-in without `request`, waits)
        self._plan_async = (
            self._overlap and bool(getattr(self.worlds, "plans_while_stepping", False))
            and hasattr(self.planner, "request") and getattr(self.planner, "workers", 1) >= 2
        )  # fmt: skip
        s = self._s = Slots(w_count, self.worlds.step_count)
        self.slot_rollout = s.rollout
        for w in range(w_count):
            self._begin(w)
        if self.perturber is not None and (ids[:w_count] != np.arange(w_count)).any():
            self.perturber.restart(np.arange(w_count), ids[:w_count])
        if self.recorder is not None:
            self.recorder.start(np.arange(w_count), ids[:w_count], self.worlds.step_count)
        begun = w_count  # rollouts started so far
        calls_before = self.planner.calls
        self.outcomes = Counter()  # rollouts stopped so far, by outcome
        self.dead_ends = Counter()
        self._checks.clear()  # one run's observed states
        status = None
        stepped = False
        while True:
            if begun < r_count and not s.active.all():
                begun = self._refill(begun, r_count, starts)
            if s.due.any():
                stepped_status = self._round(status)
                if stepped_status is not None:
                    status, stepped = stepped_status, True
                if stepped and progress is not None:
                    progress(begun - int(s.active.sum()), r_count)
                stepped = False
            tail = bool(tail_worlds) and begun == r_count and s.active.sum() <= tail_worlds
            # (deciding while stepping, some world is due after nearly every round: the tail
            # is looked for after each)
            if (s.due.any() or (begun < r_count and not s.active.all())) and not (tail and self._overlap):
                continue
            if not s.active.any():
                break
            if tail:
                self.unfinished = sorted(int(r) for r in s.rollout[s.active])
                break
            status = self._execute()
            stepped = True
        if progress is not None and not self.unfinished:
            progress(r_count, r_count)
        self.planner_calls += self.planner.calls - calls_before
        for log in self._logs:
            log.clock = None
        return self._logs

    def _log(self, w) -> WorldLog:
        return self._logs[self._s.rollout[w]]

    def _begin(self, w: int) -> None:
        """World `w`'s log (its current rollout's) gets the rollout's clock."""
        dt = float(getattr(getattr(self.worlds, "config", None), "dt_s", 0.0) or 0.0)
        born = int(self._s.born[w])
        self._log(w).clock = lambda: (self.worlds.step_count - born) * dt

    def _finish(self, w: int, outcome: str, **data) -> None:
        s = self._s
        log = self._log(w)
        self.outcomes[outcome] += 1
        s.active[w] = False
        s.busy[w] = False
        s.pending[w] = False
        s.look_at[w] = -1
        log.outcome = outcome
        log.steps = int(self.worlds.step_count - s.born[w])
        log.add("stop", outcome=outcome, **data)
        log.clock = None  # a finished log holds no reference to the simulation

    def _refill(self, begun: int, r_count: int, starts) -> int:
        """Each stopped world starts the next rollout from its start pose; returns the count
        of rollouts begun."""
        t0 = time.perf_counter()
        s = self._s
        free = np.flatnonzero(~s.active)[: r_count - begun]
        ids = np.arange(begun, begun + len(free))
        self.worlds.reset_worlds(free, starts[0][ids], starts[1][ids])
        if self.perturber is not None:
            self.perturber.restart(free, self._ids[ids])
        s.start(free, ids, self.worlds.step_count)
        for w in free:
            self._begin(int(w))
        if self.recorder is not None:
            self.recorder.start(free, self._ids[ids], self.worlds.step_count)
        self.timing["reset"] += time.perf_counter() - t0
        return begun + len(free)

    def _round(self, status) -> np.ndarray | None:
        """Observe the due worlds, check the effects of the actions that just ended, and
        decide for each; then mark which worlds are due again at once.

        Deciding while stepping (`ArmWorlds.decides_while_stepping`), every world steps on
        through the next status period while the host decides, and the commands take
        effect at its end: one period after the observation they were decided on, whatever
        the host took, so a rollout's timeline still depends on it alone. Returns the skill
        status read at the end of that period, or None when the round did not step."""
        s = self._s
        which = np.flatnonzero(s.due)
        view = self._observe(which)
        if s.ended.any():
            view = self._check_effects(np.flatnonzero(s.ended), view, status)
        overlap = self._overlap and s.active.any()
        look = self.worlds.step_count  # (the steps queued next do not delay the next look)
        if overlap:
            self._simulate(self._status_period, "steps", wait=False)
        self._decide(which, view)
        if self._plan_async and overlap:
            self._take_plans(which, view)
        s.ended[:] = False
        # A world that is neither acting nor stopped nor waiting on a dead end (its
        # precondition check failed) is decided for again at its next look: now, or at
        # the end of the period it steps through. One that waits on its planner call looks
        # again at the end of the period.
        idle = np.flatnonzero(s.active & ~s.busy & s.due)
        waits = (s.unsolvable_since[idle] >= 0) | (s.doubt[idle] != 0)
        s.look_at[idle[waits]] = look + self.look_steps
        planning = s.pending[idle] & ~waits
        s.look_at[idle[planning]] = look + self._status_period
        waits |= planning
        s.due[:] = False
        s.due[idle[~waits]] = True
        if not overlap:
            return None
        waiting = s.active & ~s.busy & (s.look_at >= 0)
        t0 = time.perf_counter()
        self._send_commands()  # (their faults are read back once the period has run)
        status = self.worlds.read_status()
        self.timing["simulate"] += time.perf_counter() - t0
        self._mark_due(status, waiting)
        return status

    def _observe(self, which) -> View:
        """The worlds' observation, with the monitor's states and the true states of the
        worlds in `which` (both evaluated now: deciding while stepping, a later predicate
        launch would wait for the steps)."""
        t0 = time.perf_counter()
        obs_true = self.worlds.observe()
        obs = self.perturber.noisy(obs_true, which) if self.perturber is not None else obs_true
        states = self.observer.states(obs, which)
        true_states = states if obs is obs_true else self.observer.states(obs_true, which)
        view = View(obs_true, obs, states, true_states)
        self.timing["observe"] += time.perf_counter() - t0
        return view

    def _check(self, w: int, which: str, step: PlanStep, state: State) -> bool | None:
        """Check a step's pre- or postconditions on world `w`'s observed state. True or False:
        the verdict, logged (a verdict on a second look says so, with what the first look
        found); None: the check failed on a first look and the world looks again before it is
        believed (`confirm_checks`)."""
        key = (which, step, state)
        result = self._checks.get(key)
        if result is None:
            schema = self.schemas[step.action]
            lits = (preconditions if which == "pre" else effects)(schema, step.args)
            result = self._checks[key] = check_result(lits, state)
        ok, failures = result
        s = self._s
        if not ok and self.confirm_checks and s.doubt[w] == 0:
            s.doubt[w] = DOUBT_PRE if which == "pre" else DOUBT_POST
            s.first_look[w] = list(failures)
            return None
        again = {"looks": 2, "first_look_failed": s.first_look[w]} if s.doubt[w] else {}
        s.doubt[w] = 0
        log = self._log(w)
        if ok:
            log.add("check", check=which, action=step.text(), ok=True, **again)
        else:
            log.add("check", check=which, action=step.text(), ok=False, failed=list(failures),
                    **again)  # fmt: skip
        return ok

    # -- Fig. 3: execute ------------------------------------------------------------------

    def _execute(self) -> np.ndarray:
        """Send the commands decided this round and simulate until some world's action ends,
        the oldest action's budget is spent, or a waiting world's next look is due; marks
        those worlds due. Returns the skill status of every world."""
        s = self._s
        self._send_commands()
        waiting = s.active & ~s.busy & (s.look_at >= 0)
        steps = None
        if s.busy.any():
            oldest = int((self.worlds.step_count - s.started[s.busy]).max())
            steps = max(1, self.steps_per_action - oldest)
        if waiting.any():
            to_look = max(1, int((s.look_at[waiting] - self.worlds.step_count).min()))
            steps = to_look if steps is None else min(steps, to_look)
        period = self._status_period
        steps = -(-steps // period) * period  # to the next status read: see run()
        status = self._simulate(steps, "any" if s.busy.any() else "steps")
        self._mark_due(status, waiting)
        return status

    def _send_commands(self) -> None:
        """The commands decided since the last ones were sent, with their controller faults."""
        s = self._s
        new = s.kind != 0
        if new.any():
            if self.perturber is not None:
                self.perturber.before_action(s.kind)
                self.perturbation_log.action_faults(np.flatnonzero(new), s)
            self.worlds.command(s.kind, s.cube_a, s.cube_b, s.place)
            s.clear_commands()

    def _simulate(self, steps: int, until: str, wait: bool = True) -> np.ndarray | None:
        """`steps` physics steps (`ArmWorlds.run`), returning the skill status; with
        `wait=False` they are only queued (`ArmWorlds.advance`). The simulate time is the
        host's wait for the worlds."""
        t0 = time.perf_counter()
        on_frame = {} if self.recorder is None else {"on_frame": self._record_frame}
        if wait:
            status = self.worlds.run(steps, until=until, **on_frame)
        else:
            status = self.worlds.advance(steps, **on_frame)
        self.timing["simulate"] += time.perf_counter() - t0
        return status

    def _mark_due(self, status: np.ndarray, waiting: np.ndarray) -> None:
        """After a simulate call: the busy worlds whose action ended (or whose step budget
        is spent), and the `waiting` worlds whose next look has come, are due."""
        from batchlfd.kernels.skills import SkillStatus

        s = self._s
        elapsed = self.worlds.step_count - s.started
        s.ended[:] = s.busy & ((status != SkillStatus.RUNNING) | (elapsed >= self.steps_per_action))
        s.due |= s.ended | (waiting & (self.worlds.step_count >= s.look_at))
        s.look_at[s.due] = -1

    def _record_frame(self) -> None:
        # Each rollout keeps every `every_frames`-th frame of its own; observe only if one is due.
        active, now = self._s.active, self.worlds.step_count
        if len(self.recorder.due(active, now)):
            self.recorder.frame(self.worlds.observe(), active, now)

    # -- Fig. 3: check effects ------------------------------------------------------------

    def _check_effects(self, ended, view: View, status) -> View:
        """The worlds in `ended` (indices) have just ended an action: log it, check its
        postconditions (with error handling), and let the perturbations move cubes between
        actions; a world whose cube was moved is observed again. Returns the view to decide on."""
        t0 = time.perf_counter()
        s = self._s
        now = self.worlds.step_count
        for w in ended:
            step = s.plans[w][s.step[w]]
            log = self._log(w)
            if self.on_transition is not None:
                self._transition(int(w), step, view, int(status[w]))
            for event in s.armed[w]:  # where the perturbed action left its cube
                event["to"] = xyz(view.true.cube_pos_m[w, self.index[event["cube"]]])
            s.armed[w] = []
            log.actions += 1
            log.add("action", action=step.text(), status=self.status_name[int(status[w])],
                    steps=int(now - s.started[w]))  # fmt: skip
            if self.error_handling:
                ok = self._check(int(w), "post", step, view.states[w])
                if ok is None:
                    continue  # looked at again before it is believed
                if not ok:
                    s.need_plan[w] = True
                    continue
                self._goal_seen(int(w), view.states[w])
            s.step[w] += 1
        s.busy[ended] = False
        self.timing["decide"] += time.perf_counter() - t0
        if self.perturber is None:
            return view
        return self.perturbation_log.between_actions(ended, view, self._observe)

    # -- Fig. 3: decide (goal check, replan, check preconditions) -------------------------

    def _decide(self, which, view: View) -> None:
        """One decision for each world in `which` (indices) on `view`: a world whose state is
        not finite stops; the goal check; planning (one planner call per distinct observed
        state); the precondition check and the next action's command."""
        t0 = time.perf_counter()
        planned_s = self.timing["plan"]
        s = self._s
        which = np.asarray(which)
        was_active = s.active[which].copy()
        for w in which[s.active[which] & ~view.true.finite[which]]:
            self._finish(int(w), "physics", reason="simulation state is not finite")
        idle = which[s.active[which] & ~s.busy[which]]
        self._log_observation_noise(idle, view)
        # A postcondition check that failed on its first look is looked at again from the
        # world's next look on; until then the world waits.
        self._check_again(idle[(s.doubt[idle] == DOUBT_POST) & ~s.ended[idle]], view)
        idle = idle[s.doubt[idle] != DOUBT_POST]
        self._check_goal(idle, view)
        self._replan(idle[s.active[idle] & s.need_plan[idle]], view)
        self._check_preconditions_and_command(
            idle[s.active[idle] & ~s.busy[idle] & ~s.need_plan[idle]], view
        )
        self._explain_stops(which[was_active & ~s.active[which]], view)
        # (planning time has its own entry)
        self.timing["decide"] += time.perf_counter() - t0 - (self.timing["plan"] - planned_s)

    def _log_observation_noise(self, idle, view: View) -> None:
        if view.seen is view.true or not len(idle) or self.perturbation_log is None:
            return
        s = self._s
        # Open-loop, an observation is used only before the first plan and once it is spent.
        used = [int(w) for w in idle if self.error_handling or s.plans[w] is None
                or s.step[w] >= len(s.plans[w])]  # fmt: skip
        if used:
            self.perturbation_log.observation_noise(used, view, view.true_states)

    def _check_again(self, doubted, view: View) -> None:
        """The second look at the postconditions of an action whose first check failed."""
        s = self._s
        for w in doubted:
            ok = self._check(int(w), "post", s.plans[w][s.step[w]], view.states[w])
            if ok:
                self._goal_seen(int(w), view.states[w])
                s.step[w] += 1
            else:
                s.need_plan[w] = True

    def _check_goal(self, idle, view: View) -> None:
        """Goal check: every time with error handling; open-loop only before the first plan
        and once the plan is used up. The verdict is the true state at the moment the world
        stops."""
        s = self._s
        seen_goal = []
        for w in idle:
            plan_done = s.plans[w] is not None and s.step[w] >= len(s.plans[w])
            if self.error_handling or s.plans[w] is None or plan_done:
                if self._goal <= view.states[w]:
                    seen_goal.append(int(w))
                elif plan_done and not self.error_handling:
                    self._finish(int(w), "goal-not-reached")
                elif plan_done:
                    s.need_plan[w] = True
        for w in seen_goal:
            if self._goal <= view.true_states[w]:
                self._finish(w, "success")
            else:
                self._finish(w, "goal-not-reached", reason="observed goal, true state differs")

    def _replan(self, need, view: View) -> None:
        """Plan, one planner call per distinct observed state (the calls run in parallel)."""
        s = self._s
        to_plan = []
        for w in need:
            if s.pending[w]:  # asked before (and counted then): its call may have come in
                to_plan.append(int(w))
                continue
            if s.plans[w] is None:
                self._goal_seen(int(w), view.states[w])
            # The looks of a world waiting on a dead end are one replan, logged once.
            elif s.unsolvable_since[w] < 0:
                self._log(w).replans += 1
                self._setback(int(w), view.states[w])
                s.stalled[w] += 1
                if s.stalled[w] > self.max_replans:
                    self._finish(int(w), "replan-budget", replans=self._log(w).replans - 1,
                                 reason=f"{s.stalled[w] - 1} replans since the goal last came "
                                        f"closer ({s.closest[w]} of {len(self._goal)} goal atoms)")  # fmt: skip
                    continue
            opening = self.openings(int(s.rollout[w])) if self.openings and s.plans[w] is None else None
            if opening is not None:
                self._log(w).add("plan", status="solved", plan=[opening.text()], cached=False,
                                 reason="practice: the action tried first")  # fmt: skip
                s.plans[w], s.step[w], s.need_plan[w] = (opening,), 0, False
                continue
            to_plan.append(int(w))
        t_plan = time.perf_counter()
        states = [view.states[w] for w in to_plan]
        if self._plan_async:
            outs = self.planner.request(states, self._goal)
        else:
            outs = self.planner.plan_many(states, self._goal)
        self.timing["plan"] += time.perf_counter() - t_plan
        for w, out in zip(to_plan, outs, strict=True):
            s.pending[w] = out is None
            if out is None:
                continue  # it holds still; looked at again at the end of the period
            waiting = s.unsolvable_since[w] >= 0
            if not (waiting and out.status == "unsolvable"):
                extra = {"state": sorted(atom_text(a) for a in view.states[w])} if s.plans[w] is not None else {}
                self._log(w).add("plan", status=out.status, plan=[p.text() for p in out.plan],
                                 cached=out.cached, reason=out.reason, **extra)  # fmt: skip
            if out.status == "solved":
                s.plans[w], s.step[w], s.need_plan[w] = out.plan, 0, False
                s.unsolvable_seen[w], s.unsolvable_since[w] = 0, -1
            elif out.status == "unsolvable":
                self._confirm_dead_end(w, out, view)
            elif out.status != "already-satisfied":
                self._finish(int(w), "planner", reason=out.reason)

    def _take_plans(self, which, view: View) -> None:
        """Planning while stepping: the host waits for the round's planner calls only while
        the worlds still step through the period queued before it decided; the worlds in
        `which` whose call has come in are decided for as if it had come at once (on the
        same view), the others hold still and look again at the end of the period."""
        s = self._s
        waiting = which[s.pending[which] & s.active[which]]
        if not len(waiting):
            return
        t0 = time.perf_counter()
        self.planner.collect(until=getattr(self.worlds, "stepped", None))
        self.timing["plan"] += time.perf_counter() - t0
        t1 = time.perf_counter()
        planned_s = self.timing["plan"]
        self._replan(waiting, view)
        ready = waiting[s.active[waiting] & ~s.pending[waiting] & ~s.busy[waiting] & ~s.need_plan[waiting]]
        self._check_preconditions_and_command(ready, view)
        self._explain_stops(waiting[~s.active[waiting]], view)
        self.timing["decide"] += time.perf_counter() - t1 - (self.timing["plan"] - planned_s)

    def _goal_seen(self, w: int, state) -> None:
        """The replan budget's measure of progress: more goal atoms observed holding than
        the rollout had seen since its last setback start its count of replans again."""
        s = self._s
        held = len(self._goal & state)
        if held > s.closest[w]:
            s.closest[w], s.stalled[w] = held, 0

    def _setback(self, w: int, state) -> None:
        """A replan from fewer goal atoms than the rollout had seen: the mark progress is
        measured from comes down to them, so that building the goal up again counts as
        progress (the replan itself still counts)."""
        s = self._s
        s.closest[w] = min(s.closest[w], len(self._goal & state))

    def _confirm_dead_end(self, w: int, out, view: View) -> None:
        """A single noisy observation can show a state no action leads out of (a cube seen
        hovering over the one it rests on), and so can a moment of motion (a cube slid off a
        tower, still falling): look again, after the world has had time to settle, before
        giving up."""
        s = self._s
        s.unsolvable_seen[w] += 1
        if s.unsolvable_since[w] < 0:
            s.unsolvable_since[w] = self.worlds.step_count
        settled = self.worlds.step_count - s.unsolvable_since[w] >= self.settle_steps
        if s.unsolvable_seen[w] >= self.unsolvable_confirmations and settled:
            seen = dead_end_situations(view.states[w], self.planner.cube_names)
            kinds = sorted({kind for kind, _ in seen}) or ["none of these"]
            self.dead_ends.update(kinds)
            self._finish(int(w), "unsolvable", reason=out.reason,
                         seen=[t for _, t in seen], seen_kinds=kinds,
                         **self._stop_poses(view.true, int(w)))  # fmt: skip

    def _stop_poses(self, true, w: int) -> dict:
        """The true poses at a dead end (``poses``: cube -> [x, y, z, qx, qy, qz, qw], m,
        the robot's workspace frame; ``held``: the cube in the gripper, if any), so that the
        robot can practise from the very scene (``batchlfd refine``)."""
        names = self.planner.cube_names
        poses = {
            c: [round(float(v), 5) for v in (*true.cube_pos_m[w, i], *true.cube_quat_xyzw[w, i])]
            for i, c in enumerate(names)
        }  # fmt: skip
        held = int(true.held[w])
        return {"poses": poses, **({"held": names[held]} if 0 <= held < len(names) else {})}

    def _check_preconditions_and_command(self, ready, view: View) -> None:
        """Precondition checks, then the next action of every idle world that is ready."""
        s = self._s
        for w in ready:
            if self._log(w).actions >= self.max_actions:
                self._finish(int(w), "action-limit",
                             reason=f"the limit of {self.max_actions} actions, goal not reached")  # fmt: skip
                continue
            step = s.plans[w][s.step[w]]
            schema = self.schemas[step.action]
            if self.error_handling:
                ok = self._check(int(w), "pre", step, view.states[w])
                if ok is None:
                    continue  # looked at again before it is believed
                if not ok:
                    s.need_plan[w] = True
                    continue
            s.kind[w] = self.kind_of[step.action]
            s.cube_a[w] = self.index[step.args[0]]
            s.cube_b[w] = self.index[step.args[1]] if len(step.args) > 1 else -1
            if schema.skill == "release":
                against = self.against[step.action]
                s.cube_b[w] = -1 if against is None else self.index[step.args[against]]
                s.place[w] = (
                    free_spot(self.spots, view.seen.cube_pos_m[w, :, :2], 0.1)
                    if against is None
                    else against_spot(view.seen.cube_pos_m[w, :, :2], view.seen.cube_quat_xyzw[w],
                                      self.observer.evaluator.edges_m, s.cube_a[w], s.cube_b[w])
                )  # fmt: skip
            s.busy[w] = True
            s.started[w] = self.worlds.step_count
            if self.on_transition is not None:
                self._before[int(w)] = (view.states[w], _poses(view.true, int(w)))

    def _transition(self, w: int, step: PlanStep, view: View, status: int) -> None:
        state, poses = self._before.pop(w)
        self.on_transition(Transition(
            rollout=int(self._s.rollout[w]), step=step, before=state, after=view.states[w],
            poses_before=poses, poses_after=_poses(view.true, w),
            status=self.status_name[status],
        ))  # fmt: skip

    def _explain_stops(self, stopped, view: View) -> None:
        """The stop event of each world that stopped here gets the true final state against
        the goal: ``goal_met`` (how many goal atoms hold), ``goal_held`` and ``goal_unmet``
        (as text), so a failed world's log says what was left undone. The recorder keeps
        the poses of the stopped rollouts it was asked for."""
        stopped = [int(w) for w in stopped]
        finite = [w for w in stopped if view.true.finite[w]]
        true = view.true_states
        for w in finite:
            event = self._log(w).events[-1]
            if event.get("kind") != "stop":
                continue
            unmet = sorted(self._goal - true[w])
            event["goal_met"] = len(self._goal) - len(unmet)
            event["goal_held"] = [atom_text(a) for a in sorted(self._goal & true[w])]
            event["goal_unmet"] = [atom_text(a) for a in unmet]
        if self.recorder is not None:
            for w in stopped:
                self.recorder.stop(w, self._log(w))
