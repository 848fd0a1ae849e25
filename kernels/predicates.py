"""One fused Warp launch that evaluates the Table 1 predicates for a batch of configurations.

This module holds the definitions, the device functions every variant shares, and the
one-thread-per-cube kernels (any cube count; the byte layout beyond 32 cubes). The other
variants live beside it: :mod:`~batchlfd.kernels.predicates_config` (one thread per
configuration) and :mod:`~batchlfd.kernels.predicates_tile` (shared-memory tiles);
:func:`batchlfd.kernels.evaluator.auto_threads` says which a device uses. The benchmark's
experimental two-pass variant is in :mod:`batchlfd.bench.predicate_variants`.

Launch ``dim=(batch, cube_count)``: thread ``(b, i)`` computes the unary predicates of cube
``i`` in configuration ``b`` and row ``i`` of the pair tables. Geometry is that of each
cube's world-axis-aligned bounding box (AABB), exact for upright cubes and conservative for
tilted ones; the NumPy reference in :mod:`batchlfd.reference` implements the same formulas.

Definitions (``tol`` = contact tolerance, AABB bottom/top along z, side frame with the table
top at z = 0):

* in_touch(i, j): the AABB gap along every axis is at most ``tol``.
* above(i, j): xy footprints overlap by at least ``overlap_min`` on both axes, bottom_i >=
  top_j - tol, z_i > z_j, and no third cube k lies between them (overlapping both in xy with
  bottom_i >= top_k - tol and bottom_k >= top_j - tol): i is *directly* above j.
* interactable(i): no cube j rests on i (j touches i, overlaps it in xy, bottom_j >= top_i - tol
  and z_j > z_i).
* on_table(i): |bottom_i| <= tol.
* reachable(i): min_reach <= |p_i - base| <= reach.
* grasped(i): the hand is closed and holds i: ``held`` names it (>= 0), or ``held`` is
  ``HELD_UNKNOWN`` and i is the nearest cube whose centre is within ``grasp_radius``.
* gripper_empty: no cube is grasped.

Distances are compared squared, so no square root enters a decision.
"""

from __future__ import annotations

import warp as wp

HELD_NONE = wp.constant(-1)  # the hand holds nothing (the recorder or the simulator knows)
HELD_UNKNOWN = wp.constant(-2)  # the recorder does not know: infer from geometry


@wp.func
def aabb_half_extent(q: wp.quat, half_edge: float) -> wp.vec3:
    """Half extents (m) along the frame axes of a cube of half edge ``half_edge`` rotated by q."""
    x = q[0]
    y = q[1]
    z = q[2]
    w = q[3]
    r00 = 1.0 - 2.0 * (y * y + z * z)
    r01 = 2.0 * (x * y - z * w)
    r02 = 2.0 * (x * z + y * w)
    r10 = 2.0 * (x * y + z * w)
    r11 = 1.0 - 2.0 * (x * x + z * z)
    r12 = 2.0 * (y * z - x * w)
    r20 = 2.0 * (x * z - y * w)
    r21 = 2.0 * (y * z + x * w)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    return wp.vec3(
        (wp.abs(r00) + wp.abs(r01) + wp.abs(r02)) * half_edge,
        (wp.abs(r10) + wp.abs(r11) + wp.abs(r12)) * half_edge,
        (wp.abs(r20) + wp.abs(r21) + wp.abs(r22)) * half_edge,
    )


@wp.func
def xy_overlap(pa: wp.vec3, ha: wp.vec3, pb: wp.vec3, hb: wp.vec3, overlap_min: float) -> bool:
    ox = (ha[0] + hb[0]) - wp.abs(pa[0] - pb[0])
    oy = (ha[1] + hb[1]) - wp.abs(pa[1] - pb[1])
    return ox >= overlap_min and oy >= overlap_min


