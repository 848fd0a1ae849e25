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

Everything is deterministic for a given seed. Lengths in metres, angles in radians, the
arrays of the returned :class:`Demonstration` in the human side frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from batchlfd.demo.recording import Demonstration
from batchlfd.errors import ScenarioError
from batchlfd.reference import HELD_NONE, evaluate_reference
from batchlfd.scene import TABLE, Arrangement, Scenario
from batchlfd.symbols import TABLE_FIELDS

SIDE = "human"
# Motion parameters (m, s).
PREGRASP_M = (0.08, 0.10)  # hand above the grasp point before descending
LIFT_M = (0.10, 0.12)  # cube bottom above its support after the lift
RETRACT_M = 0.13  # hand straight up after letting go (> the recogniser's 12 cm)
DROP_M = (0.001, 0.003)  # the cube is let go this far above its support
PLACE_ERR_M = (0.002, 0.005)  # placement error in xy
PLACE_ERR_RAD = (math.radians(1.0), math.radians(3.0))
SETTLE_S = 0.1
CLOSE_S = 0.2
IDLE_S = 0.5
HESITATE_S = (0.4, 0.8)
TREMOR_M = 0.0015
FREE_SPOT_GAP_M = 0.12  # a free table spot is this far from every other tower
PASS_OVER_M = 0.04  # clearance above a tower the hand or a carried cube passes over
AVOID_XY_M = 0.085  # a carried cube keeps its centre this far (xy) from other towers
BYSTANDER_M = (0.062, 0.095)  # the open hand's closest approach to the bystander cube
REST_HAND_M = (0.88, 0.0, 0.20)  # where the person's hand rests (near the operator)
MOVE_S = (0.5, 1.2)
CLEAR_S = 0.35  # a carried cube is clear of everything for at least this long


@dataclass(frozen=True)
class Move:
    """One planned pick-and-place: ``cube`` from ``src`` (a cube or table) to ``dst``."""

    cube: str
    src: str
    dst: str
    dst_xy: tuple[float, float] | None = None  # for dst == table

    @property
    def skills(self) -> tuple[str, str]:
        take = f"pick {self.cube}" if self.src == TABLE else f"unstack {self.cube} {self.src}"
        put = f"release {self.cube}" if self.dst == TABLE else f"stack {self.cube} {self.dst}"
        return take, put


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
        raise ScenarioError(
            f"{_label(scenario)}: unknown goal {goal!r} (known: {', '.join(scenario.goals)})"
        )
    if not rate_hz > 0 or not math.isfinite(rate_hz):
        raise ValueError(f"rate_hz must be positive, got {rate_hz}")
    if not noise_mm >= 0 or not math.isfinite(noise_mm):
        raise ValueError(f"noise_mm must be non-negative, got {noise_mm}")
    rng = np.random.default_rng(seed)
    goal_arr = scenario.goals[goal]
    moves = plan_moves(scenario, scenario.human_start, goal_arr, rng)
    sim = _Performer(scenario, goal_arr, rate_hz, rng)
    steps = sim.perform(moves)
    clean = sim.arrays()
    hand, pos = _add_noise(scenario, clean, noise_mm / 1000.0, rng)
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


def _label(scenario: Scenario) -> str:
    """The scenario's file where it came from one (errors name the file)."""
    return scenario.source or scenario.name


# --- Task planning -------------------------------------------------------------------------


class _World:
    """Supports and table positions of the cubes during planning."""

    def __init__(self, scenario: Scenario, start: Arrangement) -> None:
        self.edges = {c.name: c.edge_m for c in scenario.cubes}
        self.support = {p.cube: p.on for p in start.placements}
        self.xy = {n: tuple(start.poses[n].position_m[:2]) for n in self.support}

    def on_top_of(self, cube: str) -> str | None:
        for c, s in self.support.items():
            if s == cube:
                return c
        return None

    def clear(self, cube: str) -> bool:
        return self.on_top_of(cube) is None

    def base(self, cube: str) -> str:
        while self.support[cube] != TABLE:
            cube = self.support[cube]
        return cube

    def tower(self, base: str) -> list[str]:
        out = [base]
        while (nxt := self.on_top_of(out[-1])) is not None:
            out.append(nxt)
        return out

    def bases(self) -> list[str]:
        return [c for c, s in self.support.items() if s == TABLE]

    def apply(self, m: Move) -> None:
        self.support[m.cube] = m.dst
        if m.dst == TABLE:
            self.xy[m.cube] = m.dst_xy  # type: ignore[assignment]
        for c in self.tower(self.base(m.cube)):
            self.xy[c] = self.xy[self.base(m.cube)]


