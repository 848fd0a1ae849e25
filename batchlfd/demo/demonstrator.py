"""A second demonstrator: random blocksworld plans, a person's habits, a tracker's noise.

Written unlike :mod:`batchlfd.demo.synth` (which scripts the thesis goals and draws noise that
flips no predicate), to test recognition and learning on what it was not tuned on:

* **Task:** 3-10 cubes in random towers on a 10 cm grid, a random plan of valid moves
  (any clear cube onto any clear cube or a free grid spot), cubes listed in the header in a
  random order.
* **Motion:** straight segments with a cosine speed profile at a peak speed drawn per
  demonstration (``Habits.speed_m_s``), a physiological tremor (1 mm at 9 Hz) on the hand,
  the held cube rigidly in the hand at a grasp offset drawn per grasp.
* **Habits** (:class:`Habits`, each switchable): cubes moved straight from a tower to the
  neighbouring one 10 cm away, lifted only 1.5-2.5 cm clear; regrasps (close, open, close
  again on the same cube); hesitations while holding; the hand, empty or holding a cube,
  passing 3 cm over the towers in its way; placements a few mm and up to 15 degrees off;
  a placement next to a tower nudging its top cube by a few mm.
* **Tracker** (:class:`TrackerNoise`): Gaussian jitter per axis on the hand and every cube,
  orientation jitter, single-frame outliers, dropped frames (gaps up to 0.1 s), any rate, and
  the held cube named or not (``held_known``).

:func:`random_demonstration` returns the recording and the skills performed, in the labels
of :meth:`batchlfd.demo.recognition.Episode.label`. Everything is deterministic for a seed.
Lengths in metres, times in seconds, arrays in the human side frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from batchlfd.demo.recording import Demonstration
from batchlfd.reference import HELD_NONE, HELD_UNKNOWN
from batchlfd.scene import TABLE, SideFrame, quat_mul

COLOURS = ("red", "green", "blue", "yellow", "orange", "purple", "cyan", "magenta", "white",
           "black")  # fmt: skip
EDGE_M = 0.05
GRID_M = 0.10  # tower spots: neighbouring towers' bases are 10 cm apart
GRID_X = (0.30, 0.40, 0.50, 0.60, 0.70)
GRID_Y = tuple(round(-0.35 + GRID_M * k, 2) for k in range(8))
HOME_M = (0.85, 0.0, 0.25)
FRAME = SideFrame("human", origin_m=(1.6, 0.3, 0.74), yaw_rad=math.radians(150.0))
TREMOR_M, TREMOR_HZ = 0.001, 9.0
UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Habits:
    """How the person moves (probabilities per move or grasp, ranges drawn uniformly)."""

    tower_to_tower: float = 0.5  # a move goes to the neighbouring tower when there is one
    regrasp: float = 0.25  # close, open, close again before lifting
    hesitate: float = 0.25  # a pause of 0.3-0.8 s while holding
    pass_over: bool = True  # straight over the towers in the way, 3 cm clear; else high
    place_err_m: float = 0.004  # placement error in x and y, up to
    place_yaw_deg: float = 15.0  # placement yaw error, up to
    speed_m_s: tuple[float, float] = (0.2, 1.5)  # peak hand speed
    nudge: float = 0.3  # a placement next to a tower nudges its top cube 2-4 mm


@dataclass(frozen=True)
class TrackerNoise:
    """What the tracker adds: jitter (std per axis), glitches, dropped frames."""

    jitter_mm: float = 0.0
    orientation_deg: float = 0.0
    outlier_rate: float = 0.0  # per frame and tracked body
    outlier_m: float = 0.05
    drop_rate_hz: float = 0.0  # gaps per second of recording
    max_gap_s: float = 0.1
    held_known: bool = True


@dataclass
class Performed:
    """A recording and the skills performed in it (``pick(red)``, ``stack(red, blue)``...)."""

    demo: Demonstration
    skills: list[str] = field(default_factory=list)


def random_demonstration(
    seed: int,
    cubes: int | tuple[int, int] = (3, 6),
    moves: int | tuple[int, int] = (2, 4),
    rate_hz: float = 60.0,
    habits: Habits = Habits(),
    noise: TrackerNoise = TrackerNoise(),
) -> Performed:
    """A person performing a random plan, as a tracker records it."""
    rng = np.random.default_rng(seed)
    n = _draw(rng, cubes)
    names = list(COLOURS[:n])
    rng.shuffle(names)
    towers = _random_towers(rng, names)
    person = _Person(rng, names, towers, rate_hz, habits)
    for _ in range(_draw(rng, moves)):
        person.move(*_random_move(rng, person.towers, habits))
    person.go(np.array(HOME_M), held=False)
    person.pause(0.3)
    return Performed(_record(rng, person, f"random-{seed}", rate_hz, noise), person.skills)


def _draw(rng: np.random.Generator, v: int | tuple[int, int]) -> int:
    return v if isinstance(v, int) else int(rng.integers(v[0], v[1] + 1))


def _random_towers(rng: np.random.Generator, names: list[str]) -> dict[tuple, list[str]]:
    spots = [(x, y) for x in GRID_X for y in GRID_Y]
    count = int(rng.integers(max(1, math.ceil(len(names) / 3)), len(names) + 1))
    chosen = [spots[i] for i in rng.choice(len(spots), count, replace=False)]
    towers: dict[tuple, list[str]] = {xy: [] for xy in chosen}
    for k, name in enumerate(names):
        xy = chosen[k] if k < count else chosen[int(rng.integers(count))]
        towers[xy].append(name)
    return towers


def _random_move(rng, towers: dict[tuple, list[str]], habits: Habits) -> tuple[tuple, tuple]:
    """(source spot, destination spot): the top cube of one tower onto another or a free spot."""
    src = list(towers)[int(rng.integers(len(towers)))]
    others = [xy for xy in towers if xy != src]
    near = [xy for xy in others if math.isclose(math.dist(xy, src), GRID_M, abs_tol=1e-6)]
    if near and rng.random() < habits.tower_to_tower:
        return src, near[int(rng.integers(len(near)))]
    free = [(x, y) for x in GRID_X for y in GRID_Y if (x, y) not in towers]
    if len(towers[src]) > 1 and (not others or rng.random() < 0.5):
        return src, free[int(rng.integers(len(free)))]
    if not others:
        return src, free[int(rng.integers(len(free)))]
    return src, others[int(rng.integers(len(others)))]


class _Person:
    """Moves a hand and the cubes it holds, frame by frame at the recording rate."""

    def __init__(self, rng, names: list[str], towers, rate_hz: float, habits: Habits) -> None:
        self.rng, self.names, self.rate, self.habits = rng, names, rate_hz, habits
        self.towers = towers
        self.idx = {c: i for i, c in enumerate(names)}
        n = len(names)
        self.pos = np.zeros((n, 3))
        self.yaw = rng.uniform(-0.2, 0.2, n)
        for xy, tower in towers.items():
            for level, c in enumerate(tower):
                self.pos[self.idx[c]] = (xy[0], xy[1], EDGE_M * (level + 0.5))
        self.hand = np.array(HOME_M)
        self.closed, self.held, self.offset = False, HELD_NONE, np.zeros(3)
        self.speed = rng.uniform(*habits.speed_m_s)
        self.frames: list[tuple] = []
        self.skills: list[str] = []
        self.pause(0.4)

    # --- recording -------------------------------------------------------------------

    def emit(self) -> None:
        if self.held >= 0:
            self.pos[self.held] = self.hand - self.offset
        self.frames.append((self.hand.copy(), self.closed, self.held, self.pos.copy(),
                            self.yaw.copy()))  # fmt: skip

    def pause(self, duration_s: float) -> None:
        for _ in range(max(1, round(duration_s * self.rate))):
            self.emit()

    def go(self, target: np.ndarray, held: bool, yaw_to: float | None = None) -> None:
        """A straight move with a cosine speed profile (peak ``self.speed``)."""
        a = self.hand.copy()
        length = float(np.linalg.norm(target - a))
        duration = max(0.12, math.pi * length / (2 * self.speed))
        k = max(1, round(duration * self.rate))
        yaw0 = float(self.yaw[self.held]) if held and self.held >= 0 else 0.0
        for j in range(1, k + 1):
            s = (1 - math.cos(math.pi * j / k)) / 2
            self.hand = a + s * (target - a)
            if yaw_to is not None and self.held >= 0:
                self.yaw[self.held] = yaw0 + s * (yaw_to - yaw0)
            self.emit()

    # --- geometry ------------------------------------------------------------------

    def top_z(self, xy, exclude: str | None = None) -> float:
        tower = [c for c in self.towers.get(xy, []) if c != exclude]
        return EDGE_M * len(tower)

    def highest_between(self, a_xy, b_xy, exclude: str | None) -> float:
        """The highest tower top (m) within a cube's reach of the segment a-b in xy."""
        a, b = np.asarray(a_xy), np.asarray(b_xy)
        high = 0.0
        for xy in self.towers:
            p = np.asarray(xy)
            d = b - a
            t = 0.0 if d @ d < 1e-12 else float(np.clip((p - a) @ d / (d @ d), 0, 1))
            if np.linalg.norm(a + t * d - p) < EDGE_M * 1.2:
                high = max(high, self.top_z(xy, exclude))
        return high

    def travel(self, target: np.ndarray, below_hand_m: float, exclude: str | None) -> None:
        """Up to a travel height, across, down: 3 cm over what is in the way (pass_over),
        or well above everything."""
        h = self.habits
        over = self.highest_between(self.hand[:2], target[:2], exclude)
        clearance = 0.03 if h.pass_over else self.rng.uniform(0.08, 0.15)
        z = max(over + clearance + below_hand_m, target[2], self.hand[2])
        held = self.held >= 0
        if z > self.hand[2] + 1e-4:
            self.go(np.array([*self.hand[:2], z]), held)
        self.go(np.array([*target[:2], z]), held)
        if z > target[2] + 1e-4:
            self.go(target, held)

    # --- one pick-and-place ----------------------------------------------------------

    def move(self, src: tuple, dst: tuple) -> None:
        rng, h = self.rng, self.habits
        tower = self.towers[src]
        cube = tower[-1]
        i = self.idx[cube]
        under = tower[-2] if len(tower) > 1 else TABLE
        onto = self.towers[dst][-1] if self.towers.get(dst) else TABLE
        self.skills.append(f"pick({cube})" if under == TABLE else f"unstack({cube}, {under})")
        self.skills.append(f"release({cube})" if onto == TABLE else f"stack({cube}, {onto})")
        # Approach from above, 3-6 cm over the cube, then down to the grasp point.
        grasp = self.pos[i] + np.array([*rng.uniform(-0.005, 0.005, 2), rng.uniform(0.0, 0.015)])
        self.travel(grasp + UP * rng.uniform(0.03, 0.06), 0.0, None)
        self.go(grasp, held=False)
        self.closed, self.held, self.offset = True, i, grasp - self.pos[i]
        self.pause(rng.uniform(0.1, 0.3))
        if rng.random() < h.regrasp:
            self.closed, self.held = False, HELD_NONE
            self.pause(rng.uniform(0.15, 0.4))
            self.closed, self.held = True, i
            self.pause(rng.uniform(0.1, 0.3))
        # Lift: just clear of both towers when moving to the neighbour, else 5-12 cm.
        tower.pop()
        neighbour = math.isclose(math.dist(src, dst), GRID_M, abs_tol=1e-6)
        dst_top = self.top_z(dst) if dst in self.towers else 0.0
        below = EDGE_M / 2 + self.offset[2]  # hand above the cube's bottom
        if neighbour:
            lift_to = max(self.top_z(src), dst_top) + rng.uniform(0.015, 0.025)
        else:
            lift_to = self.top_z(src) + rng.uniform(0.05, 0.12)
        self.go(np.array([*self.hand[:2], lift_to + below]), held=True)
        # Across, perhaps with a hesitation, to just above the destination.
        err = rng.uniform(-h.place_err_m, h.place_err_m, 2)
        yaw_to = float(self.yaw[i] + math.radians(rng.uniform(-h.place_yaw_deg, h.place_yaw_deg)))
        above = np.array([dst[0] + err[0], dst[1] + err[1], dst_top + rng.uniform(0.0, 0.003)])
        target = above + UP * below
        if rng.random() < h.hesitate:
            mid = (self.hand + np.array([*target[:2], self.hand[2]])) / 2
            self.go(mid, held=True)
            self.pause(rng.uniform(0.3, 0.8))
        if neighbour:
            self.go(np.array([*target[:2], self.hand[2]]), held=True, yaw_to=yaw_to)
            self.go(target, held=True)
        else:
            self.yaw[i] = yaw_to
            self.travel(target, below, cube)
        # Let go: the cube settles onto its support; a neighbour's top may be nudged.
        self.closed, self.held = False, HELD_NONE
        self.towers.setdefault(dst, []).append(cube)
        if not tower:
            del self.towers[src]
        self.settle(i, dst_top, dst)
        self.pause(self.rng.uniform(0.1, 0.3))
        self.go(self.hand + UP * rng.uniform(0.12, 0.2), held=False)

    def settle(self, i: int, support_top: float, dst: tuple) -> None:
        """The released cube drops onto its support over 50 ms; maybe nudges a neighbour."""
        z0, z1 = self.pos[i, 2], support_top + EDGE_M / 2
        nudged = None
        if self.rng.random() < self.habits.nudge:
            near = [xy for xy in self.towers if xy != dst and math.dist(xy, dst) <= GRID_M + 1e-6]
            if near:
                top = self.towers[near[int(self.rng.integers(len(near)))]][-1]
                ang = self.rng.uniform(0, 2 * math.pi)
                push = self.rng.uniform(0.002, 0.004) * np.array([math.cos(ang), math.sin(ang), 0])
                nudged = (self.idx[top], self.pos[self.idx[top]].copy(), push)
        k = max(1, round(0.05 * self.rate))
        for j in range(1, k + 1):
            self.pos[i, 2] = z0 + (z1 - z0) * j / k
            if nudged is not None:
                c, p0, push = nudged
                self.pos[c] = p0 + push * j / k
            self.emit()


