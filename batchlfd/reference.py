"""NumPy reference of the predicate kernel (:mod:`batchlfd.kernels.predicates`).

Same formulas, same float32 arithmetic, vectorised over the batch; used by the property
tests and as the "NumPy" row of the benchmark. Shapes as in the kernel.
"""

from __future__ import annotations

import numpy as np

from batchlfd.config import DEFAULT_THRESHOLDS, Thresholds
from batchlfd.symbols import PredicateTables

HELD_NONE = -1
HELD_UNKNOWN = -2
f32 = np.float32


def aabb_half_extent(quat: np.ndarray, half_edge: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions, (...,) half edges -> (..., 3) AABB half extents."""
    x, y, z, w = (quat[..., k] for k in range(4))
    two, one = f32(2.0), f32(1.0)
    r00 = one - two * (y * y + z * z)
    r01 = two * (x * y - z * w)
    r02 = two * (x * z + y * w)
    r10 = two * (x * y + z * w)
    r11 = one - two * (x * x + z * z)
    r12 = two * (y * z - x * w)
    r20 = two * (x * z - y * w)
    r21 = two * (y * z + x * w)
    r22 = one - two * (x * x + y * y)
    return np.stack(
        [
            (np.abs(r00) + np.abs(r01) + np.abs(r02)) * half_edge,
            (np.abs(r10) + np.abs(r11) + np.abs(r12)) * half_edge,
            (np.abs(r20) + np.abs(r21) + np.abs(r22)) * half_edge,
        ],
        axis=-1,
    )


def evaluate_reference(
    edges_m: np.ndarray,
    cube_pos_m: np.ndarray,
    cube_quat_xyzw: np.ndarray,
    hand_pos_m: np.ndarray | None = None,
    hand_closed: np.ndarray | None = None,
    held: np.ndarray | None = None,
    robot_base_m=(0.0, 0.0, 0.0),
    thresholds: Thresholds = DEFAULT_THRESHOLDS,
) -> PredicateTables:
    t = thresholds
    p = np.asarray(cube_pos_m, f32)
    q = np.asarray(cube_quat_xyzw, f32)
    batch, n, _ = p.shape
    half = (np.asarray(edges_m, f32) / f32(2))[None, :]
    h = aabb_half_extent(q, half)  # (B, n, 3)
    tol, omin = f32(t.contact_tol_m), f32(t.overlap_min_m)
    bottom = p[..., 2] - h[..., 2]
    top = p[..., 2] + h[..., 2]

    if hand_pos_m is None:
        hand_pos_m = np.zeros((batch, 3), f32)
    if hand_closed is None:
        hand_closed = np.zeros(batch, np.int32)
    if held is None:
        held = np.full(batch, HELD_NONE, np.int32)
    hand = np.asarray(hand_pos_m, f32)
    held = np.asarray(held, np.int32)
    closed = np.asarray(hand_closed) != 0
    d = p - hand[:, None, :]
    dsq = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]
    radius_sq = f32(f32(t.grasp_radius_m) ** 2)
    dmask = np.where(dsq <= radius_sq, dsq, np.inf)
    nearest = np.where(np.isfinite(dmask).any(axis=1), np.argmin(dmask, axis=1), -1)
    grasp = np.where(held >= 0, held, np.where(held == HELD_UNKNOWN, nearest, -1))
    grasp = np.where(closed, grasp, -1)
    grasped = grasp[:, None] == np.arange(n)[None, :]

    r = p - np.asarray(robot_base_m, f32)
    rsq = r[..., 0] * r[..., 0] + r[..., 1] * r[..., 1] + r[..., 2] * r[..., 2]
    reach_sq, min_sq = f32(f32(t.reach_m) ** 2), f32(f32(t.min_reach_m) ** 2)
    reachable = (rsq <= reach_sq) & (rsq >= min_sq)
    on_table = np.abs(bottom) <= tol

    # Pair quantities [b, i, j].
    pi, pj = p[:, :, None, :], p[:, None, :, :]
    hi, hj = h[:, :, None, :], h[:, None, :, :]
    gap = np.abs(pi - pj) - (hi + hj)
    eye = np.eye(n, dtype=bool)[None]
    touch = (gap <= tol).all(axis=-1) & ~eye
    ov = ((hi[..., :2] + hj[..., :2]) - np.abs(pi[..., :2] - pj[..., :2]) >= omin).all(axis=-1)
    zi, zj = p[:, :, None, 2], p[:, None, :, 2]
    bot_i, top_j = bottom[:, :, None], top[:, None, :]
    cand = ov & (bot_i >= top_j - tol) & (zi > zj) & ~eye
    # k between i and j: ov[i,k] & ov[k,j] & bottom_i >= top_k - tol & bottom_k >= top_j - tol
    ov_ik = ov[:, :, :, None]  # [b, i, k, 1]
    ov_kj = ov[:, None, :, :]  # [b, 1, k, j]
    c1 = (bottom[:, :, None] >= top[:, None, :] - tol)[:, :, :, None]  # bottom_i >= top_k - tol
    c2 = (bottom[:, :, None] >= top[:, None, :] - tol)[:, None, :, :]  # bottom_k >= top_j - tol
    idx = np.arange(n)
    not_ij = (idx[None, :, None] != idx[:, None, None]) & (idx[None, :, None] != idx[None, None, :])
    # not_ij[i, k, j]: k != i and k != j
    between = (ov_ik & ov_kj & c1 & c2 & not_ij[None]).any(axis=2)
    above = cand & ~between
    # j rests on i -> i not interactable: touch[i,j] & ov[i,j] & bottom_j >= top_i - tol & z_j > z_i
    rests = touch & ov & (bottom[:, None, :] >= top[:, :, None] - tol) & (zj > zi)
    interactable = ~rests.any(axis=2)
    return PredicateTables(
        interactable=interactable,
        grasped=grasped,
        reachable=reachable,
        on_table=on_table,
        above=above,
        in_touch=touch,
        gripper_empty=grasp < 0,
    )


def evaluate_python_loop(
    edges_m,
    cube_pos_m,
    cube_quat_xyzw,
    hand_pos_m=None,
    hand_closed=None,
    held=None,
    robot_base_m=(0.0, 0.0, 0.0),
    thresholds: Thresholds = DEFAULT_THRESHOLDS,
) -> PredicateTables:
    """Per-object querying with plain Python floats, one configuration and one object (or
    pair) at a time, as the thesis's world model queried its objects: the benchmark's
    baseline. Same definitions as the kernel (float64 here, so only use it off boundaries).
    """
    batch, n = len(cube_pos_m), len(edges_m)
    out = {
        "interactable": np.zeros((batch, n), bool),
        "grasped": np.zeros((batch, n), bool),
        "reachable": np.zeros((batch, n), bool),
        "on_table": np.zeros((batch, n), bool),
        "above": np.zeros((batch, n, n), bool),
        "in_touch": np.zeros((batch, n, n), bool),
        "gripper_empty": np.zeros(batch, bool),
    }
    for b in range(batch):
        pos = [tuple(float(v) for v in cube_pos_m[b][i]) for i in range(n)]
        h = [_half_extent_py(cube_quat_xyzw[b][i], edges_m[i] / 2) for i in range(n)]
        grasp = _grasp_py(b, hand_pos_m, hand_closed, held, pos, thresholds)
        out["gripper_empty"][b] = grasp < 0
        for i in range(n):
            out["grasped"][b, i] = grasp == i
            rsq = sum((pos[i][k] - robot_base_m[k]) ** 2 for k in range(3))
            out["reachable"][b, i] = thresholds.min_reach_m**2 <= rsq <= thresholds.reach_m**2
            out["on_table"][b, i] = abs(pos[i][2] - h[i][2]) <= thresholds.contact_tol_m
            _pair_predicates_py(out, b, i, pos, h, thresholds)
    return PredicateTables(**out)


def _half_extent_py(quat_xyzw, half_edge) -> tuple:
    """One cube's AABB half extents (x, y, z), as :func:`aabb_half_extent`."""
    x, y, z, w = (float(v) for v in quat_xyzw)
    e = half_edge
    return (
        (abs(1 - 2 * (y * y + z * z)) + abs(2 * (x * y - z * w)) + abs(2 * (x * z + y * w))) * e,
        (abs(2 * (x * y + z * w)) + abs(1 - 2 * (x * x + z * z)) + abs(2 * (y * z - x * w))) * e,
        (abs(2 * (x * z - y * w)) + abs(2 * (y * z + x * w)) + abs(1 - 2 * (x * x + y * y))) * e,
    )


def _grasp_py(b: int, hand_pos_m, hand_closed, held, pos: list, t: Thresholds) -> int:
    """The cube grasped in configuration `b`, or -1: the known held cube while the hand is
    closed, or for HELD_UNKNOWN the nearest cube within the grasp radius."""
    grasp = -1
    if hand_closed is not None and hand_closed[b]:
        hb = -1 if held is None else int(held[b])
        if hb >= 0:
            grasp = hb
        elif hb == HELD_UNKNOWN:
            best = float("inf")
            for i in range(len(pos)):
                dsq = sum((pos[i][k] - float(hand_pos_m[b][k])) ** 2 for k in range(3))
                if dsq <= t.grasp_radius_m**2 and dsq < best:
                    best, grasp = dsq, i
    return grasp


def _pair_predicates_py(out: dict, b: int, i: int, pos: list, h: list, t: Thresholds) -> None:
    """in_touch[b, i, :], above[b, i, :] and interactable[b, i] of cube i in configuration b,
    against every other cube j one pair at a time."""
    tol, omin, n = t.contact_tol_m, t.overlap_min_m, len(pos)

    def overlap(i, j):
        return all(h[i][k] + h[j][k] - abs(pos[i][k] - pos[j][k]) >= omin for k in range(2))

    free = True
    for j in range(n):
        if i == j:
            continue
        touch = all(abs(pos[i][k] - pos[j][k]) - (h[i][k] + h[j][k]) <= tol for k in range(3))
        out["in_touch"][b, i, j] = touch
        ov = overlap(i, j)
        if (
            touch
            and ov
            and pos[j][2] - h[j][2] >= pos[i][2] + h[i][2] - tol
            and pos[j][2] > pos[i][2]
        ):
            free = False
        if ov and pos[i][2] - h[i][2] >= pos[j][2] + h[j][2] - tol and pos[i][2] > pos[j][2]:
            out["above"][b, i, j] = not any(
                k not in (i, j)
                and overlap(i, k)
                and overlap(k, j)
                and pos[i][2] - h[i][2] >= pos[k][2] + h[k][2] - tol
                and pos[k][2] - h[k][2] >= pos[j][2] + h[j][2] - tol
                for k in range(n)
            )
    out["interactable"][b, i] = free
