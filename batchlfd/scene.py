"""The typed world model: cubes, poses, the table, the robot and the two workspace sides.

Every length is in metres, every angle in radians unless a name says otherwise. Each side
(human, robot) has its own workspace frame: origin on the table surface at the (real or
virtual) robot base, z up. Predicates are evaluated in a side's own frame, so the same
arrangement on either side yields the same symbols.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

TABLE = "table"
GRIPPER = "gripper"
SIDES = ("human", "robot")


@dataclass(frozen=True)
class Pose:
    """A rigid pose: position (m) and unit quaternion (x, y, z, w)."""

    position_m: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Cube:
    """A coloured cube: its name is its colour and its symbol on both sides."""

    name: str
    edge_m: float
    color: str = "#888888"


@dataclass(frozen=True)
class Table:
    """The table top: z = 0 in each side frame; ``height_m`` is its height in the world."""

    size_m: tuple[float, float]
    height_m: float = 0.75


@dataclass(frozen=True)
class Robot:
    """The robot mounted at ``base_m`` in the robot-side frame; ``description`` is a shipped
    robot's name or the path of its robot table (`batchlfd.robots`)."""

    model: str = "Doosan A0509"
    base_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    reach_m: float = 0.9
    description: str = "a0509"


@dataclass(frozen=True)
class SideFrame:
    """Where a side's workspace frame sits in the world: origin (m) and yaw about z (rad)."""

    name: str
    origin_m: tuple[float, float, float]
    yaw_rad: float = 0.0
    # The area of the table that belongs to this side, in the side frame: (xmin, xmax, ymin, ymax).
    area_m: tuple[float, float, float, float] = (0.2, 0.8, -0.45, 0.45)

    def to_side(self, world_pos_m: np.ndarray) -> np.ndarray:
        """World positions (..., 3) to this side's frame."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        d = np.asarray(world_pos_m, dtype=np.float64) - np.asarray(self.origin_m)
        out = np.empty_like(d)
        out[..., 0] = c * d[..., 0] + s * d[..., 1]
        out[..., 1] = -s * d[..., 0] + c * d[..., 1]
        out[..., 2] = d[..., 2]
        return out

    def to_world(self, side_pos_m: np.ndarray) -> np.ndarray:
        """Side-frame positions (..., 3) to the world."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        p = np.asarray(side_pos_m, dtype=np.float64)
        out = np.empty_like(p)
        out[..., 0] = c * p[..., 0] - s * p[..., 1] + self.origin_m[0]
        out[..., 1] = s * p[..., 0] + c * p[..., 1] + self.origin_m[1]
        out[..., 2] = p[..., 2] + self.origin_m[2]
        return out

    def quat_to_side(self, world_quat_xyzw: np.ndarray) -> np.ndarray:
        """World orientations (..., 4) to this side's frame (rotate by -yaw about z)."""
        return quat_mul(yaw_quat(-self.yaw_rad), np.asarray(world_quat_xyzw, dtype=np.float64))

    def quat_to_world(self, side_quat_xyzw: np.ndarray) -> np.ndarray:
        return quat_mul(yaw_quat(self.yaw_rad), np.asarray(side_quat_xyzw, dtype=np.float64))


# Unit directions in a side's workspace frame of a cube placed against another.
BESIDE_SIDES = {"+x": (1.0, 0.0), "-x": (-1.0, 0.0), "+y": (0.0, 1.0), "-y": (0.0, -1.0)}


@dataclass(frozen=True)
class Placement:
    """Where an arrangement puts one cube: on the table at ``xy_m`` or on another cube.

    A cube on the table may be placed against another one instead (``beside`` names that
    cube, ``side`` one of ``BESIDE_SIDES``): faces touching and aligned; ``xy_m`` and
    ``yaw_rad`` are then the resolved ones.

    A cube may be given by its whole ``pose`` instead (a scene as observed: a cube may lean,
    tilted, against others); ``on`` then names what a person lifts it from, and ``xy_m`` and
    ``yaw_rad`` are the pose's."""

    cube: str
    on: str
    xy_m: tuple[float, float] | None = None
    yaw_rad: float = 0.0
    beside: str | None = None
    side: str | None = None
    pose: Pose | None = None


@dataclass(frozen=True)
class Arrangement:
    """Cubes of one side, resolved to poses in that side's frame."""

    placements: tuple[Placement, ...]
    poses: Mapping[str, Pose] = field(default_factory=dict)

    def support_of(self, cube: str) -> str:
        for p in self.placements:
            if p.cube == cube:
                return p.on
        raise KeyError(cube)

    def stacks(self) -> list[list[str]]:
        """Towers bottom-up, e.g. [['red', 'blue'], ['green']]."""
        above = {p.on: p.cube for p in self.placements if p.on != TABLE}
        towers = []
        for p in self.placements:
            if p.on == TABLE:
                tower = [p.cube]
                while tower[-1] in above:
                    tower.append(above[tower[-1]])
                towers.append(tower)
        return towers

    def positions(self, cube_names: tuple[str, ...]) -> np.ndarray:
        """(cube_count, 3) positions in the order of ``cube_names``."""
        return np.array([self.poses[n].position_m for n in cube_names], dtype=np.float64)

    def quats(self, cube_names: tuple[str, ...]) -> np.ndarray:
        return np.array([self.poses[n].quat_xyzw for n in cube_names], dtype=np.float64)


