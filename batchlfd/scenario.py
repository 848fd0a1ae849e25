"""Reading scenario files (TOML): cubes, table, robot, sides, start arrangements, goals.

Every problem is reported as one line naming the file, the key and what is wrong, e.g.
``thesis.toml: goals.goal2.blue.on: unknown cube 'purple' (known: red, green, blue, yellow)``.
"""

from __future__ import annotations

import math
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any

from batchlfd.errors import RobotError, ScenarioError
from batchlfd.files import read_toml_file
from batchlfd.robots import DEFAULT_ROBOT, load_robot, shipped_robots
from batchlfd.scene import (
    BESIDE_SIDES,
    SIDES,
    TABLE,
    Arrangement,
    Cube,
    Placement,
    Pose,
    Request,
    Robot,
    Scenario,
    SideFrame,
    Table,
    boxes_overlap,
    cube_yaw_rad,
    lowest_z,
    yaw_quat,
)
from batchlfd.symbols import cube_name_problem
from batchlfd.values import finite as _finite
from batchlfd.values import shown as _shown

DEFAULT_SCENARIO = "thesis"
# Cubes resting side by side closer than this (between faces) count as two cubes in one place,
# unless one is placed against the other (``beside``).
MIN_GAP_M = 0.005
# Between the touching faces of a cube placed beside another: inside 0-1 mm, so the cubes touch
# by the predicates (contact within 4 mm) without starting the simulation interpenetrating.
BESIDE_GAP_M = 0.0005
# A cube given by its pose (a scene as observed, where physics leaves contacts a fraction of
# a millimetre deep) may sink this far into another cube or the table; deeper is two cubes
# in one place. Its quaternion must be of unit length within QUAT_NORM_TOL.
POSE_OVERLAP_M = 0.002
QUAT_NORM_TOL = 1e-3
# A cube given by its pose ``on`` another has its lowest corner within this of that one's top.
POSE_SUPPORT_M = 0.005


