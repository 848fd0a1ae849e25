"""Which pick-and-place moves the synthetic person makes to reach a goal.

:func:`plan_moves` is a simple deterministic blocksworld strategy over the relations of the
start and goal arrangements: clear what is in the way onto free table spots
(:func:`batchlfd.demo.synth_placement.free_spot`), build the goal towers bottom-up. Each
:class:`Move` is one pick-and-place and names its two skills (pick or unstack, then release or
stack).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from batchlfd.demo.synth_placement import FREE_SPOT_GAP_M, free_spot
from batchlfd.errors import ScenarioError
from batchlfd.scenario import BESIDE_GAP_M, MIN_GAP_M
from batchlfd.scene import (
    BESIDE_SIDES,
    LEANS_ON_M,
    TABLE,
    Arrangement,
    Scenario,
    boxes_overlap,
    lowest_z,
)

# A cube given by its pose whose lowest corner is this far above the table, on no cube, is
# propped up by the cubes it touches (within LEANS_ON_M): they are not clear until it moves.
PROPPED_M = 0.003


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


class _World:
    """Supports and table positions of the cubes during planning."""

    def __init__(self, scenario: Scenario, start: Arrangement) -> None:
        self.edges = {c.name: c.edge_m for c in scenario.cubes}
        self.support = {p.cube: p.on for p in start.placements}
        self.xy = {n: tuple(start.poses[n].position_m[:2]) for n in self.support}
        self.propped_on = {p.cube: self._props(start, p.cube) for p in start.placements
                           if p.pose is not None and p.on == TABLE
                           and lowest_z(p.pose.position_m, p.pose.quat_xyzw, self.edges[p.cube] / 2) > PROPPED_M}  # fmt: skip

    def _props(self, start: Arrangement, cube: str) -> set[str]:
        a = start.poses[cube]
        return {d for d in self.support if d != cube and boxes_overlap(
            a.position_m, a.quat_xyzw, self.edges[cube] / 2 + LEANS_ON_M,
            start.poses[d].position_m, start.poses[d].quat_xyzw, self.edges[d] / 2)}  # fmt: skip

    def on_top_of(self, cube: str) -> str | None:
        for c, s in self.support.items():
            if s == cube:
                return c
        return None

    def clear(self, cube: str) -> bool:
        """Nothing rests on `cube`, and no cube is propped up against it (a propped cube is
        not held by another propped one: of two propped against each other, either goes)."""
        if self.on_top_of(cube) is not None:
            return False
        return cube in self.propped_on or not any(cube in d for d in self.propped_on.values())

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
        self.propped_on.pop(m.cube, None)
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
    in place and rests on a cube (or is propped up against cubes, a scene as observed) to a
    free table spot. A goal xy taken by a tower that must be taken apart is cleared first.
    """
    w = _World(scenario, start)
    goal_on = {p.cube: p.on for p in goal.placements}
    goal_xy = {p.cube: p.xy_m for p in goal.placements if p.on == TABLE}
    goal_beside = {p.cube: p for p in goal.placements if p.beside is not None}
    order = [c for tower in goal.stacks() for c in tower]  # bottom-up, tower by tower
    # A cube goes against another last, once the rest of the scene is built around it.
    order.sort(key=lambda c: c in goal_beside)
    moves: list[Move] = []

    def beside_xy(c: str) -> tuple[float, float]:
        """Where `c` stands against its goal neighbour, wherever that neighbour stands now."""
        p = goal_beside[c]
        dx, dy = BESIDE_SIDES[p.side]  # type: ignore[index]
        dist = (w.edges[c] + w.edges[p.beside]) / 2 + BESIDE_GAP_M  # type: ignore[index]
        ox, oy = w.xy[p.beside]  # type: ignore[index]
        return (ox + dx * dist, oy + dy * dist)

    def in_place(c: str) -> bool:
        if w.support[c] != goal_on[c] or c in w.propped_on:
            return False
        if c in goal_beside:  # on the table against its neighbour, which is in place
            near = math.dist(w.xy[c], beside_xy(c)) < BESIDE_GAP_M
            return near and in_place(goal_beside[c].beside)  # type: ignore[arg-type]
        return goal_on[c] == TABLE or in_place(goal_on[c])

    def sound_tower(base: str) -> bool:
        return all(in_place(c) for c in w.tower(base))

    def blockers(xy, cube: str) -> list[str]:
        if cube in goal_beside:  # the spot against another: only a cube standing on it blocks
            near = goal_beside[cube].beside
            return [b for b in w.bases() if b not in (cube, near)
                    and math.dist(w.xy[b], xy) < (w.edges[cube] + w.edges[b]) / 2 + MIN_GAP_M]  # fmt: skip
        return [b for b in w.bases() if b != cube and math.dist(w.xy[b], xy) < FREE_SPOT_GAP_M]

    def spot_aside(cube: str) -> tuple[float, float]:
        others = [w.xy[b] for b in w.bases() if b != cube]
        # Keep the goal spots of bases still to be placed free where possible.
        pending = [goal_xy[c] for c in goal_xy if not in_place(c) and c != cube]
        return free_spot(scenario, w.xy[w.base(cube)], others, pending, rng)

    for _ in range(4 * len(order) + 4):
        if all(in_place(c) for c in order):
            return moves
        move = None
        for c in order:
            if in_place(c) or not w.clear(c):
                continue
            tgt = goal_on[c]
            if tgt == TABLE:
                xy = beside_xy(c) if c in goal_beside else goal_xy[c]
                blocked = blockers(xy, c)
                if not blocked:
                    move = Move(c, w.support[c], TABLE, tuple(xy))
                elif all(sound_tower(b) for b in blocked):
                    move = Move(c, w.support[c], TABLE, spot_aside(c))
                else:  # clear the goal spot first: the top of a tower that must move
                    b = next(b for b in blocked if not sound_tower(b))
                    top = w.tower(b)[-1]
                    move = Move(top, w.support[top], TABLE, spot_aside(top))
                break
            if w.clear(tgt) and in_place(tgt):
                move = Move(c, w.support[c], tgt)
                break
        if move is None:
            # Nothing constructive: put a misplaced clear cube that rests on a cube aside,
            # preferring one whose tower holds a cube needed next.
            cands = [c for c in order if w.clear(c) and not in_place(c)
                     and (w.support[c] != TABLE or c in w.propped_on)]  # fmt: skip
            if not cands:
                raise ScenarioError(
                    f"{scenario.source or scenario.name}: the planner is stuck (no move found)"
                )
            c = cands[0]
            move = Move(c, w.support[c], TABLE, spot_aside(c))
        w.apply(move)
        moves.append(move)
    raise ScenarioError(f"{scenario.source or scenario.name}: the planner did not reach the goal")