def cube_yaw_rad(q) -> float:
    """A cube's yaw about z from its quaternion (x, y, z, w), folded into [-45, 45) degrees:
    a cube looks the same every quarter turn."""
    x, y, z, w = (float(v) for v in q)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    quarter = math.pi / 2
    return (yaw + quarter / 2) % quarter - quarter / 2


def quat_matrix(q) -> np.ndarray:
    """The rotation matrix (3, 3) of a unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def boxes_overlap(pa, qa, half_a: float, pb, qb, half_b: float) -> bool:
    """Whether two cubes (centres, quaternions x, y, z, w, half edges) share volume: the
    separating-axis test over their 15 axes (faces and edge pairs)."""
    ra, rb = quat_matrix(qa), quat_matrix(qb)
    d = np.asarray(pb, float) - np.asarray(pa, float)
    axes = [*ra.T, *rb.T, *(np.cross(u, v) for u in ra.T for v in rb.T)]
    for axis in axes:
        n = float(np.linalg.norm(axis))
        if n < 1e-9:
            continue  # parallel edges: their faces' axes decide
        axis = axis / n
        reach = half_a * np.abs(ra.T @ axis).sum() + half_b * np.abs(rb.T @ axis).sum()
        if abs(float(d @ axis)) >= reach:
            return False
    return True


def upright(q) -> np.ndarray:
    """A cube's quaternion (x, y, z, w) stood upright: its turn about z only."""
    z, w = float(q[2]), float(q[3])
    n = math.hypot(z, w)
    return np.array([0.0, 0.0, 0.0, 1.0]) if n < 1e-12 else np.array([0.0, 0.0, z / n, w / n])


# A cube turned about more than z by more than this is tilted (less is a settled cube's
# noise: simulation leaves resting cubes a few hundredths of a degree off).
TILT_RAD = math.radians(1.0)


def is_tilted(q) -> bool:
    """Whether a cube's quaternion (x, y, z, w) tilts it by more than ``TILT_RAD``."""
    return 2.0 * math.asin(min(1.0, math.hypot(float(q[0]), float(q[1])))) > TILT_RAD


# A cube this close to another touches it for leaning: it leans on it, or is propped by it.
LEANS_ON_M = 0.003


def leaning_on(pos_m: np.ndarray, quat_xyzw: np.ndarray, half_m: np.ndarray, i: int,
               within_m: float = LEANS_ON_M) -> list[int]:  # fmt: skip
    """The tilted cubes standing on the table by an edge (lowest corner within `within_m`
    of it) that touch cube ``i`` (within ``within_m``): they lean on it, and fall flat once
    it is taken away."""
    return [j for j in range(len(pos_m)) if j != i and is_tilted(quat_xyzw[j])
            and lowest_z(pos_m[j], quat_xyzw[j], half_m[j]) <= within_m
            and boxes_overlap(pos_m[i], quat_xyzw[i], half_m[i] + within_m,
                              pos_m[j], quat_xyzw[j], half_m[j])]  # fmt: skip


def lowest_z(pos, q, half: float) -> float:
    """The height of a cube's lowest corner."""
    return float(pos[2]) - half * float(np.abs(quat_matrix(q)[2]).sum())


def yaw_quat(yaw_rad: float) -> np.ndarray:
    return np.array([0.0, 0.0, math.sin(yaw_rad / 2), math.cos(yaw_rad / 2)])


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) quaternions in (x, y, z, w) order."""
    ax, ay, az, aw = np.moveaxis(np.broadcast_to(a, np.broadcast_shapes(a.shape, b.shape)), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.broadcast_to(b, np.broadcast_shapes(a.shape, b.shape)), -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


@dataclass(frozen=True)
class Request:
    """A demonstration the robot asks for (``batchlfd refine`` writes them): from the named
    start, reach the goal of the same name; ``show`` says in a sentence what to show,
    ``situation`` what the robot could not handle, ``seen`` how often it was met."""

    goal: str
    start: str
    show: str
    situation: str = ""
    seen: int = 0


@dataclass(frozen=True)
class Scenario:
    """A complete set-up: cubes, table, robot, the two sides, start arrangements and goals.

    ``starts`` are further named start arrangements (each valid on both sides); a goal with
    a ``requests`` entry starts from that request's start (:meth:`for_goal`)."""

    name: str
    cubes: tuple[Cube, ...]
    table: Table
    robot: Robot
    sides: Mapping[str, SideFrame]
    robot_start: Arrangement
    human_start: Arrangement
    goals: Mapping[str, Arrangement]
    perturbation_presets: Mapping[str, str] = field(default_factory=dict)
    description: str = ""
    source: str = ""
    starts: Mapping[str, Arrangement] = field(default_factory=dict)
    requests: Mapping[str, Request] = field(default_factory=dict)

    def for_goal(self, goal: str) -> Scenario:
        """The scenario as goal `goal` is run from: both sides start from its request's
        start when it has one, else as they are."""
        req = self.requests.get(goal)
        if req is None:
            return self
        start = self.starts[req.start]
        return replace(self, robot_start=start, human_start=start)

    @property
    def cube_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.cubes)

    @property
    def edges_m(self) -> np.ndarray:
        return np.array([c.edge_m for c in self.cubes], dtype=np.float64)

    def cube(self, name: str) -> Cube:
        for c in self.cubes:
            if c.name == name:
                return c
        raise KeyError(name)
