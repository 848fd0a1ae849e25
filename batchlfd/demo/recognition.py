"""What did the human do? The thesis's state machine (Fig. 1) over predicate tables.

The recording is first filtered (:mod:`batchlfd.demo.filtering`: glitches removed, poses
averaged over time, each grasp resolved to one cube); the conditions of Fig. 1 are then
read from the predicate tables of every filtered frame (one kernel launch each):

* HandEmpty: no cube is grasped (``gripper_empty``, debounced in time);
* ObjectAbove(c) and ObjectInTouch(c): read from tables evaluated with the recogniser's
  contact tolerance ``Thresholds.rest_gap_m`` (``conditions``): c rests on the surface it is
  directly above and touches, or on the table.

States and transitions, one grasp of cube c at a time::

    IDLE --grasp c--> TAKING (Unstack if c rests on a cube, Pick if on the table or propped)
    TAKING --c has left that support--> HOLDING
                  [the episode ends in the middle of the longest stretch in which c,
                   in the hand, touches nothing and is above nothing; the put that
                   follows starts on that same frame, so the take's final state is the
                   put's initial state]
    HOLDING --release c--> PLACING (Stack if c comes to rest on a cube, Release if on the table)
    PLACING --hand open and farther than hand_away_m from c--> IDLE    [episode ends]

Every condition must hold for ``Thresholds.debounce_s`` before the machine acts on it, and
the change is dated at its first frame, so tracking jitter neither splits nor invents skills.
A cube moved straight from one tower to the next is recognised (it leaves its support, and
the stretch between the towers where it is clear of both ends the Unstack). A grasp let go
on the support it started from is a regrasp: nothing happened, and the next grasp starts the
skill again. A cube grasped where it rests on nothing but touches other cubes (propped up
against them, tilted: a scene as observed), having lain still out of the hand for
``debounce_s`` before, is picked from there: a Pick whose cube was not on the table, over
once it has left them. A cube grasped or released in mid-air, or never
seen clear between grasp and release, is reported as an unrecognised stretch, not guessed.
Each decision keeps a margin (0: on its threshold, 1: far from it); those below
``Thresholds.close_margin`` are close.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from batchlfd.config import DEFAULT_THRESHOLDS, Thresholds
from batchlfd.demo.filtering import Grasp, debounce, runs
from batchlfd.demo.recording import Demonstration
from batchlfd.reference import aabb_half_extent
from batchlfd.scene import TABLE
from batchlfd.symbols import PredicateTables


class Skill(IntEnum):
    NONE = 0
    PICK = 1
    RELEASE = 2
    STACK = 3
    UNSTACK = 4


# What a cube grasped on no surface but touching cubes is taken from (it is picked).
PROPPED = "propped"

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
    """One recognised skill: frames [start_frame, end_frame] inclusive. A Release or Stack
    starts on the frame its Pick or Unstack ended (one state between the two).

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
class Decision:
    """One decision of the recogniser, how clear it was, and at which frame.

    ``margin``: 0 when the measured value sat on its threshold, 1 when it was far from it.
    """

    frame: int
    text: str
    margin: float

    def close(self, thresholds: Thresholds = DEFAULT_THRESHOLDS) -> bool:
        return self.margin < thresholds.close_margin


@dataclass(frozen=True)
class Recognition:
    episodes: tuple[Episode, ...]
    unrecognised: tuple[Stretch, ...]
    phase: np.ndarray  # (frame_count,) Phase per frame
    held: np.ndarray  # (frame_count,) debounced held cube index, -1 none
    first_interaction_frame: int | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)
    decisions: tuple[Decision, ...] = field(default_factory=tuple)

    def close_decisions(self, thresholds: Thresholds = DEFAULT_THRESHOLDS) -> list[Decision]:
        """The decisions that were close to their thresholds (how sure the recogniser is)."""
        return [d for d in self.decisions if d.close(thresholds)]

    def programming_time_s(self, demo: Demonstration) -> float | None:
        """First interaction with a cube to the end of the last skill (the thesis's Table 3)."""
        if not self.episodes or self.first_interaction_frame is None:
            return None
        return float(demo.t_s[self.episodes[-1].end_frame] - demo.t_s[self.first_interaction_frame])


