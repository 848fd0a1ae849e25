"""The predicate kernel with one thread per configuration (packed layout, up to 16 cubes):
the default on the CPU and on CUDA up to 8 cubes (see :func:`batchlfd.kernels.evaluator.auto_threads`).
Definitions: :mod:`batchlfd.kernels.predicates`."""

from __future__ import annotations

import warp as wp

from batchlfd.kernels.predicates import HELD_UNKNOWN, aabb_half_extent, unary_bits

# -- one thread per configuration -------------------------------------------------------------

CONFIG_CAPACITIES = (4, 8, 16)


def _config_kernel(capacity: int, max_registers: int | None = None):
    """The packed-layout kernel with one thread per configuration, for up to `capacity`
    cubes: each cube's pose is read once and its AABB computed once (the per-cube kernel
    computes the AABB of cube j in every thread i), every unordered pair is tested once,
    and "directly above" comes from bit masks: with C(a, b) = xy-overlap(a, b) and
    bottom_a >= top_b - tol, above(i, j) = C(i, j), z_i > z_j and no k (not i, j) with
    C(i, k) and C(k, j), which is the per-cube kernel's third-cube test term for term.
    Loops run to `capacity` (unrolled, so the cube data stays in registers) and skip
    indices >= cube_count. `max_registers` caps the registers a thread may use on CUDA (None:
    the compiler's choice); `benchmarks/predicate_launch_sweep.py` times the caps."""
    vf = wp.types.vector(length=capacity, dtype=wp.float32)
    vu = wp.types.vector(length=capacity, dtype=wp.uint32)

    @wp.kernel(enable_backward=False, module="unique", cuda_max_registers=max_registers)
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
