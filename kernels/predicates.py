"""One fused Warp launch that evaluates the Table 1 predicates for a batch of configurations.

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


# -- one thread per configuration -------------------------------------------------------------

CONFIG_CAPACITIES = (4, 8, 16)


def _config_kernel(capacity: int):
    """The packed-layout kernel with one thread per configuration, for up to `capacity`
    cubes: each cube's pose is read once and its AABB computed once (the per-cube kernel
    computes the AABB of cube j in every thread i), every unordered pair is tested once,
    and "directly above" comes from bit masks: with C(a, b) = xy-overlap(a, b) and
    bottom_a >= top_b - tol, above(i, j) = C(i, j), z_i > z_j and no k (not i, j) with
    C(i, k) and C(k, j), which is the per-cube kernel's third-cube test term for term.
    Loops run to `capacity` (unrolled, so the cube data stays in registers) and skip
    indices >= cube_count."""
    vf = wp.types.vector(length=capacity, dtype=wp.float32)
    vu = wp.types.vector(length=capacity, dtype=wp.uint32)

    @wp.kernel(enable_backward=False, module="unique")
    def evaluate_predicates_per_config(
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
        b = wp.tid()
        n = cube_pos_in.shape[1]
        x = vf()
        y = vf()
        z = vf()
        hx = vf()
        hy = vf()
        hz = vf()
        for i in range(capacity):
            if i < n:
                p = cube_pos_in[b, i]
                h = aabb_half_extent(cube_quat_in[b, i], cube_half_edge[i])
                x[i] = p[0]
                y[i] = p[1]
                z[i] = p[2]
                hx[i] = h[0]
                hy[i] = h[1]
                hz[i] = h[2]

        grasp = int(-1)
        if hand_closed_in[b] != 0:
            held = held_in[b]
            if held >= 0:
                grasp = held
            elif held == HELD_UNKNOWN:
                hand = hand_pos_in[b]
                best = float(3.0e38)
                for j in range(capacity):
                    if j < n:
                        dx = x[j] - hand[0]
                        dy = y[j] - hand[1]
                        dz = z[j] - hand[2]
                        dsq = dx * dx + dy * dy + dz * dz
                        if dsq <= grasp_radius_sq and dsq < best:
                            best = dsq
                            grasp = j
        gripper_empty_out[b] = wp.uint8(grasp < 0)

        touch = vu()
        cand_row = vu()  # bit j of row a: C(a, j)
        cand_col = vu()  # bit a of column j: C(a, j)
        rested = wp.uint32(0)  # bit i: some cube rests on i
        for i in range(capacity):
            for j in range(capacity):
                if j > i and j < n:
                    bit_i = wp.uint32(1) << wp.uint32(i)
                    bit_j = wp.uint32(1) << wp.uint32(j)
                    sx = hx[i] + hx[j]
                    sy = hy[i] + hy[j]
                    dx = wp.abs(x[i] - x[j])
                    dy = wp.abs(y[i] - y[j])
                    t = (
                        dx - sx <= contact_tol
                        and dy - sy <= contact_tol
                        and wp.abs(z[i] - z[j]) - (hz[i] + hz[j]) <= contact_tol
                    )
                    ov = sx - dx >= overlap_min and sy - dy >= overlap_min
                    if t:
                        touch[i] = touch[i] | bit_j
                        touch[j] = touch[j] | bit_i
                    c_ij = ov and z[i] - hz[i] >= (z[j] + hz[j]) - contact_tol
                    c_ji = ov and z[j] - hz[j] >= (z[i] + hz[i]) - contact_tol
                    if c_ij:
                        cand_row[i] = cand_row[i] | bit_j
                        cand_col[j] = cand_col[j] | bit_i
                        if t and z[i] > z[j]:
                            rested = rested | bit_j
                    if c_ji:
                        cand_row[j] = cand_row[j] | bit_i
                        cand_col[i] = cand_col[i] | bit_j
                        if t and z[j] > z[i]:
                            rested = rested | bit_i

        for i in range(capacity):
            if i < n:
                bit_i = wp.uint32(1) << wp.uint32(i)
                above = wp.uint32(0)
                for j in range(capacity):
                    if j < n and j != i:
                        bit_j = wp.uint32(1) << wp.uint32(j)
                        if (cand_row[i] & bit_j) != wp.uint32(0) and z[i] > z[j]:
                            between = cand_row[i] & cand_col[j] & ~(bit_i | bit_j)
                            if between == wp.uint32(0):
                                above = above | bit_j
                unary_out[b, i] = unary_bits(
                    i, wp.vec3(x[i], y[i], z[i]), wp.vec3(hx[i], hy[i], hz[i]), grasp,
                    (rested & bit_i) != wp.uint32(0), robot_base, reach_sq, min_reach_sq,
                    contact_tol,
                )  # fmt: skip
                above_out[b, i] = above
                in_touch_out[b, i] = touch[i]

    return evaluate_predicates_per_config


_CONFIG_KERNELS: dict[int, object] = {}


def per_config_kernel(cube_count: int):
    """The one-thread-per-configuration packed kernel for `cube_count` cubes (<= 16),
    built on first use for the smallest capacity in CONFIG_CAPACITIES that fits."""
    capacity = next((c for c in CONFIG_CAPACITIES if c >= cube_count), None)
    if capacity is None:
        raise ValueError(f"per-config kernel supports up to {CONFIG_CAPACITIES[-1]} cubes")
    if capacity not in _CONFIG_KERNELS:
        _CONFIG_KERNELS[capacity] = _config_kernel(capacity)
    return _CONFIG_KERNELS[capacity]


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


def launch_rows_packed(model: tuple, inputs: tuple, outputs: tuple, device: str,
                       scratch=None, record_cmd: bool = False):  # fmt: skip
    """The two-pass kernel (arguments as :func:`launch_tiled_packed`): pass 1 writes the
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