def scenario_path(name_or_path: str | Path) -> Path:
    """A path as given, or the shipped scenario of that name (``thesis`` -> scenarios/thesis.toml)."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    shipped = resources.files("batchlfd.scenarios").joinpath(f"{name_or_path}.toml")
    return Path(str(shipped))


def shipped_scenarios() -> list[str]:
    root = resources.files("batchlfd.scenarios")
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path = DEFAULT_SCENARIO) -> Scenario:
    path = scenario_path(name_or_path)
    label = path.name
    if not path.exists():
        raise ScenarioError(
            f"{path}: no such scenario file (shipped: {', '.join(shipped_scenarios())})"
        )
    if path.is_dir():
        raise ScenarioError(f"{path}: is a directory, not a scenario file")
    data = read_toml_file(path, ScenarioError, "a scenario", label)
    return parse_scenario(data, label=label, source=str(path))


class TomlReader:
    """Typed access to nested TOML tables that reports the dotted key on error."""

    def __init__(self, label: str) -> None:
        self.label = label

    def fail(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(f"{self.label}: {key}: {problem}")

    def only(self, data: dict, allowed: tuple[str, ...], full: str) -> None:
        """Refuse keys other than ``allowed`` (a typo would otherwise be silently ignored)."""
        extra = sorted(set(data) - set(allowed))
        if extra:
            where = f"{full}.{extra[0]}" if full else extra[0]
            raise self.fail(where, f"unknown key (expected {', '.join(allowed)})")

    def table(self, data: dict, key: str, full: str, required: bool = True) -> dict:
        if key not in data:
            if required:
                raise self.fail(full, "missing")
            return {}
        value = data[key]
        if not isinstance(value, dict):
            raise self.fail(full, f"expected a table, got {type(value).__name__}")
        return value

    def number(self, data: dict, key: str, full: str, default: float | None = None) -> float:
        if key not in data:
            if default is None:
                raise self.fail(full, "missing")
            return default
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(full, f"expected a number, got {_shown(value)}")
        if not _finite(value):
            raise self.fail(full, f"must be a finite number, got {_shown(value)}")
        return float(value)

    def vector(self, data: dict, key: str, full: str, n: int, default=None) -> tuple[float, ...]:
        if key not in data:
            if default is None:
                raise self.fail(full, "missing")
            return tuple(default)
        value = data[key]
        ok = isinstance(value, list) and len(value) == n
        ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        if not ok:
            raise self.fail(full, f"expected {n} numbers, got {_shown(value)}")
        if not all(_finite(v) for v in value):
            raise self.fail(full, f"must be finite numbers, got {_shown(value)}")
        return tuple(float(v) for v in value)

    def string(self, data: dict, key: str, full: str, default: str | None = None) -> str:
        if key not in data:
            if default is None:
                raise self.fail(full, "missing")
            return default
        value = data[key]
        if not isinstance(value, str):
            raise self.fail(full, f"expected a string, got {value!r}")
        return value


TOP_KEYS = ("scenario", "table", "robot", "sides", "cubes", "robot_start", "human_start", "goals",
            "perturbations", "starts", "requests")  # fmt: skip


def parse_scenario(data: dict[str, Any], label: str = "<scenario>", source: str = "") -> Scenario:
    """A scenario from its parsed TOML `data`; a ScenarioError names `label` and the key of
    the first problem, checked in this order: scenario, table, robot, sides, cubes, starts,
    goals, perturbations."""
    r = TomlReader(label)
    r.only(data, TOP_KEYS, "")
    meta = r.table(data, "scenario", "scenario", required=False)
    r.only(meta, ("name", "description"), "scenario")
    name = r.string(meta, "name", "scenario.name", default=Path(label).stem)
    table = _parse_table(r, data)
    robot = _parse_robot(r, data, source or None)
    sides = _parse_sides(r, data, table)
    cubes = _parse_cubes(r, data)
    cube_edges = {c.name: c.edge_m for c in cubes}

    def arrangement(tbl: dict, key: str, side: str) -> Arrangement:
        return parse_arrangement(tbl, key, cube_edges, sides[side], r)

    robot_start = arrangement(r.table(data, "robot_start", "robot_start"), "robot_start", "robot")
    human_start = arrangement(r.table(data, "human_start", "human_start"), "human_start", "human")
    goals_t = r.table(data, "goals", "goals")
    if not goals_t:
        raise r.fail("goals", "no goals defined")
    goals = {
        g: arrangement(r.table(goals_t, g, f"goals.{g}"), f"goals.{g}", "human") for g in goals_t
    }
    for g, arr in goals.items():  # a goal is relations to build: no cube leans in one
        posed = next((p.cube for p in arr.placements if p.pose is not None), None)
        if posed is not None:
            raise r.fail(f"goals.{g}.{posed}.pos_m", "a goal places cubes on the table, on or "
                         "beside each other; a whole pose (pos_m, quat_xyzw) is for starts")  # fmt: skip
    presets_t = r.table(data, "perturbations", "perturbations", required=False)
    presets = {k: r.string(presets_t, k, f"perturbations.{k}") for k in presets_t}
    starts_t = r.table(data, "starts", "starts", required=False)
    starts = {}
    for start in starts_t:
        tbl = r.table(starts_t, start, f"starts.{start}")
        arrangement(tbl, f"starts.{start}", "human")  # a start serves both sides
        starts[start] = arrangement(tbl, f"starts.{start}", "robot")
    requests = _parse_requests(r, data, goals, starts)

    return Scenario(
        name=name,
        cubes=cubes,
        table=table,
        robot=robot,
        sides=sides,
        robot_start=robot_start,
        human_start=human_start,
        goals=goals,
        perturbation_presets=presets,
        description=r.string(meta, "description", "scenario.description", default=""),
        source=source,
        starts=starts,
        requests=requests,
    )


def _parse_requests(r: TomlReader, data: dict, goals: dict, starts: dict) -> dict[str, Request]:
    """``[requests.GOAL]``: ``start`` (a ``[starts]`` name), ``show``, and optionally
    ``situation`` and ``seen``; the goal of that name must exist."""
    req_t = r.table(data, "requests", "requests", required=False)
    out = {}
    for goal in req_t:
        key = f"requests.{goal}"
        t = r.table(req_t, goal, key)
        r.only(t, ("start", "show", "situation", "seen"), key)
        if goal not in goals:
            raise r.fail(key, f"no goal {goal!r} to go with it (known: {', '.join(goals)})")
        start = r.string(t, "start", f"{key}.start")
        if start not in starts:
            known = ", ".join(starts) or "none"
            raise r.fail(f"{key}.start", f"unknown start {start!r} (known: {known})")
        seen = r.number(t, "seen", f"{key}.seen", default=0.0)
        if seen < 0 or seen != int(seen):
            raise r.fail(f"{key}.seen", f"expected a whole number of rollouts, got {seen:g}")
        out[goal] = Request(goal, start, r.string(t, "show", f"{key}.show"),
                            r.string(t, "situation", f"{key}.situation", default=""), int(seen))  # fmt: skip
    return out


def _parse_table(r: TomlReader, data: dict) -> Table:
    tbl = r.table(data, "table", "table")
    r.only(tbl, ("size_m", "height_m"), "table")
    table = Table(
        size_m=r.vector(tbl, "size_m", "table.size_m", 2),  # type: ignore[arg-type]
        height_m=r.number(tbl, "height_m", "table.height_m", default=0.75),
    )
    if not min(table.size_m) > 0:
        raise r.fail("table.size_m", f"must be positive, got {list(table.size_m)}")
    return table


def _parse_robot(r: TomlReader, data: dict, source: str | None = None) -> Robot:
    rob = r.table(data, "robot", "robot")
    r.only(rob, ("model", "base_m", "reach_m", "description"), "robot")
    description = r.string(rob, "description", "robot.description", default=DEFAULT_ROBOT)
    if description not in shipped_robots() and source is not None:
        p = Path(description)
        description = str(p if p.is_absolute() else Path(source).parent / p)
    try:
        spec = load_robot(description)
    except RobotError as exc:
        raise r.fail("robot.description", str(exc)) from None
    robot = Robot(
        model=r.string(rob, "model", "robot.model", default=spec.model),
        base_m=r.vector(rob, "base_m", "robot.base_m", 3, default=(0.0, 0.0, 0.0)),  # type: ignore[arg-type]
        reach_m=r.number(rob, "reach_m", "robot.reach_m", default=0.9),
        description=description,
    )
    if robot.reach_m <= 0:
        raise r.fail("robot.reach_m", f"must be positive, got {robot.reach_m}")
    return robot


def with_robot(scenario: Scenario, name_or_path: str | None) -> Scenario:
    """`scenario` with the robot `name_or_path` (a shipped name or a robot table: ``--robot``)
    in place of its own; unchanged for None. RobotError when there is no such robot."""
    if not name_or_path:
        return scenario
    spec = load_robot(name_or_path)
    robot = replace(scenario.robot, description=name_or_path, model=spec.model)
    return replace(scenario, robot=robot)


def _parse_sides(r: TomlReader, data: dict, table: Table) -> dict[str, SideFrame]:
    """Both sides' frames, each area checked to lie on the table."""
    sides_t = r.table(data, "sides", "sides")
    sides = {}
    for side in SIDES:
        s = r.table(sides_t, side, f"sides.{side}")
        r.only(s, ("origin_m", "yaw_deg", "area_m"), f"sides.{side}")
        area = r.vector(s, "area_m", f"sides.{side}.area_m", 4, default=(0.2, 0.8, -0.45, 0.45))
        if not (area[0] < area[1] and area[2] < area[3]):
            raise r.fail(
                f"sides.{side}.area_m", f"expected [xmin, xmax, ymin, ymax], got {list(area)}"
            )
        sides[side] = SideFrame(
            name=side,
            origin_m=r.vector(s, "origin_m", f"sides.{side}.origin_m", 3),  # type: ignore[arg-type]
            yaw_rad=math.radians(r.number(s, "yaw_deg", f"sides.{side}.yaw_deg", default=0.0)),
            area_m=area,  # type: ignore[arg-type]
        )
    unknown_sides = set(sides_t) - set(SIDES)
    if unknown_sides:
        raise r.fail(
            f"sides.{sorted(unknown_sides)[0]}", f"unknown side (expected {', '.join(SIDES)})"
        )
    for side, frame in sides.items():
        off = off_table(table, sides, frame)
        if off is not None:
            raise r.fail(f"sides.{side}.area_m", f"corner {off} (world xy) lies off the table "
                         f"(size_m {list(table.size_m)}, centred between the sides' origins)")  # fmt: skip
    return sides