def _record(rng, person: _Person, name: str, rate_hz: float, noise: TrackerNoise) -> Demonstration:
    hand = np.array([f[0] for f in person.frames])
    closed = np.array([f[1] for f in person.frames], bool)
    held = np.array([f[2] for f in person.frames], np.int32)
    pos = np.array([f[3] for f in person.frames])
    yaw = np.array([f[4] for f in person.frames])
    count = len(hand)
    t = np.arange(count) / rate_hz
    # The hand's tremor, then the tracker's jitter, glitches and dropped frames.
    phase = rng.uniform(0, 2 * math.pi, 3)
    hand = hand + TREMOR_M * np.sin(2 * math.pi * TREMOR_HZ * t[:, None] + phase)
    sigma = noise.jitter_mm / 1000.0
    hand = hand + rng.normal(0.0, sigma, hand.shape)
    pos = pos + rng.normal(0.0, sigma, pos.shape)
    quat = yaw_quat_array(yaw)
    if noise.orientation_deg > 0:
        quat = quat_mul(_small_rotations(rng, quat.shape[:-1], noise.orientation_deg), quat)
    if noise.outlier_rate > 0:
        for arr in (hand[:, None, :], pos):
            hit = rng.random(arr.shape[:-1]) < noise.outlier_rate
            dirs = rng.normal(size=(*arr.shape[:-1], 3))
            dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
            arr += np.where(hit[..., None], noise.outlier_m * dirs, 0.0)
    keep = np.ones(count, bool)
    if noise.drop_rate_hz > 0:
        for _ in range(rng.poisson(noise.drop_rate_hz * count / rate_hz)):
            f = int(rng.integers(1, count - 1))
            keep[f : f + max(1, int(rng.uniform(0, noise.max_gap_s) * rate_hz))] = False
        keep[[0, -1]] = True
    if not noise.held_known:
        held = np.full(count, HELD_UNKNOWN, np.int32)
    return Demonstration(
        path=name,
        rate_hz=float(rate_hz),
        side="human",
        frame=FRAME,
        cube_names=tuple(person.names),
        edges_m=np.full(len(person.names), EDGE_M),
        t_s=t[keep],
        hand_pos_m=hand[keep],
        hand_closed=closed[keep],
        held=held[keep],
        cube_pos_m=pos[keep],
        cube_quat_xyzw=quat[keep],
        meta={"generator": "batchlfd demonstrator", "skills": list(person.skills)},
    )


def yaw_quat_array(yaw: np.ndarray) -> np.ndarray:
    """(..., ) yaw angles -> (..., 4) quaternions (x, y, z, w)."""
    z = np.zeros_like(yaw)
    return np.stack([z, z, np.sin(yaw / 2), np.cos(yaw / 2)], axis=-1)


def _small_rotations(rng, shape, std_deg: float) -> np.ndarray:
    """Random rotations whose rotation vector has ``std_deg`` per axis."""
    v = rng.normal(0.0, math.radians(std_deg), (*shape, 3))
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    axis = v / np.maximum(angle, 1e-12)
    return np.concatenate([axis * np.sin(angle / 2), np.cos(angle / 2)], axis=-1)