@wp.func
def grasped_cube(
    b: int,
    cube_pos_in: wp.array2d(dtype=wp.vec3),
    hand_pos_in: wp.array(dtype=wp.vec3),
    hand_closed_in: wp.array(dtype=wp.int32),
    held_in: wp.array(dtype=wp.int32),
    grasp_radius_sq: float,
) -> int:
    """Index of the cube the hand holds in configuration b, or -1."""
    grasp = int(-1)
    if hand_closed_in[b] != 0:
        held = held_in[b]
        if held >= 0:
            grasp = held
        elif held == HELD_UNKNOWN:
            hand = hand_pos_in[b]
            best = float(3.0e38)
            for j in range(cube_pos_in.shape[1]):
                d = cube_pos_in[b, j] - hand
                dsq = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
                if dsq <= grasp_radius_sq and dsq < best:
                    best = dsq
                    grasp = j
    return grasp


@wp.func
def pair_flags(
    b: int,
    i: int,
    j: int,
    pi: wp.vec3,
    hi: wp.vec3,
    cube_half_edge: wp.array(dtype=float),
    cube_pos_in: wp.array2d(dtype=wp.vec3),
    cube_quat_in: wp.array2d(dtype=wp.quat),
    contact_tol: float,
    overlap_min: float,
) -> int:
    """Bit 0: in_touch(i, j); bit 1: above(i, j); bit 2: j rests on i (j != i)."""
    pj = cube_pos_in[b, j]
    # Far apart in x or y: no relation at all. A rotated cube's AABB half extent is at most
    # sqrt(3) half edges, so 2 half edges is a safe bound; the quaternion is not even read.
    reach_j = 2.0 * cube_half_edge[j] + contact_tol + wp.abs(overlap_min)
    if wp.abs(pi[0] - pj[0]) > hi[0] + reach_j or wp.abs(pi[1] - pj[1]) > hi[1] + reach_j:
        return 0
    hj = aabb_half_extent(cube_quat_in[b, j], cube_half_edge[j])
    gx = wp.abs(pi[0] - pj[0]) - (hi[0] + hj[0])
    gy = wp.abs(pi[1] - pj[1]) - (hi[1] + hj[1])
    gz = wp.abs(pi[2] - pj[2]) - (hi[2] + hj[2])
    touch = gx <= contact_tol and gy <= contact_tol and gz <= contact_tol
    overlap = xy_overlap(pi, hi, pj, hj, overlap_min)
    bottom_i = pi[2] - hi[2]
    top_i = pi[2] + hi[2]
    top_j = pj[2] + hj[2]
    bottom_j = pj[2] - hj[2]
    rests = touch and overlap and bottom_j >= top_i - contact_tol and pj[2] > pi[2]
    above = overlap and bottom_i >= top_j - contact_tol and pi[2] > pj[2]
    if above:
        for k in range(cube_pos_in.shape[1]):
            pk = cube_pos_in[b, k]
            # Necessary for k to lie between (half extents are >= 0): its centre is within
            # [top_j - tol, bottom_i + tol] in z; checked before the quaternion is read.
            if (
                k != i
                and k != j
                and pk[2] >= top_j - contact_tol
                and pk[2] <= bottom_i + contact_tol
            ):
                hk = aabb_half_extent(cube_quat_in[b, k], cube_half_edge[k])
                if (
                    xy_overlap(pi, hi, pk, hk, overlap_min)
                    and xy_overlap(pk, hk, pj, hj, overlap_min)
                    and bottom_i >= (pk[2] + hk[2]) - contact_tol
                    and (pk[2] - hk[2]) >= top_j - contact_tol
                ):
                    above = False
    flags = int(0)
    if touch:
        flags = flags | 1
    if above:
        flags = flags | 2
    if rests:
        flags = flags | 4
    return flags