def _parse_cubes(r: TomlReader, data: dict) -> tuple[Cube, ...]:
    """The [[cubes]] in file order, names unique ignoring case."""
    cubes_raw = data.get("cubes")
    if not isinstance(cubes_raw, list) or not cubes_raw:
        raise r.fail("cubes", "expected a non-empty array of [[cubes]] tables")
    cubes: list[Cube] = []
    for i, c in enumerate(cubes_raw):
        key = f"cubes[{i}]"
        if not isinstance(c, dict):
            raise r.fail(key, "expected a table")
        r.only(c, ("name", "edge_m", "color"), key)
        cname = r.string(c, "name", f"{key}.name")
        problem = cube_name_problem(cname)
        if problem:
            raise r.fail(f"{key}.name", problem)
        if any(x.name.lower() == cname.lower() for x in cubes):
            raise r.fail(f"{key}.name", f"duplicate cube {cname!r} (names ignore case in PDDL)")
        edge = r.number(c, "edge_m", f"{key}.edge_m")
        if not 0.005 <= edge <= 0.5:
            raise r.fail(f"{key}.edge_m", f"edge {edge} m is outside 0.005..0.5 m")
        cubes.append(Cube(cname, edge, r.string(c, "color", f"{key}.color", default="#888888")))
    return tuple(cubes)


