"""A keyboard demonstration recorder for the human side: the hand moves over the table, a
grab descends onto the nearest cube within reach, closes and lifts it; a release lowers the
cube onto what is below (another cube or the table), opens and rises. Frames at 30 Hz.

A start given by poses may tilt cubes (a scene as observed): a grabbed cube is stood upright
in the hand as it closes, and a tilted cube that leaned on it falls flat where it stands.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from batchlfd.demo.recording import Demonstration
from batchlfd.reference import HELD_NONE
from batchlfd.scene import Scenario, leaning_on, upright

RATE_HZ = 30.0
STEP_M = 0.025  # one key press moves the hand this far
REACH_M = 0.06  # grab: a cube whose centre is this close in xy (the grasp radius)
MOVE_FRAMES = 3  # frames per key press move
VERTICAL_FRAMES = 6  # frames to descend or rise
PAUSE_FRAMES = 6  # frames of stillness after closing or opening (> the 0.1 s debounce)
CLEARANCE_M = 0.15  # the hand hovers this far above the highest other cube top


class Recorder:
    """Hand and cube poses in the human side's frame; ``frames`` grows with every action."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.names = scenario.cube_names
        self.edges_m = scenario.edges_m
        self.reset()

    def reset(self) -> None:
        self.started_unix_s = round(time.time(), 3)
        self.cube_pos_m = self.scenario.human_start.positions(self.names).copy()
        self.cube_quat_xyzw = self.scenario.human_start.quats(self.names).copy()
        self.held = HELD_NONE
        self.hand_pos_m = np.array([0.3, 0.0, self.hover_z()])
        self.frames: list[tuple[np.ndarray, bool, int, np.ndarray, np.ndarray]] = []
        self._hold(PAUSE_FRAMES)

    @property
    def closed(self) -> bool:
        return self.held != HELD_NONE

    def hover_z(self) -> float:
        others = [i for i in range(len(self.names)) if i != self.held]
        top = max((self.cube_pos_m[i, 2] + self.edges_m[i] / 2 for i in others), default=0.0)
        return max(0.2, float(top) + CLEARANCE_M)

    def _record(self) -> None:
        self.frames.append((self.hand_pos_m.copy(), self.closed, self.held, self.cube_pos_m.copy(),
                            self.cube_quat_xyzw.copy()))  # fmt: skip

    def _hold(self, n: int) -> None:
        for _ in range(n):
            self._record()

    def _move_to(self, target_m: np.ndarray, n: int) -> None:
        start = self.hand_pos_m.copy()
        for k in range(1, n + 1):
            self.hand_pos_m = start + (target_m - start) * k / n
            if self.held != HELD_NONE:
                self.cube_pos_m[self.held] = self.hand_pos_m
            self._record()

    def move(self, dx_m: float, dy_m: float) -> None:
        x0, x1, y0, y1 = self.scenario.sides["human"].area_m
        target = self.hand_pos_m.copy()
        target[0] = np.clip(target[0] + dx_m, x0 - 0.1, x1 + 0.1)
        target[1] = np.clip(target[1] + dy_m, y0 - 0.1, y1 + 0.1)
        target[2] = self.hover_z()
        self._move_to(target, MOVE_FRAMES)

    def nearest_cube(self) -> int | None:
        """The top cube among those within reach of the hand in xy, or None."""
        d = np.linalg.norm(self.cube_pos_m[:, :2] - self.hand_pos_m[:2], axis=1)
        near = np.flatnonzero(d < REACH_M)
        if near.size == 0:
            return None
        return int(near[np.argmax(self.cube_pos_m[near, 2])])

    def support_under(self, i: int) -> tuple[np.ndarray, float]:
        """Where cube ``i`` comes to rest: (xy, centre z), on the highest cube it overlaps or the table."""
        xy = self.cube_pos_m[i, :2].copy()
        best_top, best_xy = 0.0, xy
        for j in range(len(self.names)):
            if j == i:
                continue
            if np.all(
                np.abs(self.cube_pos_m[j, :2] - xy) < (self.edges_m[i] + self.edges_m[j]) / 2
            ):
                top = self.cube_pos_m[j, 2] + self.edges_m[j] / 2
                if top > best_top:
                    best_top, best_xy = float(top), self.cube_pos_m[j, :2].copy()
        return best_xy, best_top + self.edges_m[i] / 2

    def grab_or_release(self) -> str:
        """Grab the nearest cube, or release the held one; returns what happened, in words."""
        if self.held == HELD_NONE:
            i = self.nearest_cube()
            if i is None:
                return "no cube within reach of the hand"
            self._move_to(self.cube_pos_m[i].copy(), VERTICAL_FRAMES)
            self.held = i
            self._hold(PAUSE_FRAMES)
            half = self.edges_m / 2
            for j in leaning_on(self.cube_pos_m, self.cube_quat_xyzw, half, i):
                self.cube_pos_m[j, 2] = half[j]  # its prop taken away, it falls flat
                self.cube_quat_xyzw[j] = upright(self.cube_quat_xyzw[j])
            self.cube_quat_xyzw[i] = upright(self.cube_quat_xyzw[i])
            self._move_to(np.array([*self.hand_pos_m[:2], self.hover_z()]), VERTICAL_FRAMES)
            self._hold(PAUSE_FRAMES)
            return f"grabbed {self.names[i]}"
        i = self.held
        xy, z = self.support_under(i)
        self._move_to(np.array([*xy, z]), VERTICAL_FRAMES)
        self.held = HELD_NONE
        self._hold(PAUSE_FRAMES)
        self._move_to(np.array([*self.hand_pos_m[:2], self.hover_z()]), VERTICAL_FRAMES)
        self._hold(PAUSE_FRAMES)
        return f"released {self.names[i]}"

    def demonstration(self, path: str | Path) -> Demonstration:
        n = len(self.frames)
        hand, closed, held, cubes, quats = zip(*self.frames, strict=True)
        return Demonstration(
            path=str(path),
            rate_hz=RATE_HZ,
            side="human",
            frame=self.scenario.sides["human"],
            cube_names=self.names,
            edges_m=self.edges_m.copy(),
            t_s=np.arange(n) / RATE_HZ,
            hand_pos_m=np.array(hand),
            hand_closed=np.array(closed, bool),
            held=np.array(held, np.int32),
            cube_pos_m=np.array(cubes),
            cube_quat_xyzw=np.array(quats),
            meta={"scenario": self.scenario.name, "generator": "batchlfd tui",
                  "start_unix_s": self.started_unix_s},
        )


def next_recording_path(directory: str | Path = ".") -> Path:
    n = 1
    while (Path(directory) / f"recorded-{n}.jsonl").exists():
        n += 1
    return Path(directory) / f"recorded-{n}.jsonl"
