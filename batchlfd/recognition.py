"""What did the human do? The thesis's state machine (Fig. 1) over predicate tables.

The conditions of Fig. 1 are read from the predicate tables of every frame (one kernel
launch for the whole recording):

* HandEmpty: no cube is grasped (``gripper_empty``);
* ObjectAbove(c): the held cube is directly above another cube;
* ObjectInTouch(c): the held cube touches another cube or the table.

States and transitions::

    IDLE --grasp c--> TAKING (Unstack if c rests on a cube, Pick if on the table)
    TAKING --c lifted clear (touches nothing, above nothing)--> HOLDING   [episode ends]
    HOLDING --release c--> PLACING (Stack if c rests on a cube, Release if on the table)
    PLACING --hand open and away from c--> IDLE                           [episode ends]

Every condition is debounced: it must hold for ``Thresholds.debounce_s`` before the machine
acts on it, and the change is dated at its first frame, so tracking jitter neither splits nor
invents skills. A grasp let go before the cube was lifted clear, or a cube released in mid-air,
is reported as an unrecognised stretch, not guessed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from batchlfd.config import DEFAULT_THRESHOLDS, Thresholds
from batchlfd.recording import Demonstration
from batchlfd.scene import TABLE
from batchlfd.symbols import PredicateTables


class Skill(IntEnum):
    NONE = 0
    PICK = 1
    RELEASE = 2
    STACK = 3
    UNSTACK = 4


SKILL_NAMES = {
    Skill.PICK: "pick",
    Skill.RELEASE: "release",
    Skill.STACK: "stack",
    Skill.UNSTACK: "unstack",
}


class Phase(IntEnum):
    """The state machine's state (shown per frame in the TUI)."""

    IDLE = 0
    TAKING = 1
    HOLDING = 2
    PLACING = 3


@dataclass(frozen=True)
class Episode:
    """One recognised skill: frames [start_frame, end_frame] inclusive.

    ``objects`` are Table 2's active objects by role: ``picked``/``released`` for Pick and
    Release, ``in_hand`` and ``under_hand`` for Stack and Unstack. ``support`` is the surface
    the moved cube leaves (Pick, Unstack) or lands on (Release, Stack).
    ``key_frame`` is the grasp (Pick/Unstack) or release (Release/Stack) frame.
    """

    skill: Skill
    start_frame: int
    end_frame: int
    key_frame: int
    objects: tuple[tuple[str, str], ...]
    support: str
    demo: str = ""
    index: int = 0

    @property
    def name(self) -> str:
        return SKILL_NAMES[self.skill]

    @property
    def moved(self) -> str:
        return self.objects[0][1]

    def label(self) -> str:
        return f"{self.name}({', '.join(o for _, o in self.objects)})"


@dataclass(frozen=True)
class Stretch:
    """Frames the recogniser could not explain, with the reason in words."""

    start_frame: int
    end_frame: int
    reason: str


@dataclass(frozen=True)
class Recognition:
    episodes: tuple[Episode, ...]
    unrecognised: tuple[Stretch, ...]
    phase: np.ndarray  # (frame_count,) Phase per frame
    held: np.ndarray  # (frame_count,) debounced held cube index, -1 none
    first_interaction_frame: int | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)

    def programming_time_s(self, demo: Demonstration) -> float | None:
        """First interaction with a cube to the end of the last skill (the thesis's Table 3)."""
        if not self.episodes or self.first_interaction_frame is None:
            return None
        return float(demo.t_s[self.episodes[-1].end_frame] - demo.t_s[self.first_interaction_frame])


def debounce(signal: np.ndarray, hold: int) -> np.ndarray:
    """Hysteresis: a new value replaces the current one only after ``hold`` consecutive
    frames; the change is then dated at the first of them. Works for bool and int arrays."""
    out = np.array(signal, copy=True)
    if hold <= 1 or len(signal) == 0:
        return out
    current = signal[0]
    run_start, run_value = 0, signal[0]
    f = 0
    n = len(signal)
    while f < n:
        v = signal[f]
        if v != run_value:
            run_start, run_value = f, v
        if run_value != current and f - run_start + 1 >= hold:
            out[run_start : f + 1] = run_value
            current = run_value
        else:
            out[f] = current
        f += 1
    return out