def parse_arrangement(
    data: dict, key: str, cube_edges: dict[str, float], side: SideFrame, r: TomlReader
) -> Arrangement:
    """Resolve ``{cube = {on = "table", xy_m = [x, y]} | {on = "other"} | {on = "table",
    beside = "other", side = "+y"} | {on = "table", pos_m = [x, y, z], quat_xyzw = [x, y, z,
    w]}}`` to poses."""
    placements = _parse_placements(data, key, cube_edges, r)
    # Two cubes on one cube, or a cycle of supports, is impossible.
    holders: dict[str, str] = {}
    for p in placements.values():
        if p.on != TABLE:
            if p.on in holders:
                raise r.fail(
                    f"{key}.{p.cube}.on",
                    f"{p.on!r} already carries {holders[p.on]!r}: two cubes in one place",
                )
            holders[p.on] = p.cube
    poses = _resolve_poses(placements, key, cube_edges, r)
    _check_table_placements(placements, key, cube_edges, side, r)
    _check_posed(placements, poses, key, cube_edges, side, r)
    ordered = tuple(placements[c] for c in cube_edges)
    return Arrangement(placements=ordered, poses=poses)


def _parse_placements(
    data: dict, key: str, cube_edges: dict[str, float], r: TomlReader
) -> dict[str, Placement]:
    """Each cube's placement as written, every cube placed once; a cube ``beside`` another
    gets its xy and yaw from that one (:func:`_resolve_beside`)."""
    known = ", ".join(cube_edges)
    placements: dict[str, Placement] = {}
    for cname, spec in data.items():
        ck = f"{key}.{cname}"
        if cname not in cube_edges:
            raise r.fail(ck, f"unknown cube {cname!r} (known: {known})")
        if not isinstance(spec, dict):
            raise r.fail(ck, 'expected a table such as {on = "table", xy_m = [0.4, 0.1]}')
        on = r.string(spec, "on", f"{ck}.on")
        if on != TABLE and on not in cube_edges:
            raise r.fail(f"{ck}.on", f"unknown cube {on!r} (known: {TABLE}, {known})")
        if on == cname:
            raise r.fail(f"{ck}.on", "a cube cannot rest on itself")
        extra = set(spec) - {"on", "xy_m", "yaw_deg", "beside", "side", "pos_m", "quat_xyzw"}
        if extra:
            raise r.fail(f"{ck}.{sorted(extra)[0]}", "unknown key (expected on, xy_m, yaw_deg, "
                         "beside and side, or pos_m and quat_xyzw)")  # fmt: skip
        if "pos_m" in spec or "quat_xyzw" in spec:
            placements[cname] = _parse_posed(spec, ck, cname, on, r)
            continue
        if "beside" in spec or "side" in spec:
            placements[cname] = _parse_beside(spec, ck, cname, on, cube_edges, r)
            continue
        xy = None
        if on == TABLE:
            xy = r.vector(spec, "xy_m", f"{ck}.xy_m", 2)
        elif "xy_m" in spec:
            raise r.fail(f"{ck}.xy_m", "a stacked cube takes its position from its support")
        yaw = math.radians(r.number(spec, "yaw_deg", f"{ck}.yaw_deg", default=0.0))
        placements[cname] = Placement(cname, on, xy, yaw)  # type: ignore[arg-type]

    missing = [c for c in cube_edges if c not in placements]
    if missing:
        raise r.fail(f"{key}.{missing[0]}", "missing: every cube must be placed")
    for p in placements.values():
        below = placements.get(p.on)
        if p.pose is None and below is not None and below.pose is not None:
            raise r.fail(f"{key}.{p.cube}.on", f"{p.on!r} is given by its pose: a cube resting "
                         "on it is given by its pose too (pos_m, quat_xyzw)")  # fmt: skip
        other = placements.get(p.beside or "")
        if other is not None and other.pose is not None:
            raise r.fail(f"{key}.{p.cube}.beside", f"{p.beside!r} is given by its pose: a cube "
                         "against it is given by its pose too (pos_m, quat_xyzw)")  # fmt: skip
    _resolve_beside(placements, key, cube_edges, r)
    return placements


