"""Synthetic human demonstrations: a scripted person performs a goal on the human side.

:func:`synthesise` plans the goal with a simple deterministic blocksworld strategy (clear
what is in the way onto free table spots, build the goal towers bottom-up) and then moves a
hand the way a person would, recording at ``rate_hz`` in the human side's frame:

* minimum-jerk (5th-order smoothstep) moves between waypoints, 0.5-1.2 s each, along smooth
  quadratic curves that keep 4 cm above any tower they pass over;
* each cube is approached from above (pre-grasp 8-10 cm up), the hand descends, closes for
  0.2 s, lifts straight up to 10-12 cm above the support (higher where the way is blocked),
  carries the cube rigidly (cube = hand - grasp offset, a slight yaw wobble) around every
  other cube (never over one: the held cube is above or touches nothing while in transit),
  (slower, up to 2.4 s, between towers close together, so that it is clear of both for
  0.35 s), descends over the target, lets go 1-3 mm above it a few millimetres and 1-3 degrees off,
  the cube settles in 0.1 s to rest exactly on its support, and the hand retracts 13 cm up;
* one hesitation (a 0.4-0.8 s pause mid-move with a small tremor), and once per
  demonstration an open hand that passes 6-10 cm from a cube not involved in the skill;
* Gaussian tracking noise (``noise_mm`` std per axis, independent per frame) on the hand and
  every cube, resting or not. Noise is drawn so that it does not flip a Table 1 predicate: a
  frame whose noisy predicates differ from its noise-free ones is drawn again (and left
  noise-free after ten tries), so the recording's symbols are those of the scripted motion.

The pieces, one module each, put in order here (which also builds the :class:`Demonstration`):

* :mod:`~batchlfd.demo.synth_plan`: which pick-and-place moves reach the goal;
* :mod:`~batchlfd.demo.synth_motion`: hand moves and holds, and the frames they leave;
* :mod:`~batchlfd.demo.synth_paths`: which way the hand goes among the towers;
* :mod:`~batchlfd.demo.synth_grasp`: taking a cube and letting it go;
* :mod:`~batchlfd.demo.synth_placement`: where a cube goes;
* :mod:`~batchlfd.demo.synth_noise`: the tracking noise.

Everything is deterministic for a given seed. Lengths in metres, angles in radians, the
arrays of the returned :class:`Demonstration` in the human side frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from batchlfd.demo.recording import Demonstration
from batchlfd.demo.synth_grasp import LIFT_M, grasp_point, let_go, take
from batchlfd.demo.synth_motion import REST_HAND_M, Recorder
from batchlfd.demo.synth_noise import add_noise
from batchlfd.demo.synth_paths import (
    avoid_xy,
    careful_s,
    carry_obstacles,
    cruise_height,
    lift_curve,
    pass_by,
    plan_pass,
)
from batchlfd.demo.synth_placement import SIDE, put_down_pose
from batchlfd.demo.synth_plan import Move, plan_moves
from batchlfd.errors import ScenarioError
from batchlfd.scene import TABLE, Arrangement, Scenario

__all__ = ["SIDE", "Move", "Step", "SynthResult", "plan_moves", "synthesise", "synthesise_steps"]

IDLE_S = 0.5  # the hand rests this long before the first move and after the last


@dataclass
class Step:
    """Frame ranges (``[start, end)``) of one executed move, for checks and tests."""

    move: Move
    transit: tuple[int, int] = (0, 0)  # open hand, from the previous skill to pre-grasp
    take: tuple[int, int] = (0, 0)  # approach .. lift top (the Pick / Unstack motion)
    hold: tuple[int, int] = (0, 0)  # frames with the cube in the closed hand
    transport: tuple[int, int] = (0, 0)  # horizontal carry between lift and descent
    put: tuple[int, int] = (0, 0)  # transport .. retract top (the Release / Stack motion)
    bystander: str | None = None  # the cube the hand passed close to during the transit
    hesitation: bool = False


@dataclass
class SynthResult:
    demo: Demonstration
    steps: list[Step] = field(default_factory=list)
    home: tuple[int, int] = (0, 0)  # the final open-hand move back to rest
    home_bystander: str | None = None  # the cube passed close to on the way home, if any
    home_hesitation: bool = False


def synthesise(
    scenario: Scenario,
    goal: str,
    seed: int = 0,
    rate_hz: float = 90.0,
    noise_mm: float = 1.0,
) -> Demonstration:
    """A recorded human demonstration of ``goal`` (see the module docstring)."""
    return synthesise_steps(scenario, goal, seed, rate_hz, noise_mm).demo


def synthesise_steps(
    scenario: Scenario,
    goal: str,
    seed: int = 0,
    rate_hz: float = 90.0,
    noise_mm: float = 1.0,
) -> SynthResult:
    """:func:`synthesise`, also returning the frame ranges of each executed move."""
    if goal not in scenario.goals:
        label = scenario.source or scenario.name  # the scenario's file where it came from one
        known = ", ".join(scenario.goals)
        raise ScenarioError(f"{label}: unknown goal {goal!r} (known: {known})")
    if not rate_hz > 0 or not math.isfinite(rate_hz):
        raise ValueError(f"rate_hz must be positive, got {rate_hz}")
    if not noise_mm >= 0 or not math.isfinite(noise_mm):
        raise ValueError(f"noise_mm must be non-negative, got {noise_mm}")
    rng = np.random.default_rng(seed)
    scenario = scenario.for_goal(goal)  # a request is performed from its own scene
    goal_arr = scenario.goals[goal]
    moves = plan_moves(scenario, scenario.human_start, goal_arr, rng)
    sim = _Performer(scenario, goal_arr, rate_hz, rng)
    steps = sim.perform(moves)
    clean = sim.rec.arrays()
    hand, pos = add_noise(scenario, clean, noise_mm / 1000.0, rng)
    frame_count = hand.shape[0]
    skills = [s for m in moves for s in m.skills]
    demo = Demonstration(
        path=f"synth-{scenario.name}-{goal}-seed{seed}",
        rate_hz=float(rate_hz),
        side=SIDE,
        frame=scenario.sides[SIDE],
        cube_names=scenario.cube_names,
        edges_m=scenario.edges_m,
        t_s=np.arange(frame_count) / float(rate_hz),
        hand_pos_m=hand,
        hand_closed=clean["closed"],
        held=clean["held"],
        cube_pos_m=pos,
        cube_quat_xyzw=clean["quat"],
        meta={
            "scenario": scenario.name,
            "goal": goal,
            "seed": int(seed),
            "generator": "batchlfd synth",
            "skills": skills,
        },
    )
    return SynthResult(demo, steps, sim.home, sim.home_bystander, sim.home_hesitation)


class _Performer:
    """The person's actions in order (noise-free): rest; for each move a transit to the
    cube, take, carry and put; the move home; rest. Decides which move hesitates and which
    open-hand transit passes a bystander cube, and keeps the frame ranges of each phase."""

    def __init__(
        self, scenario: Scenario, goal: Arrangement, rate_hz: float, rng: np.random.Generator
    ) -> None:
        self.rec = Recorder(scenario, rate_hz, rng)
        self.goal = goal
        self.home = (0, 0)
        self.home_bystander: str | None = None
        self.home_hesitation = False
        self._n_moves = 0
        self._hesitate_at = -1
        self._pass: tuple[int, str] | None = None

    def perform(self, moves: list[Move]) -> list[Step]:
        rec = self.rec
        rec.hold(IDLE_S)
        steps = [Step(m) for m in moves]
        self._n_moves = n_moves = len(moves)
        # Which open-hand transit passes by a bystander (index n_moves = the move home),
        # and which move hesitates (transits 0..n-1, n = home, and transports n..2n-1).
        involved = [{m.cube, m.src, m.dst} - {TABLE} for m in moves]
        everyone = set().union(*involved) if moves else set()
        never = set(rec.names) - everyone
        # A carry hesitates only where it is long enough to stay well clear of both ends;
        # otherwise the hesitation moves on to the next open-hand transit.
        self._hesitate_at = int(rec.rng.integers(0, max(1, 2 * n_moves)))
        self._pass = plan_pass(rec, moves, involved, never)
        for k, (m, st) in enumerate(zip(moves, steps, strict=True)):
            self._pick_and_place(k, m, st)
        start = rec.frames
        self._open_move(np.array(REST_HAND_M), n_moves, None)
        rec.hold(IDLE_S)
        self.home = (start, rec.frames)
        return steps

    def _pick_and_place(self, k: int, m: Move, st: Step) -> None:
        rec = self.rec
        grasp, pre = grasp_point(rec, m.cube)
        t0 = rec.frames
        self._open_move(pre, k, st)
        st.transit = (t0, rec.frames)
        hold_start, lift_top = take(rec, m, grasp)
        st.hold = (hold_start, 0)
        st.take = (st.transit[1], rec.frames)
        dst_xy, dst_top, yaw_to = put_down_pose(rec, self.goal, m.cube, m.dst, m.dst_xy)
        t0 = rec.frames
        hand_xy = self._carry(k, m, st, lift_top, dst_xy, dst_top, yaw_to)
        st.hold = (st.hold[0], let_go(rec, m, hand_xy, dst_top))
        st.put = (t0, rec.frames)

    def _open_move(self, target, k: int, st: Step | None) -> None:
        """The open hand to ``target`` on transit ``k`` (``st`` None: the move home)."""
        rec = self.rec
        a, b = rec.hand.copy(), np.asarray(target, float)
        exclude: set[int] = set()
        control = None
        if self._pass is not None and self._pass[0] == k:
            bystander = rec.idx[self._pass[1]]
            exclude.add(bystander)
            control = pass_by(rec, a, b, bystander, exclude)
            if st is not None:
                st.bystander = rec.names[bystander]
            else:
                self.home_bystander = rec.names[bystander]
        control = lift_curve(rec, a, b, 0.0, exclude, control)
        hes = self._hesitate_at == k
        if hes:
            self._hesitate_at = 1 << 30
            if st is not None:
                st.hesitation = True
            else:
                self.home_hesitation = True
        rec.move(b, control, hesitate=hes)

    def _carry(
        self,
        k: int,
        m: Move,
        st: Step,
        lift_top: float,
        dst_xy: np.ndarray,
        dst_top: float,
        yaw_to: float,
    ) -> np.ndarray:
        """Transport from the lift to above the target: horizontal, around every other
        tower, high enough over the target. Returns the hand's xy over the target."""
        rec = self.rec
        rng = rec.rng
        i = rec.idx[m.cube]
        others = carry_obstacles(rec, m)
        bottom_below_hand = rec.offset[2] + rec.half[i]
        hand_xy = dst_xy + rec.offset[:2]
        low = max(lift_top, dst_top + rng.uniform(*LIFT_M))
        cruise = cruise_height(rec, rec.hand[:2], hand_xy, others, low)
        if cruise > lift_top + 1e-6:  # lift on up first, still straight
            rec.move(rec.hand + np.array([0.0, 0.0, cruise - lift_top]))
        a = rec.hand.copy()
        b = np.array([*hand_xy, cruise + bottom_below_hand])
        control = avoid_xy(rec, a, b, [rec.pos[j] for j in others])
        ts = rec.frames
        hesitate = self._hesitate_at == self._n_moves + k
        if hesitate and np.linalg.norm(b[:2] - a[:2]) < 0.2:
            hesitate = False
            self._hesitate_at = k + 1  # the next transit (or the move home) hesitates
        if hesitate:
            self._hesitate_at = 1 << 30
            st.hesitation = True
        rec.move(b, control, yaw_to=yaw_to, hesitate=hesitate, min_s=careful_s(a, b, rec.half[i]))
        st.transport = (ts, rec.frames)
        rec.hold(rng.uniform(0.1, 0.25))
        return hand_xy