def recognise(
    demo: Demonstration, tables: PredicateTables, thresholds: Thresholds = DEFAULT_THRESHOLDS
) -> Recognition:
    """Segment a recording into Pick/Release/Stack/Unstack episodes."""
    names = demo.cube_names
    frames = demo.frame_count
    hold = max(1, round(thresholds.debounce_s * demo.rate_hz))
    grasped = tables.grasped
    raw_held = np.where(grasped.any(axis=1), grasped.argmax(axis=1), -1)
    held = debounce(raw_held, hold)
    hand_dist = np.linalg.norm(demo.cube_pos_m - demo.hand_pos_m[:, None, :], axis=2)  # (F, n)
    near = (hand_dist <= thresholds.near_hand_m).any(axis=1)
    first_interaction = int(np.argmax(near)) if near.any() else None

    def rests_on(c: int, f: int) -> str | None:
        """The surface cube c rests on at frame f: a cube name, 'table' or None (mid-air)."""
        under = np.nonzero(tables.above[f, c] & tables.in_touch[f, c])[0]
        if len(under):
            return names[int(under[0])]
        if tables.on_table[f, c]:
            return TABLE
        return None

    clear = ~(tables.above.any(axis=2) | tables.in_touch.any(axis=2) | tables.on_table)  # (F, n)

    episodes: list[Episode] = []
    stretches: list[Stretch] = []
    phase = np.zeros(frames, np.int8)
    state, start, key, cube, run = Phase.IDLE, 0, 0, -1, 0
    pending: tuple[Skill, tuple[tuple[str, str], ...], str] | None = None

    def close(end: int) -> None:
        skill, objs, support = pending  # type: ignore[misc]
        episodes.append(Episode(skill, start, end, key, objs, support, demo.name, len(episodes)))

    for f in range(frames):
        h = int(held[f])
        if state == Phase.PLACING:
            if h >= 0:  # a new grasp before the hand moved away also ends the placement
                close(f - 1)
                state, start = Phase.IDLE, f
            else:
                run = run + 1 if hand_dist[f, cube] > thresholds.near_hand_m else 0
                if run >= hold:
                    close(f - hold + 1)
                    state, start = Phase.IDLE, f - hold + 2
        if state == Phase.IDLE and h >= 0:
            cube, key, run = h, f, 0
            surface = rests_on(h, f)
            if surface is None:
                stretches.append(Stretch(start, f, f"{names[h]} was grasped in mid-air"))
                state, start = Phase.HOLDING, f
            elif surface == TABLE:
                pending, state = (Skill.PICK, (("picked", names[h]),), TABLE), Phase.TAKING
            else:
                pending = (Skill.UNSTACK, (("in_hand", names[h]), ("under_hand", surface)), surface)
                state = Phase.TAKING
        elif state == Phase.TAKING:
            if h != cube:
                stretches.append(
                    Stretch(start, f, f"{names[cube]} was let go before it was lifted clear")
                )
                state, start = Phase.IDLE, f
            else:
                run = run + 1 if clear[f, cube] else 0
                if run >= hold:
                    close(f - hold + 1)
                    state, start = Phase.HOLDING, f - hold + 2
        elif state == Phase.HOLDING and h != cube:
            key, run = f, 0
            surface = rests_on(cube, f)
            if surface is None:
                stretches.append(Stretch(start, f, f"{names[cube]} was released in mid-air"))
                state, start = Phase.IDLE, f
            elif surface == TABLE:
                pending, state = (Skill.RELEASE, (("released", names[cube]),), TABLE), Phase.PLACING
            else:
                pending = (
                    Skill.STACK,
                    (("in_hand", names[cube]), ("under_hand", surface)),
                    surface,
                )
                state = Phase.PLACING
        phase[f] = state
    if state in (Phase.TAKING, Phase.PLACING):
        stretches.append(Stretch(start, frames - 1, "the recording ends in the middle of a skill"))
    return Recognition(
        episodes=tuple(episodes),
        unrecognised=tuple(stretches),
        phase=phase,
        held=held,
        first_interaction_frame=first_interaction,
    )