def _parse_posed(spec: dict, ck: str, cname: str, on: str, r: TomlReader) -> Placement:
    """``{on = "table", pos_m = [x, y, z], quat_xyzw = [x, y, z, w]}``: the cube's whole pose
    in the side's frame (a scene as observed); ``on`` is what a person lifts it from."""
    for k in ("xy_m", "yaw_deg", "beside", "side"):
        if k in spec:
            raise r.fail(f"{ck}.{k}", "a cube given by its pose (pos_m, quat_xyzw) takes no "
                         "xy_m, yaw_deg, beside or side")  # fmt: skip
    pos = r.vector(spec, "pos_m", f"{ck}.pos_m", 3)
    q = r.vector(spec, "quat_xyzw", f"{ck}.quat_xyzw", 4)
    norm = math.sqrt(sum(v * v for v in q))
    if abs(norm - 1.0) > QUAT_NORM_TOL:
        raise r.fail(f"{ck}.quat_xyzw", f"not a unit quaternion (length {norm:.4f})")
    quat = tuple(v / norm for v in q)
    pose = Pose(pos, quat)  # type: ignore[arg-type]
    return Placement(cname, on, (pos[0], pos[1]), cube_yaw_rad(quat), pose=pose)


def _parse_beside(
    spec: dict, ck: str, cname: str, on: str, cube_edges: dict[str, float], r: TomlReader
) -> Placement:
    """``{on = "table", beside = "red", side = "+y"}`` as written (xy and yaw unresolved)."""
    if on != TABLE:
        raise r.fail(f"{ck}.beside", 'a cube placed beside another rests on the table (on = "table")')
    for k in ("xy_m", "yaw_deg"):
        if k in spec:
            raise r.fail(f"{ck}.{k}", "a cube placed beside another takes its position and yaw from it")
    for k in ("beside", "side"):
        if k not in spec:
            raise r.fail(f"{ck}.{k}", "missing: beside names a cube and side one of "
                         f"{', '.join(BESIDE_SIDES)}")  # fmt: skip
    other = r.string(spec, "beside", f"{ck}.beside")
    if other not in cube_edges:
        raise r.fail(f"{ck}.beside", f"unknown cube {other!r} (known: {', '.join(cube_edges)})")
    if other == cname:
        raise r.fail(f"{ck}.beside", "a cube cannot be placed beside itself")
    side = r.string(spec, "side", f"{ck}.side")
    if side not in BESIDE_SIDES:
        raise r.fail(f"{ck}.side", f"{side!r} is not a side (expected {', '.join(BESIDE_SIDES)})")
    return Placement(cname, TABLE, None, 0.0, beside=other, side=side)


