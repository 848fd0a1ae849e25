"""How the synthetic person's hand moves, and the frames it leaves behind.

:class:`Recorder` holds the noise-free scene on the human side (hand, cube positions and
yaws, what rests on what, which cube is held) and appends one frame per ``1 / rate_hz`` as the
hand moves:

* :meth:`Recorder.hold` keeps the hand still, optionally with a small tremor (6-10 Hz,
  ``TREMOR_M`` amplitude, fading in and out);
* :meth:`Recorder.move` is a minimum-jerk (5th-order smoothstep) move along the quadratic
  curve hand -> control -> target, 0.5-1.2 s by its length (-5 % to +8 %, or longer where
  asked), that can pause half way (a hesitation of 0.4-0.8 s with the tremor);
* a held cube moves rigidly with the hand (cube = hand - grasp offset), its yaw turning
  towards ``yaw_to`` with a slight wobble.

Which way the hand goes among the towers is :mod:`batchlfd.demo.synth_paths`. Lengths in
metres, times in seconds, angles in radians.
"""

from __future__ import annotations

import math

import numpy as np

from batchlfd.reference import HELD_NONE
from batchlfd.scene import TABLE, Scenario

REST_HAND_M = (0.88, 0.0, 0.20)  # where the person's hand rests (near the operator)
MOVE_S = (0.5, 1.2)
HESITATE_S = (0.4, 0.8)
TREMOR_M = 0.0015


def smoothstep5(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk progress 0 -> 1 for ``tau`` in [0, 1]."""
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def bezier(a: np.ndarray, c: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points of the quadratic curve a -> c -> b at parameters ``s`` (shape (n,)), (n, dim)."""
    s = s[:, None]
    return (1 - s) ** 2 * a + 2 * s * (1 - s) * c + s**2 * b


def control_through(a: np.ndarray, m: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The control point of the quadratic curve a -> b that passes through m at s = 0.5."""
    return 2.0 * m - (a + b) / 2.0


def seg_closest(p, a, b):
    """Closest point to p on segment a-b (any dimension)."""
    d = b - a
    L = float(d @ d)
    t = 0.0 if L < 1e-12 else float(np.clip((p - a) @ d / L, 0.0, 1.0))
    return a + t * d


class Recorder:
    """Moves the hand and cubes frame by frame (noise-free) and keeps every frame.

    ``pos`` is (cube_count, 3), ``yaw`` (cube_count,), ``hand`` (3,): the scene now, after the
    last frame; ``support`` maps a cube to the cube it rests on, ``"table"`` or ``"hand"``;
    ``held`` is the held cube's index or ``HELD_NONE``; ``offset`` is hand - held cube centre.
    """

    def __init__(self, scenario: Scenario, rate_hz: float, rng: np.random.Generator) -> None:
        self.scenario = scenario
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

    # Recording primitives.
    def emit(self, hand: np.ndarray, yaw_held: np.ndarray | None = None) -> None:
        """Append frames with the hand at ``hand`` (k, 3), the held cube (if any) with it."""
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
        self.emit(hand)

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
        dense = bezier(a, c, b, np.linspace(0.0, 1.0, 65))
        length = float(np.linalg.norm(np.diff(dense, axis=0), axis=1).sum())
        duration = float(np.clip(0.5 + 1.8 * length, *MOVE_S)) * self.rng.uniform(0.95, 1.08)
        duration = max(duration, min_s)
        yaw0 = float(self.yaw[self.held]) if self.held >= 0 else 0.0

        def part(s0: float, s1: float, dur: float) -> None:
            k = self.n_frames(dur)
            tau = np.arange(1, k + 1) / k
            s = s0 + (s1 - s0) * smoothstep5(tau)
            hand = bezier(a, c, b, s)
            yaw = None
            if self.held >= 0 and yaw_to is not None:
                wobble = math.radians(0.4) * np.sin(np.pi * s) * np.sin(2 * np.pi * 1.7 * s)
                yaw = yaw0 + (yaw_to - yaw0) * s + wobble
            self.emit(hand, yaw)

        if hesitate:
            part(0.0, 0.5, 0.6 * duration)
            self.hold(self.rng.uniform(*HESITATE_S), tremor=True)
            part(0.5, 1.0, 0.6 * duration)
        else:
            part(0.0, 1.0, duration)

    def arrays(self) -> dict[str, np.ndarray]:
        """Every frame so far: ``hand`` (frame_count, 3), ``pos`` (frame_count, cube_count, 3),
        ``quat`` (frame_count, cube_count, 4) xyzw, ``held`` and ``closed`` (frame_count,)."""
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
