"""The executor's per-world state, and where a released cube goes."""

from __future__ import annotations

import numpy as np

from batchlfd.plan.solve import PlanStep
from batchlfd.scene import cube_yaw_rad

# Where a Release may put a cube on the table (robot frame: xmin, xmax, ymin, ymax) [m].
RELEASE_AREA_M = (0.3, 0.65, -0.35, 0.35)


def release_spots(cube_count: int, area_m=RELEASE_AREA_M, spacing_m: float = 0.1) -> np.ndarray:
    xs = np.arange(area_m[0], area_m[1] + 1e-9, spacing_m)
    ys = np.arange(area_m[2], area_m[3] + 1e-9, spacing_m)
    return np.array([(x, y) for x in xs for y in ys])


def free_spot(spots: np.ndarray, cube_xy: np.ndarray, clearance_m: float) -> np.ndarray:
    """The first spot at least ``clearance_m`` from every cube's xy (a clean table place)."""
    d = np.linalg.norm(spots[:, None, :] - cube_xy[None, :, :], axis=2).min(axis=1)
    ok = np.flatnonzero(d >= clearance_m)
    return spots[ok[0]] if len(ok) else spots[int(np.argmax(d))]


def release_against(schema) -> int | None:
    """Which parameter of a learned Release its cube ends against: the first cube ``p`` whose
    contact with the released cube (``is_in_touch(?x, p)``) the action adds while ``p`` rests
    on the table; None for a Release that puts its cube on a free spot."""
    if schema.skill != "release":
        return None
    x = schema.parameters[0][0]
    on_table = {args[0] for pred, args, value in schema.preconditions if pred == "is_on_table" and value}
    for k, (name, _) in enumerate(schema.parameters[1:], 1):
        if ("is_in_touch", (x, name), True) in schema.effects and name in on_table:
            return k
    return None


def against_spot(cube_xy: np.ndarray, cube_quat_xyzw: np.ndarray, edges_m: np.ndarray, a: int, b: int,
                 gap_m: float = 0.0015, area_m=RELEASE_AREA_M) -> np.ndarray:  # fmt: skip
    """Where cube `a` stands on the table against cube `b`: in front of the face of b (one
    of four, b's yaw from its quaternion) whose spot is in `area_m` and farthest from every
    other cube, `gap_m` from that face. The arm's Release takes the face from it and puts the
    cube against b's true pose, `SimConfig.beside_gap_m` from it."""
    normals = cube_yaw_rad(cube_quat_xyzw[b]) + np.arange(4) * np.pi / 2
    reach = (edges_m[a] + edges_m[b]) / 2 + gap_m
    spots = cube_xy[b] + reach * np.stack([np.cos(normals), np.sin(normals)], axis=1)
    others = np.delete(cube_xy, [a, b], axis=0)
    room = np.linalg.norm(spots[:, None] - others[None], axis=2).min(axis=1) if len(others) else np.ones(4)
    inside = (spots[:, 0] >= area_m[0]) & (spots[:, 0] <= area_m[1]) & (spots[:, 1] >= area_m[2]) & (spots[:, 1] <= area_m[3])
    return spots[int(np.argmax(room + 10.0 * inside))]


DOUBT_PRE = 1
DOUBT_POST = 2


class Slots:
    """The executor's per-world state: (W,) arrays, one entry per world, a slot that runs
    one rollout after another (`rollout`: the index of its log)."""

    def __init__(self, w_count: int, step_count: int) -> None:
        self.rollout = np.arange(w_count)
        self.active = np.ones(w_count, bool)
        self.busy = np.zeros(w_count, bool)  # a skill is commanded and not yet judged
        self.started = np.zeros(w_count, np.int64)  # step count at its command
        self.born = np.full(w_count, step_count, np.int64)  # step count at its rollout's start
        self.plans: list[tuple[PlanStep, ...] | None] = [None] * w_count
        self.step = np.zeros(w_count, int)
        self.need_plan = np.ones(w_count, bool)
        self.unsolvable_seen = np.zeros(w_count, int)
        # The replan budget: replans since the goal last came closer, and the most goal
        # atoms an observation has shown since the rollout's last setback (-1: not looked
        # yet).
        self.stalled = np.zeros(w_count, int)
        self.closest = np.full(w_count, -1)
        self.unsolvable_since = np.full(w_count, -1)  # step count when the dead end was first seen
        self.look_at = np.full(w_count, -1, np.int64)  # a waiting world's next look (step count)
        # A check that failed on one look and waits for a second before it is believed:
        # DOUBT_PRE or DOUBT_POST (0: none), and what the first look found.
        self.doubt = np.zeros(w_count, np.int8)
        self.first_look: list[list[str]] = [[] for _ in range(w_count)]
        # A world that holds still while a planner call for its observed state runs (the
        # replan it stands for is counted once, when it was asked).
        self.pending = np.zeros(w_count, bool)
        self.due = np.ones(w_count, bool)  # worlds to observe and decide for at this step
        self.ended = np.zeros(w_count, bool)  # among them, those whose action has just ended
        # The commands decided at this step, sent together before the next physics step.
        self.kind = np.zeros(w_count, np.int32)
        self.cube_a = np.zeros(w_count, np.int32)
        self.cube_b = np.zeros(w_count, np.int32)
        self.place = np.zeros((w_count, 2), np.float32)
        # Each world's perturbation events of its current action, completed when it ends.
        self.armed: list[list[dict]] = [[] for _ in range(w_count)]

    def start(self, worlds: np.ndarray, ids: np.ndarray, step_count: int) -> None:
        """Worlds `worlds` begin rollouts `ids` (log indices)."""
        self.rollout[worlds] = ids
        self.active[worlds], self.busy[worlds] = True, False
        self.need_plan[worlds], self.due[worlds] = True, True
        self.step[worlds], self.unsolvable_seen[worlds], self.unsolvable_since[worlds] = 0, 0, -1
        self.doubt[worlds], self.stalled[worlds], self.closest[worlds] = 0, 0, -1
        self.pending[worlds] = False
        self.look_at[worlds], self.born[worlds] = -1, step_count
        for w in worlds:
            self.plans[w] = None
            self.armed[w] = []

    def clear_commands(self) -> None:
        self.kind[:], self.cube_a[:], self.cube_b[:], self.place[:] = 0, 0, 0, 0