def _resolve_beside(
    placements: dict[str, Placement], key: str, cube_edges: dict[str, float], r: TomlReader
) -> None:
    """Give each cube placed beside another its xy and yaw: faces touching and aligned,
    ``BESIDE_GAP_M`` apart, in the direction of ``side`` in the side's frame. The cube it is
    placed against must rest on the table with its faces along the frame's axes."""
    done: set[str] = set()

    def resolve(cname: str, chain: tuple[str, ...]) -> None:
        p = placements[cname]
        if p.beside is None or cname in done:
            return
        if cname in chain:
            raise r.fail(f"{key}.{cname}.beside", f"placement cycle {' -> '.join((*chain, cname))}")
        other = placements[p.beside]
        if other.on != TABLE:
            raise r.fail(f"{key}.{cname}.beside", f"{p.beside!r} rests on {other.on!r}: a cube "
                         "is placed beside one that rests on the table")  # fmt: skip
        resolve(p.beside, (*chain, cname))
        other = placements[p.beside]
        quarter = other.yaw_rad / (math.pi / 2)
        if abs(quarter - round(quarter)) > 1e-6:
            raise r.fail(f"{key}.{cname}.beside", f"{p.beside!r} is turned by "
                         f"{math.degrees(other.yaw_rad):g} degrees: beside needs its faces "
                         "along the frame's axes (a multiple of 90 degrees)")  # fmt: skip
        dx, dy = BESIDE_SIDES[p.side]  # type: ignore[index]
        dist = (cube_edges[cname] + cube_edges[p.beside]) / 2 + BESIDE_GAP_M
        ox, oy = other.xy_m  # type: ignore[misc]
        placements[cname] = replace(p, xy_m=(ox + dx * dist, oy + dy * dist), yaw_rad=other.yaw_rad)
        done.add(cname)

    for cname in list(placements):
        resolve(cname, ())


def _resolve_poses(
    placements: dict[str, Placement], key: str, cube_edges: dict[str, float], r: TomlReader
) -> dict[str, Pose]:
    """Each cube's pose: on the table at its xy, or centred on its support; a support cycle
    is refused."""
    poses: dict[str, Pose] = {}

    def resolve(cname: str, chain: tuple[str, ...]) -> Pose:
        if cname in poses:
            return poses[cname]
        if cname in chain:
            raise r.fail(f"{key}.{cname}.on", f"support cycle {' -> '.join((*chain, cname))}")
        p = placements[cname]
        half = cube_edges[cname] / 2
        if p.pose is not None:
            poses[cname] = p.pose
            return p.pose
        if p.on == TABLE:
            x, y = p.xy_m  # type: ignore[misc]
            pos = (x, y, half)
        else:
            below = resolve(p.on, (*chain, cname))
            bx, by, bz = below.position_m
            pos = (bx, by, bz + cube_edges[p.on] / 2 + half)
        pose = Pose(pos, tuple(float(v) for v in yaw_quat(p.yaw_rad)))  # type: ignore[arg-type]
        poses[cname] = pose
        return pose

    for cname in placements:
        resolve(cname, ())
    return poses


