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
  towards ``yaw_to`` with a slight wobble;
* a cube that starts tilted (a scene as observed, a cube leaning on others) keeps its tilt
  until taken; :meth:`Recorder.straighten` then turns it upright in the hand over the lift.

Which way the hand goes among the towers is :mod:`batchlfd.demo.synth_paths`. Lengths in
metres, times in seconds, angles in radians.
"""

from __future__ import annotations

import math

import numpy as np

from batchlfd.reference import HELD_NONE
from batchlfd.scene import TABLE, Scenario, quat_matrix, quat_mul, yaw_quat

UPRIGHT = np.array([0.0, 0.0, 0.0, 1.0])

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


def slerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Unit quaternions (len(s), 4) from ``q0`` (s = 0) to ``q1`` (s = 1) along the shorter arc."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    dot = float(q0 @ q1)
    if dot < 0.0:
        q1, dot = -q1, -dot
    theta = math.acos(min(dot, 1.0))
    s = np.asarray(s, float)[:, None]
    if theta < 1e-9:
        return np.repeat(q0[None], len(s), axis=0)
    return (np.sin((1 - s) * theta) * q0 + np.sin(s * theta) * q1) / math.sin(theta)


def seg_closest(p, a, b):
    """Closest point to p on segment a-b (any dimension)."""
    d = b - a
    L = float(d @ d)
    t = 0.0 if L < 1e-12 else float(np.clip((p - a) @ d / L, 0.0, 1.0))
    return a + t * d


class Recorder:
    """Moves the hand and cubes frame by frame (noise-free) and keeps every frame.

    ``pos`` is (cube_count, 3), ``yaw`` (cube_count,), ``hand`` (3,): the scene now, after the
    last frame; ``tilt`` (cube_count, 4) is each cube's orientation after its yaw (upright:
    no rotation; a cube's quaternion is ``yaw_quat(yaw) * tilt``); ``support`` maps a cube to
    the cube it rests on, ``"table"`` or ``"hand"``; ``held`` is the held cube's index or
    ``HELD_NONE``; ``offset`` is hand - held cube centre.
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
        quats = start.quats(self.names)
        self.tilt = np.array([quat_mul(yaw_quat(-y), q) if q[0] or q[1] else UPRIGHT
                              for y, q in zip(self.yaw, quats, strict=True)])  # fmt: skip
        self._straighten: tuple[int, np.ndarray, int, int] | None = None
        self.support = {p.cube: p.on for p in start.placements}
        self.hand = np.array(REST_HAND_M, dtype=float)
        self.held = HELD_NONE
        self.offset = np.zeros(3)
        self._hand: list[np.ndarray] = []
        self._pos: list[np.ndarray] = []
        self._yaw: list[np.ndarray] = []
        self._tilt: list[np.ndarray] = []
        self._held: list[np.ndarray] = []
        self.frames = 0

    # Recording primitives.
    def emit(self, hand: np.ndarray, yaw_held: np.ndarray | None = None) -> None:
        """Append frames with the hand at ``hand`` (k, 3), the held cube (if any) with it."""
        k = hand.shape[0]
        pos = np.repeat(self.pos[None], k, axis=0)
        yaw = np.repeat(self.yaw[None], k, axis=0)
        tilt = np.repeat(self.tilt[None], k, axis=0)
        if self.held >= 0:
            pos[:, self.held] = hand - self.offset
            if yaw_held is not None:
                yaw[:, self.held] = yaw_held
        if self._straighten is not None:
            i, q0, total, done = self._straighten
            s = smoothstep5(np.minimum(np.arange(done + 1, done + k + 1) / total, 1.0))
            tilt[:, i] = slerp(q0, UPRIGHT, s)
            self.tilt[i] = tilt[-1, i]
            self._straighten = None if done + k >= total else (i, q0, total, done + k)
        self._hand.append(hand)
        self._pos.append(pos)
        self._yaw.append(yaw)
        self._tilt.append(tilt)
        self._held.append(np.full(k, self.held, np.int32))
        self.frames += k
        self.hand = hand[-1].copy()
        if self.held >= 0:
            self.pos[self.held] = pos[-1, self.held]
            self.yaw[self.held] = yaw[-1, self.held]

    def straighten(self, i: int, duration_s: float) -> None:
        """Turn cube ``i`` upright (its yaw kept) over the next ``duration_s`` of frames:
        the person straightens a tilted cube in the hand."""
        if not np.allclose(np.abs(self.tilt[i]), UPRIGHT, atol=1e-9):
            self._straighten = (i, self.tilt[i].copy(), self.n_frames(duration_s), 0)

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
        turn = np.zeros((*yaw.shape, 4))
        turn[..., 2] = np.sin(yaw / 2)
        turn[..., 3] = np.cos(yaw / 2)
        tilt = np.concatenate(self._tilt)
        quat = np.where(np.all(tilt == UPRIGHT, axis=-1, keepdims=True), turn, quat_mul(turn, tilt))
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
        return float(self.pos[i, 2] + self.half_height(i))

    def half_height(self, i: int) -> float:
        """Half the height of cube ``i`` as it stands (more than half its edge when tilted)."""
        return float(self.half[i] * np.abs(quat_matrix(self.tilt[i])[2]).sum())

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