def plan_moves(
    scenario: Scenario, start: Arrangement, goal: Arrangement, rng: np.random.Generator
) -> list[Move]:
    """Deterministic blocksworld strategy from ``start`` to ``goal`` (relations only).

    A cube is *in place* when its support is its goal support and that support is in place
    (a cube whose goal is the table is in place anywhere on the table). Repeatedly: move a
    clear cube that is not in place onto its goal support when that is in place and clear
    (goal towers bottom-up, a base to its goal xy); otherwise move a clear cube that is not
    in place and rests on a cube to a free table spot. A goal xy taken by a tower that must
    be taken apart is cleared first.
    """
    w = _World(scenario, start)
    goal_on = {p.cube: p.on for p in goal.placements}
    goal_xy = {p.cube: p.xy_m for p in goal.placements if p.on == TABLE}
    order = [c for tower in goal.stacks() for c in tower]  # bottom-up, tower by tower
    moves: list[Move] = []

    def in_place(c: str) -> bool:
        if w.support[c] != goal_on[c]:
            return False
        return goal_on[c] == TABLE or in_place(goal_on[c])

    def sound_tower(base: str) -> bool:
        return all(in_place(c) for c in w.tower(base))

    def blockers(xy, cube: str) -> list[str]:
        return [b for b in w.bases() if b != cube and math.dist(w.xy[b], xy) < FREE_SPOT_GAP_M]

    def free_spot(cube: str) -> tuple[float, float]:
        others = [w.xy[b] for b in w.bases() if b != cube]
        # Keep the goal spots of bases still to be placed free where possible.
        pending = [goal_xy[c] for c in goal_xy if not in_place(c) and c != cube]
        return _free_spot(scenario, w.xy[w.base(cube)], others, pending, rng)

    for _ in range(4 * len(order) + 4):
        if all(in_place(c) for c in order):
            return moves
        move = None
        for c in order:
            if in_place(c) or not w.clear(c):
                continue
            tgt = goal_on[c]
            if tgt == TABLE:
                xy = goal_xy[c]
                blocked = blockers(xy, c)
                if not blocked:
                    move = Move(c, w.support[c], TABLE, tuple(xy))
                elif all(sound_tower(b) for b in blocked):
                    move = Move(c, w.support[c], TABLE, free_spot(c))
                else:  # clear the goal spot first: the top of a tower that must move
                    b = next(b for b in blocked if not sound_tower(b))
                    top = w.tower(b)[-1]
                    move = Move(top, w.support[top], TABLE, free_spot(top))
                break
            if w.clear(tgt) and in_place(tgt):
                move = Move(c, w.support[c], tgt)
                break
        if move is None:
            # Nothing constructive: put a misplaced clear cube that rests on a cube aside,
            # preferring one whose tower holds a cube needed next.
            cands = [c for c in order if w.clear(c) and not in_place(c) and w.support[c] != TABLE]
            if not cands:
                raise ScenarioError(f"{_label(scenario)}: the planner is stuck (no move found)")
            c = cands[0]
            move = Move(c, w.support[c], TABLE, free_spot(c))
        w.apply(move)
        moves.append(move)
    raise ScenarioError(f"{_label(scenario)}: the planner did not reach the goal")