def recognise(
    demo: Demonstration,
    tables: PredicateTables,
    thresholds: Thresholds = DEFAULT_THRESHOLDS,
    conditions: PredicateTables | None = None,
    grasps: Sequence[Grasp] = (),
) -> Recognition:
    """Segment a (filtered) recording into Pick/Release/Stack/Unstack episodes.

    ``tables``: the predicates of every frame (what Algorithm 1 reads: the pipeline uses
    ``thresholds.tracked()``; the
    held cube comes from its ``grasped``). ``conditions``: the same frames evaluated at
    ``thresholds.recognition()`` (the recogniser's ObjectInTouch); omitted, ``tables`` is used.
    ``grasps``: the filter's grasp decisions, whose margins join the report.
    """
    return _Recogniser(demo, tables, thresholds, tables if conditions is None else conditions).run(
        grasps
    )


class _Recogniser:
    def __init__(
        self,
        demo: Demonstration,
        tables: PredicateTables,
        thresholds: Thresholds,
        conditions: PredicateTables,
    ) -> None:
        self.demo, self.tables, self.th, self.cond = demo, tables, thresholds, conditions
        self.names = demo.cube_names
        self.t = demo.t_s
        grasped = tables.grasped
        raw_held = np.where(grasped.any(axis=1), grasped.argmax(axis=1), -1)
        self.held = debounce(raw_held, self.t, thresholds.debounce_s)
        self.hand_dist = np.linalg.norm(demo.cube_pos_m - demo.hand_pos_m[:, None, :], axis=2)
        # Algorithm 1's strict tables: the held cube touches nothing and is above nothing.
        self.clear = ~(tables.above.any(axis=2) | tables.in_touch.any(axis=2) | tables.on_table)
        self.half = aabb_half_extent(demo.cube_quat_xyzw, demo.edges_m[None, :] / 2)  # (F, n, 3)
        self.episodes: list[Episode] = []
        self.stretches: list[Stretch] = []
        self.decisions: list[Decision] = []
        self.notes: list[str] = []
        self.phase = np.zeros(demo.frame_count, np.int8)

    # --- conditions ----------------------------------------------------------------------

    def rests_on(self, c: int, f: int) -> str | None:
        """The surface cube c rests on at frame f: a cube name, 'table' or None (mid-air)."""
        under = np.nonzero(self.cond.above[f, c] & self.cond.in_touch[f, c])[0]
        if len(under):
            return self.names[int(under[0])]
        if self.cond.on_table[f, c]:
            return TABLE
        return None

    def on(self, c: int, support: str, frames: slice) -> np.ndarray:
        """Whether cube c rests on ``support`` over ``frames``."""
        if support == TABLE:
            return self.cond.on_table[frames, c]
        s = self.names.index(support)
        return self.cond.above[frames, c, s] & self.cond.in_touch[frames, c, s]

    def gap_m(self, c: int, f: int, support: str | None) -> float:
        """How far cube c's bottom is from the top of ``support`` (None: the nearest surface
        below or level with it, the table included) at frame f."""
        p, h = self.demo.cube_pos_m[f], self.half[f]
        bottom = p[c, 2] - h[c, 2]
        if support == TABLE:
            return float(abs(bottom))
        if support is not None:
            s = self.names.index(support)
            return float(abs(bottom - (p[s, 2] + h[s, 2])))
        gaps = [abs(bottom)]
        for s in range(len(self.names)):
            overlap = (h[c, :2] + h[s, :2]) - np.abs(p[c, :2] - p[s, :2])
            if s != c and (overlap >= self.th.overlap_min_m).all():
                gaps.append(abs(bottom - (p[s, 2] + h[s, 2])))
        return float(min(gaps))

    def props(self, c: int, f: int) -> list[int]:
        """The cubes cube c touches at frame f."""
        return [int(k) for k in np.nonzero(self.cond.in_touch[f, c])[0] if k != c]

    def at_rest_before(self, c: int, g0: int) -> bool:
        """Whether cube c lay still and out of the hand for ``debounce_s`` before frame g0
        (within ``contact_tol_m``): a cube propped up where it lies, not one caught in a
        carry or at the first frame."""
        if self.t[g0] - self.t[0] < self.th.debounce_s - 1e-9:
            return False  # too soon after the recording began to say
        before = np.flatnonzero((self.t < self.t[g0]) & (self.t >= self.t[g0] - self.th.debounce_s))
        if len(before) == 0:  # frames farther apart than the debounce time
            before = np.array([g0 - 1])
        p = self.demo.cube_pos_m[before, c]
        moved = float(np.linalg.norm(p - p[-1], axis=1).max())
        return moved <= self.th.contact_tol_m and bool(np.all(self.held[before] != c))

    def propped(self, c: int, frames: slice) -> np.ndarray:
        """Whether cube c touches a cube or rests on the table, per frame."""
        return self.cond.in_touch[frames, c].any(axis=1) | self.cond.on_table[frames, c]

    def support_decision(self, c: int, f: int, when: str,
                         props_ok: Callable[[], bool] | None = None) -> str | None:  # fmt: skip
        """The surface cube c rests on at frame f (None: mid-air), the decision kept; where
        `props_ok()` says so, a cube on no surface that touches cubes is propped against
        them (``PROPPED``)."""
        surface = self.rests_on(c, f)
        gap, tol = self.gap_m(c, f, surface), self.th.rest_gap_m
        name = self.names[c]
        if surface is None and props_ok is not None and (props := self.props(c, f)) and props_ok():
            p, h = self.demo.cube_pos_m[f], self.half[f]
            box_gap = min(float((np.abs(p[k] - p[c]) - (h[k] + h[c])).max()) for k in props)
            margin = (tol - box_gap) / (2 * tol)
            self.decisions.append(Decision(f, f"{name} {when} propped against "
                                           f"{', '.join(self.names[k] for k in props)}, resting on "
                                           f"no surface ({_mm(gap)} above the nearest)",
                                           float(np.clip(margin, 0, 1))))  # fmt: skip
            return PROPPED
        if surface is None:
            margin = 1.0 - tol / max(gap, 1e-9)
            self.decisions.append(Decision(f, f"{name} {when} in mid-air ({_mm(gap)} from "
                                           f"the nearest surface, contact within {_mm(tol)})",
                                           float(np.clip(margin, 0, 1))))  # fmt: skip
        else:
            self.decisions.append(Decision(f, f"{name} {when} on {surface} ({_mm(gap)} apart, "
                                           f"contact within {_mm(tol)})",
                                           float(np.clip(1.0 - gap / tol, 0, 1))))  # fmt: skip
        return surface

    def sustained(self, mask: np.ndarray, offset: int) -> tuple[int, float] | None:
        """The first run of True in ``mask`` lasting ``debounce_s``: (first frame, duration)."""
        period = float(np.median(np.diff(self.t))) if len(self.t) > 1 else 0.0
        for s, e, v in runs(mask):
            lasted = self.t[offset + e] - self.t[offset + s] + period
            if v and lasted >= self.th.debounce_s - 1e-9:
                return offset + s, lasted
        return None

    def clearance_m(self, c: int, frames: slice) -> np.ndarray:
        """How far cube c is from touching or being above anything, per frame (m; > 0: clear).

        Against the table: its bottom's height less the contact tolerance. Against a cube it
        overlaps in xy (above or below it): minus the overlap beyond ``overlap_min_m``.
        Against any other cube: the least of the xy overlap's shortfall and the box gap less
        the contact tolerance."""
        p, h = self.demo.cube_pos_m[frames], self.half[frames]
        tol, omin = self.th.contact_tol_m, self.th.overlap_min_m
        out = p[:, c, 2] - h[:, c, 2] - tol
        others = [k for k in range(len(self.names)) if k != c]
        if others:
            d = np.abs(p[:, others] - p[:, c : c + 1])
            gap = (d - (h[:, others] + h[:, c : c + 1])).max(axis=2)
            overlap = ((h[:, others, :2] + h[:, c : c + 1, :2]) - d[..., :2]).min(axis=2)
            free = np.where(overlap >= omin, omin - overlap, np.minimum(omin - overlap, gap - tol))
            out = np.minimum(out, free.min(axis=1))
        return out

    def boundary(self, c: int, lifted: int, last_held: int) -> int:
        """Where a take ends and the put begins: the middle of the longest stretch between
        lift-off and release in which the held cube touches nothing and is above nothing; if
        the tracker never saw it clear (a quick move between close towers), the frame where
        it was farthest from touching or being above anything, reported as a close decision."""
        name = self.names[c]
        clear = self.clear[lifted : last_held + 1, c]
        best = max((r for r in runs(clear) if r[2]), default=None,
                   key=lambda r: self.t[lifted + r[1]] - self.t[lifted + r[0]])  # fmt: skip
        if best is not None:
            b0, b1 = lifted + best[0], lifted + best[1]
            span = float(self.t[b1] - self.t[b0])
            margin = float(np.clip(1 - self.th.debounce_s / max(span, 1e-9), 0, 1))
            self.decisions.append(Decision(b0, f"{name} clear of everything for {span:.2f} s", margin))
            return (b0 + b1) // 2
        room = self.clearance_m(c, slice(lifted, last_held + 1))
        f = lifted + int(np.argmax(room))
        self.decisions.append(Decision(f, f"{name} never seen clear between grasp and release "
                                       f"(closest to clear: {_mm(float(room.max()))})", 0.0))  # fmt: skip
        return f

    # --- the machine ---------------------------------------------------------------------

    def run(self, grasps: Sequence[Grasp]) -> Recognition:
        frames = self.demo.frame_count
        for g in grasps:
            if g.how != "recorded" and g.cube >= 0:
                self.decisions.append(Decision(g.start_frame, f"the hand holds "
                                               f"{self.names[g.cube]} ({g.how})", g.margin))  # fmt: skip
        intervals = [(s, e, int(v)) for s, e, v in runs(self.held) if v >= 0]
        start = 0
        for k, (g0, g1, c) in enumerate(intervals):
            next_grasp = intervals[k + 1][0] if k + 1 < len(intervals) else frames
            start = self.grasp(start, g0, g1, c, next_grasp)
            if start >= frames:
                break
        near = (self.hand_dist <= self.th.near_hand_m).any(axis=1)
        return Recognition(
            episodes=tuple(self.episodes),
            unrecognised=tuple(self.stretches),
            phase=self.phase,
            held=self.held,
            first_interaction_frame=int(np.argmax(near)) if near.any() else None,
            notes=tuple(self.notes),
            decisions=tuple(self.decisions),
        )

    def emit(self, skill: Skill, start: int, end: int, key: int, c: int, support: str) -> None:
        name = self.names[c]
        if skill in (Skill.PICK, Skill.RELEASE):
            objs = (("picked" if skill == Skill.PICK else "released", name),)
        else:
            objs = (("in_hand", name), ("under_hand", support))
        self.episodes.append(
            Episode(skill, start, end, key, objs, support, self.demo.name, len(self.episodes))
        )

    def grasp(self, start: int, g0: int, g1: int, c: int, next_grasp: int) -> int:
        """One grasp of cube c over frames [g0, g1]; returns the first unexplained frame."""
        frames, name = self.demo.frame_count, self.names[c]
        src = self.support_decision(c, max(g0 - 1, 0), "is grasped",
                                    props_ok=lambda: self.at_rest_before(c, g0))  # fmt: skip
        self.phase[g0 : g1 + 1] = Phase.TAKING
        if src is None:
            self.stretches.append(Stretch(start, g0, f"{name} was grasped in mid-air"))
            start = g0
        else:
            held = slice(g0, g1 + 1)
            off = ~(self.propped(c, held) if src == PROPPED else self.on(c, src, held))
            lift = self.sustained(off, g0)
            if lift is None:
                self.notes.append(f"frames {g0}-{g1}: {name} grasped and let go on {src} "
                                  "without leaving it (a regrasp)")  # fmt: skip
                self.phase[g0 : g1 + 1] = Phase.IDLE
                return start
            boundary = self.boundary(c, lift[0], g1)
            take = Skill.PICK if src in (TABLE, PROPPED) else Skill.UNSTACK
            self.emit(take, start, boundary, g0, c, TABLE if src == PROPPED else src)
            start = boundary  # shared: the take's final state is the put's initial state
        self.phase[start : g1 + 1] = Phase.HOLDING
        release = g1 + 1
        if release >= frames:
            self.stretches.append(Stretch(start, frames - 1, "the recording ends in the middle of a skill"))
            return frames
        dst = self.support_decision(c, release, "comes to rest")
        if dst is None:
            self.stretches.append(Stretch(start, release, f"{name} was released in mid-air"))
            return release
        away = self.hand_dist[release:next_grasp, c] > self.th.hand_away_m
        gone = self.sustained(away, release)
        if gone is not None:
            end = gone[0]
        elif next_grasp < frames:
            # The hand stayed near until it grasped again: the open-hand frames between are
            # shared, so the put ends and the next take starts with the hand empty.
            end = max(release, (release + next_grasp - 1) // 2)
        else:
            end = frames - 1
            self.notes.append(f"frame {end}: the recording ends with the hand still near {name}")
        put = Skill.RELEASE if dst == TABLE else Skill.STACK
        self.emit(put, start, end, release, c, dst)
        self.phase[release : end + 1] = Phase.PLACING
        return end + 1


def _mm(v: float) -> str:
    return f"{v * 1000:.1f} mm"