@wp.kernel
def evaluate_predicates(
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
    interactable_out: wp.array2d(dtype=wp.uint8),
    grasped_out: wp.array2d(dtype=wp.uint8),
    reachable_out: wp.array2d(dtype=wp.uint8),
    on_table_out: wp.array2d(dtype=wp.uint8),
    above_out: wp.array3d(dtype=wp.uint8),
    in_touch_out: wp.array3d(dtype=wp.uint8),
    gripper_empty_out: wp.array(dtype=wp.uint8),
):
    """Byte tables: one uint8 per unary atom and per ordered pair."""
    b, i = wp.tid()
    pi = cube_pos_in[b, i]
    hi = aabb_half_extent(cube_quat_in[b, i], cube_half_edge[i])
    grasp = grasped_cube(b, cube_pos_in, hand_pos_in, hand_closed_in, held_in, grasp_radius_sq)
    if i == 0:
        gripper_empty_out[b] = wp.uint8(grasp < 0)
    grasped_out[b, i] = wp.uint8(grasp == i)
    r = pi - robot_base
    rsq = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    reachable_out[b, i] = wp.uint8(rsq <= reach_sq and rsq >= min_reach_sq)
    on_table_out[b, i] = wp.uint8(wp.abs(pi[2] - hi[2]) <= contact_tol)
    interactable = bool(True)
    for j in range(cube_pos_in.shape[1]):
        flags = int(0)
        if j != i:
            flags = pair_flags(
                b, i, j, pi, hi, cube_half_edge, cube_pos_in, cube_quat_in, contact_tol, overlap_min
            )
        if (flags & 4) != 0:
            interactable = False
        above_out[b, i, j] = wp.uint8((flags >> 1) & 1)
        in_touch_out[b, i, j] = wp.uint8(flags & 1)
    interactable_out[b, i] = wp.uint8(interactable)


# Bits of the packed unary byte.
BIT_INTERACTABLE = wp.constant(1)
BIT_GRASPED = wp.constant(2)
BIT_REACHABLE = wp.constant(4)
BIT_ON_TABLE = wp.constant(8)


@wp.kernel
def evaluate_predicates_packed(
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
    """Packed tables (cube_count <= 32): unary bits in one byte per cube (BIT_*), and row i of
    each pair table as a 32-bit mask over j, so each thread writes 9 coalesced bytes."""
    b, i = wp.tid()
    pi = cube_pos_in[b, i]
    hi = aabb_half_extent(cube_quat_in[b, i], cube_half_edge[i])
    grasp = grasped_cube(b, cube_pos_in, hand_pos_in, hand_closed_in, held_in, grasp_radius_sq)
    if i == 0:
        gripper_empty_out[b] = wp.uint8(grasp < 0)
    r = pi - robot_base
    rsq = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    unary = int(0)
    if grasp == i:
        unary = unary | BIT_GRASPED
    if rsq <= reach_sq and rsq >= min_reach_sq:
        unary = unary | BIT_REACHABLE
    if wp.abs(pi[2] - hi[2]) <= contact_tol:
        unary = unary | BIT_ON_TABLE
    above = wp.uint32(0)
    touch = wp.uint32(0)
    rested = bool(False)
    for j in range(cube_pos_in.shape[1]):
        if j != i:
            flags = pair_flags(
                b, i, j, pi, hi, cube_half_edge, cube_pos_in, cube_quat_in, contact_tol, overlap_min
            )
            bit = wp.uint32(1) << wp.uint32(j)
            if (flags & 1) != 0:
                touch = touch | bit
            if (flags & 2) != 0:
                above = above | bit
            if (flags & 4) != 0:
                rested = True
    if not rested:
        unary = unary | BIT_INTERACTABLE
    unary_out[b, i] = wp.uint8(unary)
    above_out[b, i] = above
    in_touch_out[b, i] = touch


@wp.func
def unary_bits(
    i: int,
    pi: wp.vec3,
    hi: wp.vec3,
    grasp: int,
    rested: bool,
    robot_base: wp.vec3,
    reach_sq: float,
    min_reach_sq: float,
    contact_tol: float,
) -> wp.uint8:
    dx = pi[0] - robot_base[0]
    dy = pi[1] - robot_base[1]
    dz = pi[2] - robot_base[2]
    rsq = dx * dx + dy * dy + dz * dz
    unary = int(0)
    if not rested:
        unary = unary | BIT_INTERACTABLE
    if grasp == i:
        unary = unary | BIT_GRASPED
    if rsq <= reach_sq and rsq >= min_reach_sq:
        unary = unary | BIT_REACHABLE
    if wp.abs(pi[2] - hi[2]) <= contact_tol:
        unary = unary | BIT_ON_TABLE
    return wp.uint8(unary)
