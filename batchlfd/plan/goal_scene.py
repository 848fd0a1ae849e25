"""Goals from the human's scene: the arrangement a demonstrator left on the table.

The scene is read at the end of a recording (or at a time ``at_s``) the way recognition reads
it: from the filtered recording and its predicate tables (:func:`batchlfd.pipeline.analyse`,
Algorithm 1's tables at ``Thresholds.tracked()``), never from one raw frame. Each cube rests
on the table (``is_on_table``) or on the one cube it is directly above and touches
(``is_above`` and ``is_in_touch``). The result is an :class:`~batchlfd.scene.Arrangement` like
``scenario.goals[name]``: a table cube keeps its observed position and yaw, a stacked cube
takes its position from its support, and poses are the ideal ones (resting exactly on their
supports), so :func:`batchlfd.plan.problem.arrangement_state` finds the same relations.

A scene that is no arrangement raises :class:`GoalSceneError`, one line naming the cube and
why: a cube in the hand, a cube resting on nothing (in mid-air), two cubes overlapping or
touching side by side, two cubes on one.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from batchlfd.config import DEFAULT_THRESHOLDS, Thresholds
from batchlfd.demo.analysis import DemoAnalysis, analyse
from batchlfd.demo.recording import Demonstration, load_demonstration
from batchlfd.errors import ScenarioError
from batchlfd.reference import aabb_half_extent
from batchlfd.scene import TABLE, Arrangement, Placement, Pose, Scenario, cube_yaw_rad, yaw_quat


class GoalSceneError(ScenarioError):
    """The human's scene is not an arrangement a goal can be made of (names the cube and why)."""


def scene_frame(demo: Demonstration, at_s: float | None = None) -> int:
    """The frame the scene is read at: the last one, or the last at or before ``at_s``."""
    if at_s is None:
        return demo.frame_count - 1
    t0, t1 = float(demo.t_s[0]), float(demo.t_s[-1])
    if not (math.isfinite(at_s) and t0 <= at_s <= t1):
        raise GoalSceneError(f"{demo.path}: --goal-at: {at_s:g} s is outside the recording "
                             f"({t0:g} to {t1:g} s)")  # fmt: skip
    return int(np.searchsorted(demo.t_s, at_s + 1e-9, side="right")) - 1


def goal_from_recording(
    source: Demonstration | DemoAnalysis,
    at_s: float | None = None,
    scenario: Scenario | None = None,
    thresholds: Thresholds = DEFAULT_THRESHOLDS,
) -> Arrangement:
    """The arrangement of the recording's cubes at its end (or at ``at_s``, recording time),
    in the side frame. With ``scenario`` the recording must have exactly its cubes, and the
    placements follow the scenario's cube order. Raises GoalSceneError."""
    a = source if isinstance(source, DemoAnalysis) else analyse(source, thresholds)
    demo, tb = a.demo, a.tables
    f = scene_frame(demo, at_s)
    names = demo.cube_names
    where = f"{demo.path}: goal scene at {float(demo.t_s[f]):.2f} s"
    if scenario is not None:
        missing = [c for c in scenario.cube_names if c not in names]
        extra = [c for c in names if c not in scenario.cube_names]
        if missing or extra:
            why = (f"the recording has no cube {missing[0]!r}" if missing
                   else f"cube {extra[0]!r} is not in scenario {scenario.name}")  # fmt: skip
            raise GoalSceneError(f"{where}: {why}")
    pos, quat, edges = demo.cube_pos_m[f], demo.cube_quat_xyzw[f], demo.edges_m
    half = aabb_half_extent(quat, edges / 2)
    n = len(names)

    for i, c in enumerate(names):
        if tb.grasped[f, i] or demo.held[f] == i:
            raise GoalSceneError(f"{where}: {c} is in the hand")
    for i in range(n):
        for j in range(i + 1, n):
            if not tb.in_touch[f, i, j] or tb.above[f, i, j] or tb.above[f, j, i]:
                continue
            gap = np.abs(pos[i] - pos[j]) - (half[i] + half[j])
            how = "overlap" if (gap < -thresholds.tracked_contact_tol_m).all() else "touch side by side"
            raise GoalSceneError(f"{where}: {names[i]} and {names[j]} {how}")

    support: dict[str, str] = {}
    for i, c in enumerate(names):
        under = [names[j] for j in range(n) if j != i and tb.above[f, i, j] and tb.in_touch[f, i, j]]
        on = ([TABLE] if tb.on_table[f, i] else []) + under
        if not on:
            bottom = float(pos[i, 2] - half[i, 2])
            raise GoalSceneError(f"{where}: {c} rests on nothing (in mid-air, its bottom "
                                 f"{bottom:.3f} m above the table)")  # fmt: skip
        if len(on) > 1:
            raise GoalSceneError(f"{where}: {c} rests on both {on[0]} and {on[1]}")
        carried = [d for d, s in support.items() if s == on[0] != TABLE]
        if carried:
            raise GoalSceneError(f"{where}: {carried[0]} and {c} both rest on {on[0]}")
        support[c] = on[0]

    order = scenario.cube_names if scenario is not None else names
    index = {c: i for i, c in enumerate(names)}
    placements = {}
    for c in order:
        i = index[c]
        xy = (float(pos[i, 0]), float(pos[i, 1])) if support[c] == TABLE else None
        placements[c] = Placement(c, support[c], xy, cube_yaw_rad(quat[i]))
    poses: dict[str, Pose] = {}

    def resolve(c: str) -> Pose:
        if c not in poses:
            p, e = placements[c], edges[index[c]]
            if p.on == TABLE:
                xyz = (p.xy_m[0], p.xy_m[1], e / 2)  # type: ignore[index]
            else:
                bx, by, bz = resolve(p.on).position_m
                xyz = (bx, by, bz + edges[index[p.on]] / 2 + e / 2)
            q = tuple(float(v) for v in yaw_quat(p.yaw_rad))
            poses[c] = Pose(tuple(float(v) for v in xyz), q)  # type: ignore[arg-type]
        return poses[c]

    for c in order:
        resolve(c)
    return Arrangement(placements=tuple(placements[c] for c in order), poses=poses)


def goal_from_file(
    path: str | Path, at_s: float | None = None, scenario: Scenario | None = None
) -> Arrangement:
    """:func:`goal_from_recording` of a recording file (.jsonl) or a ROS 2 bag (a bag
    directory or an .mcap file, read with the map that matches it, see
    :func:`batchlfd.demo.bag_import.import_bag`)."""
    p = Path(path)
    if p.is_dir() or p.suffix == ".mcap":
        from batchlfd.demo.bag_import import import_bag

        demo = import_bag(p).demo
    else:
        demo = load_demonstration(p)
    return goal_from_recording(demo, at_s, scenario)


def with_goal(scenario: Scenario, name: str, arrangement: Arrangement) -> Scenario:
    """The scenario with one more goal, so that everything that takes a goal name (plan,
    run, stats) can take a goal read from a scene."""
    if name in scenario.goals:
        raise GoalSceneError(f"{scenario.source or scenario.name}: goals.{name}: the scenario "
                             "already has a goal of that name")  # fmt: skip
    return replace(scenario, goals={**scenario.goals, name: arrangement})
