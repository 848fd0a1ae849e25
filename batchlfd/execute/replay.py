"""What did the arm do? Pose replays of chosen rollouts, recorded while a batch runs.

A :class:`PoseRecorder` keeps, for every world, the cube and gripper poses of its current
rollout at every `every_frames` control frames (20 ms each by default), counted from that
rollout's start, so that a replay's sample times do not depend on when its world began it.
When a rollout stops its poses are kept if it is one the run was asked for (failed ones by
default, up to a limit) and dropped otherwise, so memory holds one rollout per world at a
time.

A kept replay is written as a recording in our own format (``batchlfd.demo.recording``,
side ``robot``, the simulation's frame), with the rollout's goal, mode, outcome and events in
its header under ``"replay"``: the TUI plays it in the Demonstration tab's views, and
``batchlfd export`` turns it into a ROS 2 bag like any other recording.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from batchlfd.errors import BatchLfdError, UsageError

# Poses buffered for replays must fit in this; a bigger batch needs coarser frames.
MAX_BUFFER_BYTES = 2 << 30


@dataclass(frozen=True)
class ReplayChoice:
    """Which rollouts to keep: ``failed`` (the default), ``all``, or rollout numbers; at
    most `limit` per goal and mode (named rollouts are always kept)."""

    which: str = "failed"
    rollouts: frozenset[int] = frozenset()
    limit: int = 20

    @classmethod
    def parse(cls, text: str, limit: int = 20) -> ReplayChoice:
        """``failed``, ``all`` or comma-separated rollout numbers (``3,17``)."""
        text = text.strip()
        if text in ("failed", "all"):
            return cls(text, frozenset(), limit)
        try:
            ids = frozenset(int(t) for t in text.split(",") if t.strip())
        except ValueError:
            raise UsageError(
                f"--replay {text!r}: expected failed, all, or rollout numbers like 3,17"
            ) from None
        if not ids or min(ids) < 0:
            raise UsageError(f"--replay {text!r}: rollout numbers must be 0 or more")
        return cls("rollouts", ids, limit)

    def wants(self, log, kept: int) -> bool:
        if self.which == "rollouts":
            return log.world in self.rollouts
        if kept >= self.limit:
            return False
        return self.which == "all" or not log.success


@dataclass
class Replay:
    """One rollout's poses: ``t_s`` (F,) from its start, ``cube_pos_m`` (F, n, 3),
    ``cube_quat_xyzw`` (F, n, 4), ``hand_pos_m`` (F, 3), ``hand_closed`` (F,), ``held``
    (F,) (cube index or -1), and its log."""

    rollout: int
    t_s: np.ndarray
    cube_pos_m: np.ndarray
    cube_quat_xyzw: np.ndarray
    hand_pos_m: np.ndarray
    hand_closed: np.ndarray
    held: np.ndarray
    log: object


class PoseRecorder:
    """Pose buffers of the rollouts `world_count` worlds run, frame by frame (see module);
    `frame_steps` is the physics steps of a control frame. Worlds that began their rollouts
    on different frames fall due on different frames, so with `every_frames` above 1 and
    refills the executor may observe on more frames than one in `every_frames`."""

    def __init__(
        self,
        world_count: int,
        cube_count: int,
        dt_s: float,
        every_frames: int,
        choice: ReplayChoice,
        *,
        frame_steps: int,
    ) -> None:
        if every_frames < 1 or frame_steps < 1:
            raise ValueError(
                f"every_frames and frame_steps must be at least 1, got {every_frames}, {frame_steps}"
            )
        self.world_count, self.cube_count = world_count, cube_count
        self.dt_s = dt_s
        self.every_frames = every_frames
        self.every_steps = every_frames * frame_steps  # physics steps between kept frames
        self.choice = choice
        self.kept: list[Replay] = []
        self._rollout = np.full(world_count, -1, np.int64)
        self._born = np.zeros(world_count, np.int64)
        self._count = np.zeros(world_count, np.int64)
        self._cap = 0
        self._grow(64)

    def _grow(self, cap: int) -> None:
        w, n = self.world_count, self.cube_count
        frame_bytes = w * (n * 7 + 5) * 4
        if frame_bytes * cap > MAX_BUFFER_BYTES:
            raise BatchLfdError(
                f"replay recording: {w} worlds need more than {MAX_BUFFER_BYTES >> 30} GiB of pose "
                f"buffers at {cap} frames a rollout; record coarser frames (--replay-every-ms) "
                "or simulate fewer worlds at once (--batch)"
            )
        old = getattr(self, "_pos", None)
        new = {
            "_t": np.zeros((w, cap), np.int64),
            "_pos": np.zeros((w, cap, n, 3), np.float32),
            "_quat": np.zeros((w, cap, n, 4), np.float32),
            "_hand": np.zeros((w, cap, 3), np.float32),
            "_closed": np.zeros((w, cap), bool),
            "_held": np.zeros((w, cap), np.int32),
        }
        for name, arr in new.items():
            if old is not None:
                arr[:, : self._cap] = getattr(self, name)
            setattr(self, name, arr)
        self._cap = cap

    def start(self, worlds: np.ndarray, rollouts: np.ndarray, step_count: int) -> None:
        """Worlds `worlds` begin rollouts `rollouts` at `step_count`: their buffers restart."""
        worlds = np.asarray(worlds, np.int64)
        self._rollout[worlds] = rollouts
        self._born[worlds] = step_count
        self._count[worlds] = 0

    def due(self, active: np.ndarray, step_count: int) -> np.ndarray:
        """The active worlds (indices) whose rollout keeps the frame at `step_count`: a
        whole number of `every_frames` frames from its start."""
        return np.flatnonzero(active & ((step_count - self._born) % self.every_steps == 0))

    def frame(self, obs, active: np.ndarray, step_count: int) -> None:
        """One frame of the active worlds due at `step_count` (`obs`, a true observation)."""
        rows = self.due(active, step_count)
        if not len(rows):
            return
        if self._count[rows].max() >= self._cap:
            self._grow(2 * self._cap)
        k = self._count[rows]
        self._t[rows, k] = step_count - self._born[rows]
        self._pos[rows, k] = obs.cube_pos_m[rows]
        self._quat[rows, k] = obs.cube_quat_xyzw[rows]
        self._hand[rows, k] = obs.hand_pos_m[rows]
        self._closed[rows, k] = obs.hand_closed[rows]
        self._held[rows, k] = obs.held[rows]
        self._count[rows] += 1

    def stop(self, w: int, log) -> None:
        """World `w`'s rollout stopped with `log`: keep its poses if it was asked for."""
        if not self.choice.wants(log, len(self.kept)):
            return
        k = int(self._count[w])
        self.kept.append(
            Replay(
                rollout=log.world,
                t_s=self._t[w, :k] * self.dt_s,
                cube_pos_m=self._pos[w, :k].astype(np.float64),
                cube_quat_xyzw=self._quat[w, :k].astype(np.float64),
                hand_pos_m=self._hand[w, :k].astype(np.float64),
                hand_closed=self._closed[w, :k].copy(),
                held=self._held[w, :k].copy(),
                log=log,
            )
        )


