"""The tiled predicate kernel (packed layout, up to 32 cubes): one block per group of whole
configurations, their AABBs in shared memory; the default on CUDA from 9 to 32 cubes. Also the
row helpers it shares with the experimental two-pass kernel. Definitions:
:mod:`batchlfd.kernels.predicates`."""

from __future__ import annotations

import warp as wp

from batchlfd.kernels.predicates import (
    HELD_UNKNOWN,
    aabb_half_extent,
    unary_bits,
)

# -- one thread per row, cube data shared ------------------------------------------------------
#
# Two packed-layout kernels that keep few values live per thread: thread (b, i) computes row i
# of configuration b (like the per-cube kernel) but reads the other cubes' AABBs instead of
# recomputing them from their quaternions, and "directly above" comes from the bit masks
# C(i, .) of the per-config kernel: above(i, j) = C(i, j), z_i > z_j, and bit j is clear in
# the OR of C(k, .) over the k in C(i, .) (k = i is not in C(i, .), and C(j, j) is empty, so
# that is "no k other than i, j"). Loops over cubes are runtime loops (not unrolled).


@wp.func
def row_pair_bits(
    pi: wp.vec3, hi: wp.vec3, pj: wp.vec3, hj: wp.vec3, contact_tol: float, overlap_min: float
) -> int:
    """For i != j, the per-config kernel's pair test from i's side: bit 0 in_touch(i, j),
    bit 1 C(i, j), bit 2 C(i, j) and z_i > z_j, bit 3 j rests on i (C(j, i), touch,
    z_j > z_i). Same float operations in the same order as the per-config kernel."""
    sx = hi[0] + hj[0]
    sy = hi[1] + hj[1]
    dx = wp.abs(pi[0] - pj[0])
    dy = wp.abs(pi[1] - pj[1])
    t = (
        dx - sx <= contact_tol
        and dy - sy <= contact_tol
        and wp.abs(pi[2] - pj[2]) - (hi[2] + hj[2]) <= contact_tol
    )
    ov = sx - dx >= overlap_min and sy - dy >= overlap_min
    c_ij = ov and pi[2] - hi[2] >= (pj[2] + hj[2]) - contact_tol
    c_ji = ov and pj[2] - hj[2] >= (pi[2] + hi[2]) - contact_tol
    bits = int(0)
    if t:
        bits = bits | 1
    if c_ij:
        bits = bits | 2
        if pi[2] > pj[2]:
            bits = bits | 4
    if c_ji and t and pj[2] > pi[2]:
        bits = bits | 8
    return bits


@wp.func
def candidate(pk: wp.vec3, hk: wp.vec3, pj: wp.vec3, hj: wp.vec3, contact_tol: float,
              overlap_min: float) -> bool:  # fmt: skip
    """C(k, j): bit 1 of row_pair_bits(k, j), computed the same way."""
    sx = hk[0] + hj[0]
    sy = hk[1] + hj[1]
    dx = wp.abs(pk[0] - pj[0])
    dy = wp.abs(pk[1] - pj[1])
    ov = sx - dx >= overlap_min and sy - dy >= overlap_min
    return ov and pk[2] - hk[2] >= (pj[2] + hj[2]) - contact_tol



@wp.func
def grasp_mode(b: int, hand_closed_in: wp.array(dtype=wp.int32),
               held_in: wp.array(dtype=wp.int32)) -> int:  # fmt: skip
    """-1: nothing held; >= 0: the cube the recorder names; HELD_UNKNOWN: search."""
    mode = int(-1)
    if hand_closed_in[b] != 0:
        held = held_in[b]
        if held >= 0:
            mode = held
        elif held == HELD_UNKNOWN:
            mode = HELD_UNKNOWN
    return mode


# Rows (cube, configuration) per block of the tiled kernel; on CUDA it is launched with one
# thread per row (block_dim = TILE_ROWS), so a block holds TILE_ROWS // cube_count whole
# configurations.
TILE_ROWS = 128


