"""Predicate kernels that only ``bench predicates`` times: the experimental two-pass kernel
(packed layout), a pass that writes every AABB to a scratch array, then one thread per row,
and :class:`RowsEvaluator`, which launches it. No device uses it by default; definitions:
:mod:`batchlfd.kernels.predicates`."""

# ruff: noqa: UP018  -- Warp kernels declare dynamic loop variables as float(...), bool(False).

from __future__ import annotations

import numpy as np
import warp as wp

from batchlfd.config import DEFAULT_THRESHOLDS, Thresholds
from batchlfd.kernels.evaluator import PredicateEvaluator
from batchlfd.kernels.predicates import HELD_UNKNOWN, aabb_half_extent, unary_bits
from batchlfd.kernels.predicates_tile import candidate, grasp_mode, row_pair_bits


@wp.kernel(enable_backward=False)
def aabb_half_extents(
    cube_half_edge: wp.array(dtype=float),
    cube_quat_in: wp.array2d(dtype=wp.quat),
    half_out: wp.array2d(dtype=wp.vec3),
):
    """Pass 1 of the two-pass kernel: each cube's AABB half extents, once."""
    b, i = wp.tid()
    half_out[b, i] = aabb_half_extent(cube_quat_in[b, i], cube_half_edge[i])


@wp.kernel(enable_backward=False)
def evaluate_predicates_rows(
    # Model:
    robot_base: wp.vec3,
    reach_sq: float,
    min_reach_sq: float,
    contact_tol: float,
    overlap_min: float,
    grasp_radius_sq: float,
    # Data in:
    cube_pos_in: wp.array2d(dtype=wp.vec3),
    half_in: wp.array2d(dtype=wp.vec3),
    hand_pos_in: wp.array(dtype=wp.vec3),
    hand_closed_in: wp.array(dtype=wp.int32),
    held_in: wp.array(dtype=wp.int32),
    # Data out:
    unary_out: wp.array2d(dtype=wp.uint8),
    above_out: wp.array2d(dtype=wp.uint32),
    in_touch_out: wp.array2d(dtype=wp.uint32),
    gripper_empty_out: wp.array(dtype=wp.uint8),
):
    """Pass 2 of the two-pass kernel, dim=(batch, n): row i of configuration b from the
    positions and the half extents of pass 1 (the n threads of a configuration read the
    same cube at the same step, so the loads broadcast). C(k, j) for the k in C(i, .) is
    recomputed (few k: only cubes below i in xy contact)."""
    b, i = wp.tid()
    n = cube_pos_in.shape[1]
    pi = cube_pos_in[b, i]
    hi = half_in[b, i]
    grasp = grasp_mode(b, hand_closed_in, held_in)
    search = grasp == HELD_UNKNOWN
    if search:
        grasp = -1
    hand = hand_pos_in[b]
    best = float(3.0e38)
    touch = wp.uint32(0)
    cand = wp.uint32(0)
    lower = wp.uint32(0)
    rested = bool(False)
    for j in range(n):
        pj = cube_pos_in[b, j]
        if search:
            dx = pj[0] - hand[0]
            dy = pj[1] - hand[1]
            dz = pj[2] - hand[2]
            dsq = dx * dx + dy * dy + dz * dz
            if dsq <= grasp_radius_sq and dsq < best:
                best = dsq
                grasp = j
        if j != i:
            bits = row_pair_bits(pi, hi, pj, half_in[b, j], contact_tol, overlap_min)
            bit = wp.uint32(1) << wp.uint32(j)
            if (bits & 1) != 0:
                touch = touch | bit
            if (bits & 2) != 0:
                cand = cand | bit
            if (bits & 4) != 0:
                lower = lower | bit
            if (bits & 8) != 0:
                rested = True
    if i == 0:
        gripper_empty_out[b] = wp.uint8(grasp < 0)
    unary_out[b, i] = unary_bits(
        i, pi, hi, grasp, rested, robot_base, reach_sq, min_reach_sq, contact_tol
    )
    in_touch_out[b, i] = touch
    above = lower
    if above != wp.uint32(0):
        for k in range(n):
            if (cand & (wp.uint32(1) << wp.uint32(k))) != wp.uint32(0):
                pk = cube_pos_in[b, k]
                hk = half_in[b, k]
                for j in range(n):
                    bit = wp.uint32(1) << wp.uint32(j)
                    # Nested: Warp evaluates both operands of "and", so this skips the test.
                    if (above & bit) != wp.uint32(0) and j != k:  # noqa: SIM102
                        if candidate(pk, hk, cube_pos_in[b, j], half_in[b, j], contact_tol,
                                     overlap_min):  # fmt: skip
                            above = above & ~bit
    above_out[b, i] = above


def launch_rows_packed(model: tuple, inputs: tuple, outputs: tuple, device: str,
                       scratch=None, record_cmd: bool = False):  # fmt: skip
    """The two-pass kernel (arguments as
    :func:`batchlfd.kernels.predicates_tile.launch_tiled_packed`): pass 1 writes the
    (batch, n) vec3 half extents to `scratch` (allocated when None or of another shape),
    pass 2 the packed tables. Returns the scratch array for reuse and, with `record_cmd`
    (then nothing runs), the two recorded launches, in order."""
    pos, quat, hand, closed, held = inputs
    batch, n = pos.shape
    if n > 32:
        raise ValueError(f"the packed layout takes up to 32 cubes, not {n}")
    if scratch is None or scratch.shape != (batch, n):
        scratch = wp.empty((batch, n), dtype=wp.vec3, device=device)
    first = wp.launch(aabb_half_extents, dim=(batch, n), inputs=[model[0], quat],
                      outputs=[scratch], device=device, record_cmd=record_cmd)  # fmt: skip
    second = wp.launch(
        evaluate_predicates_rows,
        dim=(batch, n),
        inputs=[*model[1:], pos, scratch, hand, closed, held],
        outputs=list(outputs),
        device=device,
        record_cmd=record_cmd,
    )
    return (scratch, [first, second]) if record_cmd else scratch


class RowsEvaluator(PredicateEvaluator):
    """:class:`PredicateEvaluator` (packed layout, up to 32 cubes) whose :meth:`launch` runs
    the two-pass kernel; buffers, recorded launches and tables are the evaluator's.
    ``threads`` reads "rows". Raises ValueError for the bytes layout or above 32 cubes."""

    def __init__(
        self,
        edges_m: np.ndarray,
        robot_base_m=(0.0, 0.0, 0.0),
        thresholds: Thresholds = DEFAULT_THRESHOLDS,
        device: str | None = "cpu",
        layout: str = "auto",
    ) -> None:
        if layout not in ("auto", "packed"):
            raise ValueError(
                f"threads 'rows' is not available for layout {layout!r} and {len(edges_m)} cubes"
            )
        # "cube" takes the packed layout for any cube count it allows; _record replaces its launch.
        super().__init__(edges_m, robot_base_m, thresholds, device, layout="packed", threads="cube")
        self.threads = "rows"
        self._scratch = None  # pass 1's (batch, cube_count) AABB half extents

    def _record(self, inputs: tuple) -> list:
        self._scratch, cmds = launch_rows_packed(
            (self._half, *self._params), inputs, self.out_packed, self.device, self._scratch,
            record_cmd=True,
        )
        return cmds

    def kernels(self) -> list[tuple[str, object, int | None]]:
        return [("aabb", aabb_half_extents, None), ("rows", evaluate_predicates_rows, None)]