def _free_spot(
    scenario: Scenario,
    near_xy,
    others: list,
    pending: list,
    rng: np.random.Generator,
) -> tuple[float, float]:
    """A table spot in the human area, >= 12 cm from every tower, near ``near_xy``."""
    xmin, xmax, ymin, ymax = scenario.sides[SIDE].area_m
    margin = max(c.edge_m for c in scenario.cubes) * 0.75 + 0.02
    xs = np.arange(xmin + margin, xmax - margin + 1e-9, 0.01)
    ys = np.arange(ymin + margin, ymax - margin + 1e-9, 0.01)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    cand = np.stack([gx.ravel(), gy.ravel()], axis=1)
    reach = np.hypot(*(cand - np.asarray(scenario.robot.base_m[:2])).T)
    ok = (reach >= 0.3) & (reach <= 0.78)
    for o in others:
        ok &= np.hypot(*(cand - np.asarray(o)).T) >= FREE_SPOT_GAP_M
    hard = ok.copy()
    for p in pending:
        ok &= np.hypot(*(cand - np.asarray(p)).T) >= FREE_SPOT_GAP_M
    if not ok.any():
        ok = hard
    if not ok.any():
        raise ScenarioError(f"{_label(scenario)}: no free table spot left on the human side")
    # A person puts a cube aside near where it was, but clearly apart (15-19 cm), so that
    # it is well clear of its old tower on the way.
    d = np.hypot(*(cand - np.asarray(near_xy)).T)
    score = np.abs(d - 0.17) + rng.uniform(0.0, 0.03, len(cand))
    score[~ok] = np.inf
    x, y = cand[int(np.argmin(score))]
    return (round(float(x), 4), round(float(y), 4))


# --- Motion --------------------------------------------------------------------------------