def _tile_kernel(tile_rows: int):
    """Packed-layout kernel, one block per TILE_ROWS // n configurations, one thread per row.

    Phase 1: each thread reads one cube's pose (consecutive threads read consecutive cubes)
    and writes its position and AABB half extents to shared memory. Phase 2: thread (b, i)
    tests cube i against every cube of b from shared memory, writes in_touch row i and the
    unary byte, and publishes C(i, .) and C(i, .) & (z_i > z_j) to shared memory. Phase 3:
    above row i from the masks. With block_dim < tile_rows (the CPU runs one lane per block)
    each lane takes rows lane, lane + block_dim, ...; every lane runs the same number of
    steps, so the block-wide tile writes stay collective. Supports up to 32 cubes."""

    @wp.kernel(enable_backward=False, module="unique")
    def evaluate_predicates_tiled(
        # Model:
        cube_half_edge: wp.array(dtype=float),
        robot_base: wp.vec3,
        reach_sq: float,
        min_reach_sq: float,
        contact_tol: float,
        overlap_min: float,
        grasp_radius_sq: float,
        # Data in:
        cube_pos_in: wp.array2d(dtype=wp.vec3),
        cube_quat_in: wp.array2d(dtype=wp.quat),
        hand_pos_in: wp.array(dtype=wp.vec3),
        hand_closed_in: wp.array(dtype=wp.int32),
        held_in: wp.array(dtype=wp.int32),
        # Data out:
        unary_out: wp.array2d(dtype=wp.uint8),
        above_out: wp.array2d(dtype=wp.uint32),
        in_touch_out: wp.array2d(dtype=wp.uint32),
        gripper_empty_out: wp.array(dtype=wp.uint8),
    ):
        block, lane = wp.tid()
        batch = cube_pos_in.shape[0]
        n = cube_pos_in.shape[1]
        group = tile_rows // n  # whole configurations per block
        first = block * group
        rows = wp.min(group, batch - first) * n  # rows of this block
        lanes = wp.block_dim()
        steps = (tile_rows + lanes - 1) // lanes
        pos_t = wp.tile_zeros(shape=tile_rows, dtype=wp.vec3, storage="shared")
        half_t = wp.tile_zeros(shape=tile_rows, dtype=wp.vec3, storage="shared")
        cand_t = wp.tile_zeros(shape=tile_rows, dtype=wp.uint32, storage="shared")
        lower_t = wp.tile_zeros(shape=tile_rows, dtype=wp.uint32, storage="shared")

        for s in range(steps):
            r = wp.min(lane + s * lanes, tile_rows - 1)
            ok = lane + s * lanes < rows
            p = wp.vec3(0.0)
            h = wp.vec3(0.0)
            if ok:
                i = r % n
                b = first + r // n
                p = cube_pos_in[b, i]
                h = aabb_half_extent(cube_quat_in[b, i], cube_half_edge[i])
            wp.tile_scatter_masked(pos_t, r, p, ok)
            wp.tile_scatter_masked(half_t, r, h, ok)

        for s in range(steps):
            r = wp.min(lane + s * lanes, tile_rows - 1)
            ok = lane + s * lanes < rows
            cand = wp.uint32(0)
            lower = wp.uint32(0)
            if ok:
                i = r % n
                b = first + r // n
                row0 = r - i
                pi = wp.tile_extract(pos_t, r)
                hi = wp.tile_extract(half_t, r)
                grasp = grasp_mode(b, hand_closed_in, held_in)
                search = grasp == HELD_UNKNOWN
                if search:
                    grasp = -1
                hand = hand_pos_in[b]
                best = float(3.0e38)
                touch = wp.uint32(0)
                rested = bool(False)
                for j in range(n):
                    pj = wp.tile_extract(pos_t, row0 + j)
                    if search:
                        dx = pj[0] - hand[0]
                        dy = pj[1] - hand[1]
                        dz = pj[2] - hand[2]
                        dsq = dx * dx + dy * dy + dz * dz
                        if dsq <= grasp_radius_sq and dsq < best:
                            best = dsq
                            grasp = j
                    if j != i:
                        hj = wp.tile_extract(half_t, row0 + j)
                        bits = row_pair_bits(pi, hi, pj, hj, contact_tol, overlap_min)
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
            wp.tile_scatter_masked(cand_t, r, cand, ok)
            wp.tile_scatter_masked(lower_t, r, lower, ok)

        for s in range(steps):
            r = lane + s * lanes
            if r < rows:
                i = r % n
                b = first + r // n
                row0 = r - i
                cand = wp.tile_extract(cand_t, r)
                above = wp.tile_extract(lower_t, r)
                if above != wp.uint32(0):
                    blocked = wp.uint32(0)
                    for k in range(n):
                        if (cand & (wp.uint32(1) << wp.uint32(k))) != wp.uint32(0):
                            blocked = blocked | wp.tile_extract(cand_t, row0 + k)
                    above = above & ~blocked
                above_out[b, i] = above

    return evaluate_predicates_tiled


_TILE_KERNELS: dict[int, object] = {}


def tiled_kernel(tile_rows: int = TILE_ROWS):
    """The tiled packed kernel for blocks of `tile_rows` rows, built on first use."""
    if tile_rows not in _TILE_KERNELS:
        _TILE_KERNELS[tile_rows] = _tile_kernel(tile_rows)
    return _TILE_KERNELS[tile_rows]


def launch_tiled_packed(model: tuple, inputs: tuple, outputs: tuple, device: str,
                        tile_rows: int = TILE_ROWS, block_dim: int | None = None,
                        record_cmd: bool = False):  # fmt: skip
    """One launch of the tiled kernel: `model` = (half edges, robot base, reach_sq,
    min_reach_sq, contact_tol, overlap_min, grasp_radius_sq), `inputs` = (pos, quat, hand,
    closed, held), `outputs` = (unary, above, in_touch, gripper_empty) of the packed layout.
    `block_dim` defaults to `tile_rows` (one thread per row); the CPU runs one lane per block
    unless wp.config.enable_cpu_blocks is set. With `record_cmd`, nothing runs: the recorded
    launch is returned (``wp.Launch``; its ``launch()`` runs it)."""
    batch, n = inputs[0].shape
    if n > 32 or n > tile_rows:
        raise ValueError(f"the tiled kernel takes up to {min(32, tile_rows)} cubes, not {n}")
    group = tile_rows // n
    return wp.launch_tiled(
        tiled_kernel(tile_rows),
        dim=(batch + group - 1) // group,
        inputs=[*model, *inputs],
        outputs=list(outputs),
        block_dim=tile_rows if block_dim is None else block_dim,
        device=device,
        record_cmd=record_cmd,
    )
