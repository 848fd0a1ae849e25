"""Which pose replay does a world have, what happened when, and which event is the one of a
frame? No widgets: the replay view asks these.

A replay is a recording (``batchlfd.demo.recording``, side ``robot``) whose header holds
``"replay": {"goal", "mode", "rollout", "outcome", "events"}``; every event's ``t_s`` is
seconds since the rollout's start, the clock of the frames' ``t_s`` (see
``batchlfd.execute.replay``). A results file names a world's replay by a path relative to
its own directory (the world's ``"replay"`` key).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from batchlfd.demo.recording import Demonstration, load_demonstration
from batchlfd.errors import BatchLfdError
from batchlfd.report import event_line

KINDS = ("plan", "check", "action", "perturbation", "stop")


class ReplayError(BatchLfdError):
    """A replay cannot be shown: the file is missing, not a recording, or not a replay."""


@dataclass(frozen=True)
class RolloutReplay:
    """A loaded replay: the poses (``demo``) and the rollout's ``events`` with their times
    ``event_t_s`` (event_count,), seconds since the rollout's start."""

    demo: Demonstration
    goal: str
    mode: str
    rollout: object
    outcome: str
    events: tuple[dict, ...]
    event_t_s: np.ndarray
    robot: str = ""  # the robot that ran (empty in replays written before robots were named)

    @property
    def title(self) -> str:
        return f"{self.goal} {self.mode} rollout {self.rollout}"

    def event_frame(self, index: int) -> int:
        """The first frame at or after event ``index`` (the last frame for a later one)."""
        frame = int(np.searchsorted(self.demo.t_s, self.event_t_s[index] - 1e-9, side="left"))
        return min(frame, self.demo.frame_count - 1)

    def event_at(self, frame: int) -> int:
        """The most recent event at ``frame`` (the last one at or before its time; -1 for
        none yet). The last frame has every event: those logged after the last recorded
        frame, the stop among them, belong to it."""
        if frame >= self.demo.frame_count - 1:
            return len(self.events) - 1
        t_s = float(self.demo.t_s[frame])
        return int(np.searchsorted(self.event_t_s, t_s + 1e-9, side="right")) - 1


def stands_out(ev: dict) -> bool:
    """Perturbations and failed checks: what the view marks loudest."""
    return ev.get("kind") == "perturbation" or (ev.get("kind") == "check" and ev.get("ok") is False)


def load_replay(path: str | Path) -> RolloutReplay:
    """Read a replay; raises ReplayError, one line naming the file, for a missing or
    malformed one."""
    try:
        demo = load_demonstration(path)
    except BatchLfdError as exc:
        raise ReplayError(f"replay {exc}") from None
    meta = demo.meta.get("replay")
    if not isinstance(meta, dict):
        raise ReplayError(f'replay {path}: not a replay (no "replay" object in its header)')
    events = meta.get("events")
    if not isinstance(events, list):
        raise ReplayError(f"replay {path}: replay.events: expected a list")
    times: list[float] = []
    for i, ev in enumerate(events):
        at = f"replay {path}: replay.events[{i}]"
        if not isinstance(ev, dict) or ev.get("kind") not in KINDS:
            raise ReplayError(f"{at}: expected an event with kind one of {', '.join(KINDS)}")
        t = ev.get("t_s")
        if not isinstance(t, int | float) or isinstance(t, bool) or not np.isfinite(t):
            raise ReplayError(f"{at}.t_s: expected seconds since the rollout's start")
        if times and t < times[-1]:
            raise ReplayError(f"{at}.t_s: {t} is before the event above ({times[-1]})")
        try:
            event_line(ev)
        except (KeyError, TypeError, ValueError) as exc:
            raise ReplayError(f"{at}: cannot be shown ({type(exc).__name__}: {exc})") from None
        times.append(float(t))
    return RolloutReplay(
        demo=demo,
        goal=str(meta.get("goal", "?")),
        mode=str(meta.get("mode", "?")),
        rollout=meta.get("rollout", "?"),
        outcome=str(meta.get("outcome", "?")),
        events=tuple(events),
        event_t_s=np.asarray(times, float),
        robot=str(meta.get("robot", "")),
    )


def world_replay_path(world: dict, results_path: str | Path | None) -> Path | None:
    """The replay file a results file's world names (None: it has none), relative to the
    results file's directory (the working directory for results not saved to a file)."""
    rel = world.get("replay")
    if rel is None:
        return None
    if not isinstance(rel, str) or not rel.strip():
        raise ReplayError(f'world {world.get("world", "?")}: "replay": expected a file path')
    base = Path(results_path).parent if results_path else Path()
    return base / rel