def _smoothstep5(tau: np.ndarray) -> np.ndarray:
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def _bezier(a: np.ndarray, c: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    s = s[:, None]
    return (1 - s) ** 2 * a + 2 * s * (1 - s) * c + s**2 * b


def _control_through(a: np.ndarray, m: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The control point of the quadratic curve a -> b that passes through m at s = 0.5."""
    return 2.0 * m - (a + b) / 2.0


def _seg_closest(p, a, b):
    """Closest point to p on segment a-b (any dimension)."""
    d = b - a
    L = float(d @ d)
    t = 0.0 if L < 1e-12 else float(np.clip((p - a) @ d / L, 0.0, 1.0))
    return a + t * d


class _Performer:
    """Moves the hand and cubes frame by frame (noise-free) and records the phases."""

    def __init__(
        self, scenario: Scenario, goal: Arrangement, rate_hz: float, rng: np.random.Generator
    ) -> None:
        self.sc = scenario
        self.goal = goal
        self.rate = rate_hz
        self.rng = rng
        self.names = scenario.cube_names
        self.idx = {n: i for i, n in enumerate(self.names)}
        self.half = scenario.edges_m / 2.0
        start = scenario.human_start
        self.pos = start.positions(self.names).copy()
        self.yaw = np.array(
            [
                2.0 * math.atan2(start.poses[n].quat_xyzw[2], start.poses[n].quat_xyzw[3])
                for n in self.names
            ]
        )
        self.support = {p.cube: p.on for p in start.placements}
        self.hand = np.array(REST_HAND_M, dtype=float)
        self.held = HELD_NONE
        self.offset = np.zeros(3)
        self._hand: list[np.ndarray] = []
        self._pos: list[np.ndarray] = []
        self._yaw: list[np.ndarray] = []
        self._held: list[np.ndarray] = []
        self.frames = 0
        self.home = (0, 0)
        self.home_bystander: str | None = None
        self.home_hesitation = False

    # Recording primitives.
    def _emit(self, hand: np.ndarray, yaw_held: np.ndarray | None = None) -> None:
        k = hand.shape[0]
        pos = np.repeat(self.pos[None], k, axis=0)
        yaw = np.repeat(self.yaw[None], k, axis=0)
        if self.held >= 0:
            pos[:, self.held] = hand - self.offset
            if yaw_held is not None:
                yaw[:, self.held] = yaw_held
        self._hand.append(hand)
        self._pos.append(pos)
        self._yaw.append(yaw)
        self._held.append(np.full(k, self.held, np.int32))
        self.frames += k
        self.hand = hand[-1].copy()
        if self.held >= 0:
            self.pos[self.held] = pos[-1, self.held]
            self.yaw[self.held] = yaw[-1, self.held]

    def n_frames(self, duration_s: float) -> int:
        return max(1, round(duration_s * self.rate))

    def hold(self, duration_s: float, tremor: bool = False) -> None:
        k = self.n_frames(duration_s)
        hand = np.repeat(self.hand[None], k, axis=0)
        if tremor:
            t = np.arange(1, k + 1) / self.rate
            f = self.rng.uniform(6.0, 10.0, 3)
            ph = self.rng.uniform(0.0, 2 * math.pi, 3)
            env = np.sin(np.pi * np.arange(1, k + 1) / k)[:, None]
            hand = hand + TREMOR_M * env * np.sin(2 * np.pi * f * t[:, None] + ph)
        self._emit(hand)

    def move(
        self,
        target: np.ndarray,
        control: np.ndarray | None = None,
        yaw_to: float | None = None,
        hesitate: bool = False,
        min_s: float = 0.0,
    ) -> None:
        """Minimum-jerk move along the quadratic curve hand -> control -> target, lasting
        at least ``min_s``."""
        a = self.hand.copy()
        b = np.asarray(target, float)
        c = (a + b) / 2.0 if control is None else np.asarray(control, float)
        dense = _bezier(a, c, b, np.linspace(0.0, 1.0, 65))
        length = float(np.linalg.norm(np.diff(dense, axis=0), axis=1).sum())
        duration = float(np.clip(0.5 + 1.8 * length, *MOVE_S)) * self.rng.uniform(0.95, 1.08)
        duration = max(duration, min_s)
        yaw0 = float(self.yaw[self.held]) if self.held >= 0 else 0.0

        def part(s0: float, s1: float, dur: float) -> None:
            k = self.n_frames(dur)
            tau = np.arange(1, k + 1) / k
            s = s0 + (s1 - s0) * _smoothstep5(tau)
            hand = _bezier(a, c, b, s)
            yaw = None
            if self.held >= 0 and yaw_to is not None:
                wobble = math.radians(0.4) * np.sin(np.pi * s) * np.sin(2 * np.pi * 1.7 * s)
                yaw = yaw0 + (yaw_to - yaw0) * s + wobble
            self._emit(hand, yaw)

        if hesitate:
            part(0.0, 0.5, 0.6 * duration)
            self.hold(self.rng.uniform(*HESITATE_S), tremor=True)
            part(0.5, 1.0, 0.6 * duration)
        else:
            part(0.0, 1.0, duration)

    def arrays(self) -> dict[str, np.ndarray]:
        yaw = np.concatenate(self._yaw)
        quat = np.zeros((*yaw.shape, 4))
        quat[..., 2] = np.sin(yaw / 2)
        quat[..., 3] = np.cos(yaw / 2)
        held = np.concatenate(self._held)
        return {
            "hand": np.concatenate(self._hand),
            "pos": np.concatenate(self._pos),
            "quat": quat,
            "held": held,
            "closed": held >= 0,
        }

    # Geometry of the current scene.
    def top(self, i: int) -> float:
        return float(self.pos[i, 2] + self.half[i])

    def tower_of(self, cube: str) -> list[str]:
        base = cube
        while self.support[base] != TABLE:
            base = self.support[base]
        out = [base]
        while True:
            nxt = [c for c, s in self.support.items() if s == out[-1]]
            if not nxt:
                return out
            out.append(nxt[0])

    def _lift_curve(self, a, b, below: float, exclude: set[int], control=None) -> np.ndarray:
        """A control point for a -> b that keeps PASS_OVER_M above every tower it crosses;
        ``below`` is how far the lowest point of what moves is under the hand."""
        c = (a + b) / 2.0 if control is None else np.array(control, float)
        s = np.linspace(0.0, 1.0, 81)
        for _ in range(40):
            path = _bezier(a, c, b, s)
            deficit = 0.0
            for i in range(len(self.names)):
                if i in exclude:
                    continue
                dxy = np.hypot(*(path[:, :2] - self.pos[i, :2]).T)
                near = dxy < self.half[i] * 1.5 + 0.04
                if near.any():
                    need = self.top(i) + PASS_OVER_M - (path[near, 2] - below)
                    w = 2 * s[near] * (1 - s[near])
                    deficit = max(deficit, float(np.max(need / np.maximum(w, 0.05))))
            if deficit <= 0.0:
                return c
            c[2] += deficit + 0.005
        return c

    # The person's actions.
    def perform(self, moves: list[Move]) -> list[Step]:
        rng = self.rng
        self.hold(IDLE_S)
        steps = [Step(m) for m in moves]
        n_moves = len(moves)
        # Which open-hand transit passes by a bystander (index n_moves = the move home),
        # and which move hesitates (transits 0..n-1, n = home, and transports n..2n-1).
        self._involved = [{m.cube, m.src, m.dst} - {TABLE} for m in moves]
        everyone = set().union(*self._involved) if moves else set()
        self._never = set(self.names) - everyone
        # A carry hesitates only where it is long enough to stay well clear of both ends;
        # otherwise the hesitation moves on to the next open-hand transit.
        self._hesitate_at = int(rng.integers(0, max(1, 2 * n_moves)))
        self._pass = self._plan_pass(moves)
        for k, (m, st) in enumerate(zip(moves, steps, strict=True)):
            self._transit_to_grasp(k, m, st, moves)
            self._take(m, st)
            self._put(m, st, k)
        start = self.frames
        target = np.array(REST_HAND_M)
        self._open_move(target, n_moves, moves, None)
        self.hold(IDLE_S)
        self.home = (start, self.frames)
        return steps

    def _plan_pass(self, moves: list[Move]) -> tuple[int, str] | None:
        """Which open-hand transit (k: the one before move k; len(moves): the move home)
        passes close to which cube: one not involved in move k-1 or k, nor is any cube on
        it; preferring a cube the demonstration never touches and a short detour."""
        support = dict(self.support)
        xy = {n: self.pos[self.idx[n], :2].copy() for n in self.names}
        edge = dict(zip(self.names, 2 * self.half, strict=True))

        def z_of(c: str) -> float:
            z, s = edge[c] / 2, support[c]
            while s != TABLE:
                z += edge[s]
                s = support[s]
            return z

        def above(c: str) -> list[str]:
            out, cur = [], c
            while nxt := [x for x, s in support.items() if s == cur]:
                out.append(nxt[0])
                cur = nxt[0]
            return out

        rest = np.array(REST_HAND_M)
        prev_end = rest
        best = None
        for k in range(len(moves) + 1):
            if k < len(moves):
                m = moves[k]
                c = m.cube
                b = np.array([*xy[c], z_of(c) + 0.11])
            else:
                b = rest
            a = prev_end
            inv = set(self._involved[k - 1]) if k > 0 else set()
            if k < len(moves):
                inv |= self._involved[k]
            for n in self.names:
                if n in inv or any(x in inv for x in above(n)):
                    continue
                q = np.array([*xy[n], z_of(n)])
                d = float(np.linalg.norm(_seg_closest(q[:2], a[:2], b[:2]) - q[:2]))
                dive = max(0.0, (a[2] + b[2]) / 2 - (q[2] + (0.05 if not above(n) else 0.0)))
                score = d + 0.5 * dive + (0.0 if n in self._never else 0.15)
                if best is None or score < best[0]:
                    best = (score, k, n)
            if k < len(moves):
                m = moves[k]
                support[m.cube] = m.dst
                if m.dst == TABLE:
                    xy[m.cube] = np.asarray(m.dst_xy, float)
                    ztop = edge[m.cube]
                else:
                    xy[m.cube] = xy[m.dst].copy()
                    ztop = z_of(m.cube) + edge[m.cube] / 2
                prev_end = np.array([*xy[m.cube], ztop + 0.14])
        return None if best is None else (best[1], best[2])

    def _open_move(self, target, k: int, moves: list[Move], st: Step | None) -> None:
        a, b = self.hand.copy(), np.asarray(target, float)
        exclude: set[int] = set()
        control = None
        bystander = None
        if self._pass is not None and self._pass[0] == k:
            bystander = self.idx[self._pass[1]]
        if bystander is not None:
            exclude.add(bystander)
            control = self._pass_by(a, b, bystander, exclude)
            if st is not None:
                st.bystander = self.names[bystander]
            else:
                self.home_bystander = self.names[bystander]
        control = self._lift_curve(a, b, 0.0, exclude, control)
        hes = self._hesitate_at == k
        if hes:
            self._hesitate_at = 1 << 30
            if st is not None:
                st.hesitation = True
            else:
                self.home_hesitation = True
        self.move(b, control, hesitate=hes)

    def _pass_by(self, a, b, i: int, exclude: set[int]) -> np.ndarray:
        """A control point that takes the open hand 6-10 cm past cube i's centre."""
        q = self.pos[i]
        cp = _seg_closest(q[:2], a[:2], b[:2])
        u = cp - q[:2]
        if np.linalg.norm(u) < 1e-3:
            d = b[:2] - a[:2]
            u = np.array([-d[1], d[0]])
        u = u / np.linalg.norm(u)
        lo, hi = BYSTANDER_M
        s = np.linspace(0.0, 1.0, 201)
        top = self.tower_of(self.names[i])[-1] == self.names[i]
        # Past a tower top: beside and above it; past a lower cube: beside it, at its height.
        off_xy, off_z = (0.055, 0.05) if top else (0.075, 0.0)
        best = None
        # Beside the cube on the side of the way, else turned further round it.
        for turn_deg in (0, 45, -45, 90, -90, 135, -135, 180):
            ang = math.radians(turn_deg)
            rot = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
            v = rot @ u
            scale = 1.0
            for _ in range(30):
                via = np.array([*(q[:2] + v * off_xy * scale), q[2] + off_z * scale])
                c = self._lift_curve(a, b, 0.0, exclude, _control_through(a, via, b))
                dmin = float(np.min(np.linalg.norm(_bezier(a, c, b, s) - q, axis=1)))
                miss = max(lo - dmin, dmin - hi, 0.0)
                if best is None or miss < best[0]:
                    best = (miss, c)
                if miss == 0.0:
                    return c
                scale *= 1.04 if dmin < lo else 0.97
        return best[1]  # type: ignore[index]

    def _transit_to_grasp(self, k: int, m: Move, st: Step, moves: list[Move]) -> None:
        rng = self.rng
        i = self.idx[m.cube]
        self.offset = np.array(
            [rng.uniform(-0.0025, 0.0025), rng.uniform(-0.0025, 0.0025), rng.uniform(0.012, 0.014)]
        )
        grasp = self.pos[i] + self.offset
        pre = grasp + np.array([0.0, 0.0, rng.uniform(*PREGRASP_M)])
        t0 = self.frames
        self._open_move(pre, k, moves, st)
        st.transit = (t0, self.frames)
        self._grasp_at = grasp

    def _take(self, m: Move, st: Step) -> None:
        rng = self.rng
        i = self.idx[m.cube]
        t0 = self.frames
        self.hold(rng.uniform(0.15, 0.3))
        self.move(self._grasp_at)
        self.hold(rng.uniform(0.08, 0.15))
        self.held = i
        st.hold = (self.frames, 0)
        self.hold(CLOSE_S)
        sup_top = 0.0 if m.src == TABLE else self.top(self.idx[m.src])
        self._lift_top = sup_top + rng.uniform(*LIFT_M)
        self.support[m.cube] = "hand"
        self.move(self.hand + np.array([0.0, 0.0, self._lift_top - sup_top]))
        st.take = (t0, self.frames)

    def _put(self, m: Move, st: Step, k: int) -> None:
        rng = self.rng
        i = self.idx[m.cube]
        half = self.half[i]
        # Where the cube goes.
        err_r = rng.uniform(*PLACE_ERR_M)
        err_a = rng.uniform(0.0, 2 * math.pi)
        err = err_r * np.array([math.cos(err_a), math.sin(err_a)])
        yaw_err = rng.uniform(*PLACE_ERR_RAD) * rng.choice([-1.0, 1.0])
        if m.dst == TABLE:
            dst_xy = np.asarray(m.dst_xy, float) + err
            dst_top = 0.0
            base_yaw = 0.0
            for p in self.goal.placements:
                if (
                    p.cube == m.cube
                    and p.on == TABLE
                    and p.xy_m is not None
                    and math.dist(p.xy_m, m.dst_xy) < 1e-6  # type: ignore[arg-type]
                ):
                    base_yaw = p.yaw_rad
        else:
            j = self.idx[m.dst]
            dst_xy = self.pos[j, :2] + err
            dst_top = self.top(j)
            base_yaw = float(self.yaw[j])
        # Nearest multiple of 90 deg to the cube's yaw, so the wrist turns little.
        yaw_now = float(self.yaw[i])
        base_yaw += round((yaw_now - base_yaw) / (math.pi / 2)) * (math.pi / 2)
        yaw_to = base_yaw + yaw_err
        # Transport: horizontal, around every other tower, high enough over the target.
        src_tower = set()
        if m.src != TABLE:
            src_tower = {self.idx[c] for c in self.tower_of(m.src)}
        dst_tower = set() if m.dst == TABLE else {self.idx[c] for c in self.tower_of(m.dst)}
        others = [j for j in range(len(self.names)) if j != i and j not in src_tower | dst_tower]
        bottom_below_hand = self.offset[2] + half
        a = self.hand.copy()
        b_xy = dst_xy + self.offset[:2]
        cruise = max(self._lift_top, dst_top + rng.uniform(*LIFT_M))
        for j in others:
            d = np.linalg.norm(_seg_closest(self.pos[j, :2], a[:2], b_xy) - self.pos[j, :2])
            if d < 0.15:
                cruise = max(cruise, self.top(j) + PASS_OVER_M)
        t0 = self.frames
        if cruise > self._lift_top + 1e-6:  # lift on up first, still straight
            self.move(self.hand + np.array([0.0, 0.0, cruise - self._lift_top]))
        a = self.hand.copy()
        b = np.array([*b_xy, cruise + bottom_below_hand])
        control = self._avoid_xy(a, b, [self.pos[j] for j in others])
        ts = self.frames
        n_moves = len(self._involved)
        hesitate = self._hesitate_at == n_moves + k
        if hesitate and np.linalg.norm(b[:2] - a[:2]) < 0.2:
            hesitate = False
            self._hesitate_at = k + 1  # the next transit (or the move home) hesitates
        if hesitate:
            self._hesitate_at = 1 << 30
            st.hesitation = True
        self.move(b, control, yaw_to=yaw_to, hesitate=hesitate, min_s=self._careful_s(a, b, i))
        st.transport = (ts, self.frames)
        self.hold(rng.uniform(0.1, 0.25))
        # Descend and let go a little above the support.
        drop = rng.uniform(*DROP_M)
        self.move(np.array([*b_xy, dst_top + drop + half + self.offset[2]]))
        self.hold(rng.uniform(0.12, 0.22))
        self.held = HELD_NONE
        st.hold = (st.hold[0], self.frames)
        self.support[m.cube] = m.dst
        # The cube settles onto its support while the open hand stays.
        k = self.n_frames(SETTLE_S)
        z0, z1 = float(self.pos[i, 2]), dst_top + half
        zs = z0 + (z1 - z0) * _smoothstep5(np.arange(1, k + 1) / k)
        for z in zs:
            self.pos[i, 2] = z
            self._emit(self.hand[None].copy())
        self.pos[i, 2] = z1
        self.hold(rng.uniform(0.08, 0.15))
        self.move(self.hand + np.array([0.0, 0.0, RETRACT_M]))
        self.hold(rng.uniform(0.1, 0.2))
        st.put = (t0, self.frames)

    def _careful_s(self, a, b, i: int) -> float:
        """How long a carry between towers close together takes at least, so that the cube
        is clear of both (above and touching nothing) for CLEAR_S: over a short way a person
        moves slower."""
        length = float(np.linalg.norm(b[:2] - a[:2]))
        reach = 2 * self.half[i] * 1.06 - 0.01 + 0.002  # footprints overlap within this
        if length <= 2 * reach:
            return MOVE_S[1] * 2
        s_a, s_b = reach / length, 1.0 - reach / length
        tau = np.linspace(0.0, 1.0, 2001)
        sm = _smoothstep5(tau)
        t_a, t_b = np.interp(s_a, sm, tau), np.interp(s_b, sm, tau)
        return float(min(CLEAR_S / max(t_b - t_a, 1e-3), MOVE_S[1] * 2))

    def _avoid_xy(self, a, b, obstacles: list[np.ndarray]) -> np.ndarray:
        """A control point (same height) keeping the carried cube AVOID_XY_M from every
        obstacle in xy: straight if possible, else bent round the nearest one."""
        s = np.linspace(0.0, 1.0, 121)

        def clearance(c) -> float:
            path = _bezier(a, c, b, s)[:, :2]
            if not obstacles:
                return math.inf
            return min(float(np.min(np.hypot(*(path - o[:2]).T))) for o in obstacles)

        c = (a + b) / 2.0
        if clearance(c) >= AVOID_XY_M:
            return c
        blocking = min(
            obstacles,
            key=lambda o: np.linalg.norm(_seg_closest(o[:2], a[:2], b[:2]) - o[:2]),
        )
        q = blocking[:2]
        cp = _seg_closest(q, a[:2], b[:2])
        d = b[:2] - a[:2]
        perp = np.array([-d[1], d[0]]) / max(np.linalg.norm(d), 1e-9)
        sides = [perp, -perp]
        if np.linalg.norm(cp - q) > 1e-6:
            u = (cp - q) / np.linalg.norm(cp - q)
            sides = [u, -u]
        for u in sides:
            for r in np.arange(0.10, 0.30, 0.01):
                via = np.array([*(q + u * r), (a[2] + b[2]) / 2])
                cand = _control_through(a, via, b)
                if clearance(cand) >= AVOID_XY_M:
                    return cand
        raise ScenarioError(f"{_label(self.sc)}: no way round the towers for the carried cube")


# --- Tracking noise ------------------------------------------------------------------------


def _add_noise(
    scenario: Scenario, clean: dict[str, np.ndarray], sigma_m: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian noise on hand and cube positions that leaves every predicate as it was."""
    hand, pos = clean["hand"], clean["pos"]
    hand_n = hand + rng.normal(0.0, sigma_m, hand.shape)
    if sigma_m == 0.0:
        return hand_n, pos.copy()
    edges = scenario.edges_m
    base = scenario.robot.base_m

    def tables(p, frames):
        return evaluate_reference(
            edges,
            p[frames],
            clean["quat"][frames],
            hand[frames],
            clean["closed"][frames].astype(np.int32),
            clean["held"][frames],
            robot_base_m=base,
        )

    every = np.arange(pos.shape[0])
    ref = tables(pos, every)
    pos_n = pos + rng.normal(0.0, sigma_m, pos.shape)
    bad = every
    for attempt in range(11):
        got = tables(pos_n, bad)
        diff = np.zeros(len(bad), bool)
        for f in TABLE_FIELDS:
            a, b = getattr(got, f), getattr(ref, f)[bad]
            diff |= (a != b).reshape(len(bad), -1).any(axis=1)
        bad = bad[diff]
        if not len(bad):
            break
        if attempt == 10:
            pos_n[bad] = pos[bad]
        else:
            pos_n[bad] = pos[bad] + rng.normal(0.0, sigma_m, pos[bad].shape)
    return hand_n, pos_n