def _check_table_placements(
    placements: dict[str, Placement],
    key: str,
    cube_edges: dict[str, float],
    side: SideFrame,
    r: TomlReader,
) -> None:
    """Cubes on the table must lie in the side's area and must not overlap: two cubes not
    placed against each other stay far enough apart that neither could overlap the other
    however it is turned."""
    on_table = [p for p in placements.values() if p.on == TABLE and p.pose is None]
    xmin, xmax, ymin, ymax = side.area_m
    for p in on_table:
        x, y = p.xy_m  # type: ignore[misc]
        h = cube_edges[p.cube] / 2
        if not (xmin <= x - h and x + h <= xmax and ymin <= y - h and y + h <= ymax):
            raise r.fail(
                f"{key}.{p.cube}.xy_m",
                f"[{x}, {y}] lies outside the {side.name} side's area {list(side.area_m)}",
            )
    for i, a in enumerate(on_table):
        for b in on_table[i + 1 :]:
            if a.beside == b.cube or b.beside == a.cube:
                continue  # faces touching by construction, aligned: they cannot overlap
            reach = (cube_edges[a.cube] + cube_edges[b.cube]) / 2 * math.sqrt(2) + MIN_GAP_M
            dx = a.xy_m[0] - b.xy_m[0]  # type: ignore[index]
            dy = a.xy_m[1] - b.xy_m[1]  # type: ignore[index]
            if math.hypot(dx, dy) < reach:
                raise r.fail(
                    f"{key}.{b.cube}.xy_m",
                    f"{b.cube!r} and {a.cube!r} are {math.hypot(dx, dy):.3f} m apart: "
                    f"two cubes in one place (need {reach:.3f} m)",
                )


def _check_posed(
    placements: dict[str, Placement],
    poses: dict[str, Pose],
    key: str,
    cube_edges: dict[str, float],
    side: SideFrame,
    r: TomlReader,
) -> None:
    """A cube given by its pose lies over the side's area, not below the table, and shares
    no more than ``POSE_OVERLAP_M`` with any other cube (the separating-axis test)."""
    xmin, xmax, ymin, ymax = side.area_m
    posed = [p.cube for p in placements.values() if p.pose is not None]
    for c in posed:
        pose, half = poses[c], cube_edges[c] / 2
        x, y, _ = pose.position_m
        if not (xmin <= x <= xmax and ymin <= y <= ymax):
            raise r.fail(f"{key}.{c}.pos_m", f"[{x}, {y}] lies outside the {side.name} side's "
                         f"area {list(side.area_m)}")  # fmt: skip
        low = lowest_z(pose.position_m, pose.quat_xyzw, half)
        if low < -POSE_OVERLAP_M:
            raise r.fail(f"{key}.{c}.pos_m", f"its lowest corner is {-low * 1000:.1f} mm "
                         "below the table")  # fmt: skip
        on = placements[c].on
        if on != TABLE:
            below = poses[on]
            top = 2 * below.position_m[2] - lowest_z(below.position_m, below.quat_xyzw, cube_edges[on] / 2)
            if abs(low - top) > POSE_SUPPORT_M:
                raise r.fail(f"{key}.{c}.on", f"its lowest corner is {abs(low - top) * 1000:.1f} mm "
                             f"from the top of {on!r}: a cube on another rests on it")  # fmt: skip
        for d in cube_edges:
            if d == c or (d in posed and d < c):
                continue  # each pair of posed cubes once
            other = poses[d]
            shrink = POSE_OVERLAP_M / 2  # each cube by half: faces may share POSE_OVERLAP_M
            if boxes_overlap(pose.position_m, pose.quat_xyzw, half - shrink,
                             other.position_m, other.quat_xyzw, cube_edges[d] / 2 - shrink):  # fmt: skip
                raise r.fail(f"{key}.{c}.pos_m", f"{c!r} and {d!r} overlap by more than "
                             f"{POSE_OVERLAP_M * 1000:g} mm: two cubes in one place")  # fmt: skip


def off_table(table: Table, sides: dict[str, SideFrame], frame: SideFrame) -> str | None:
    """The first corner of ``frame``'s area (world xy, rounded) that lies off the table, or
    None. The table top is ``size_m`` (x, y) centred between the sides' origins."""
    origins = [f.origin_m for f in sides.values()]
    cx = sum(o[0] for o in origins) / len(origins)
    cy = sum(o[1] for o in origins) / len(origins)
    hx, hy = table.size_m[0] / 2, table.size_m[1] / 2
    xmin, xmax, ymin, ymax = frame.area_m
    for x, y in ((xmin, ymin), (xmin, ymax), (xmax, ymin), (xmax, ymax)):
        wx, wy, _ = frame.to_world((x, y, 0.0))
        if abs(wx - cx) > hx + 1e-9 or abs(wy - cy) > hy + 1e-9:
            return f"[{wx:.3f}, {wy:.3f}]"
    return None