def replay_name(goal: str, mode: str, rollout: int) -> str:
    return f"{goal}-{mode}-{rollout}.jsonl"


def save_replay(
    replay: Replay,
    path: str | Path,
    cube_names: Sequence[str],
    edges_m: Sequence[float],
    about: dict,
) -> None:
    """Write `replay` as a recording (side ``robot``, identity frame) whose header holds
    ``"replay": {**about, "rollout", "outcome", "events"}``."""
    from batchlfd.demo.recording import Demonstration, save_demonstration
    from batchlfd.reference import HELD_NONE
    from batchlfd.scene import SideFrame

    if len(replay.t_s) == 0:
        return
    held = np.where(replay.held >= 0, replay.held, HELD_NONE).astype(np.int32)
    rate = 1.0 / float(np.median(np.diff(replay.t_s))) if len(replay.t_s) > 1 else 50.0
    log = replay.log
    demo = Demonstration(
        path=str(path),
        rate_hz=round(rate, 6),
        side="robot",
        frame=SideFrame("robot", (0.0, 0.0, 0.0), 0.0),
        cube_names=tuple(cube_names),
        edges_m=np.asarray(edges_m, float),
        t_s=replay.t_s,
        hand_pos_m=replay.hand_pos_m,
        hand_closed=replay.hand_closed,
        held=held,
        cube_pos_m=replay.cube_pos_m,
        cube_quat_xyzw=replay.cube_quat_xyzw,
        meta={
            "replay": {
                **about,
                "rollout": log.world,
                "outcome": log.outcome,
                "events": log.events,
            }
        },
    )
    save_demonstration(demo, path, digits=4)


def write_replays(
    result, directory: Path, base: Path, goal: str, mode: str, scenario, about: dict
) -> list[Path]:
    """Write the replays a mode's result kept (``ModeResult.replays``) into `directory`,
    and give each rollout's log its path relative to `base` (the results file's folder)."""
    from batchlfd.robots import load_robot

    directory.mkdir(parents=True, exist_ok=True)
    robot = load_robot(scenario.robot.description).name
    paths = []
    for replay in result.replays:
        path = directory / replay_name(goal, mode, replay.rollout)
        save_replay(replay, path, scenario.cube_names, scenario.edges_m,
                    {"scenario": scenario.name, "robot": robot, "goal": goal, "mode": mode,
                     **about})  # fmt: skip
        replay.log.replay = os.path.relpath(path, base)
        paths.append(path)
    result.replays = []  # written: the poses need not stay in memory
    return paths
