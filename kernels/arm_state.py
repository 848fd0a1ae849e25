"""Kernels between the batched Newton state and the controller: joint targets out of the IK
solution, and what the monitor observes (TCP, gripper, held cube, finiteness, cube poses).

Layouts as in `batchlfd.execute.sim.worlds.ArmWorlds`: world w's bodies start at
`w * bodies_per_world`, its joint coordinates at `w * coords_per_world`.
"""

import warp as wp


@wp.kernel(enable_backward=False)
def write_joint_targets_kernel(
    # Model:
    coords_per_world: int,
    arm_coord_count: int,
    velocity_limit: wp.array[float],
    frame_dt: float,
    # Data in:
    ik_joint_q_in: wp.array2d[float],
    finger_target_in: wp.array[float],
    # Data out:
    joint_target_q_out: wp.array[float],
):
    """Joint position targets per world: IK solution for the arm, finger opening [m], each
    moving at most its joint's `velocity_limit` [rad/s, m/s] (the description's) per control
    frame of `frame_dt` [s] from the target before."""
    world, j = wp.tid()
    value = ik_joint_q_in[world, j]
    if j >= arm_coord_count:
        value = finger_target_in[world]
    if wp.isfinite(value):
        i = world * coords_per_world + j
        step = velocity_limit[j] * frame_dt
        joint_target_q_out[i] = joint_target_q_out[i] + wp.clamp(
            value - joint_target_q_out[i], -step, step
        )


@wp.kernel(enable_backward=False)
def observe_hand_kernel(
    # Model:
    bodies_per_world: int,
    hand_body: int,
    tcp_xform: wp.transform,
    finger_coord: int,
    coords_per_world: int,
    cube_body_start: int,
    cube_count: int,
    cube_edge_m: wp.array[float],
    closed_below_m: float,
    pad_half_width_m: float,
    # Data in:
    body_q_in: wp.array[wp.transform],
    joint_q_in: wp.array[float],
    finger_target_in: wp.array[float],
    # Data out:
    hand_pos_out: wp.array[wp.vec3],
    hand_closed_out: wp.array[wp.int32],
    held_out: wp.array[wp.int32],
    finite_out: wp.array[wp.int32],
):
    """TCP position, gripper closed flag, index of the cube between the fingers, finiteness.

    A cube is held when the gripper is commanded closed, the fingers are stopped by it
    (opening at least 80 % of the cube edge), and its centre lies near the TCP: within half
    an edge along the closing direction (tool x), within half an edge plus a pad's half width
    across it (tool y: the cube still overlaps the pads there), and within 1.5 cm plus a
    quarter edge along the fingers. Of several such cubes, the one nearest the TCP.
    """
    world = wp.tid()
    base = world * bodies_per_world
    tool = wp.transform_multiply(body_q_in[base + hand_body], tcp_xform)
    tcp = wp.transform_get_translation(tool)
    hand_pos_out[world] = tcp
    closed = finger_target_in[world] < closed_below_m
    hand_closed_out[world] = 0
    if closed:
        hand_closed_out[world] = 1

    finite = int(1)  # noqa: RUF046, UP018 (Warp: mutated inside the loop)
    for i in range(bodies_per_world):
        x = body_q_in[base + i]
        if not (
            wp.isfinite(wp.transform_get_translation(x))
            and wp.isfinite(wp.transform_get_rotation(x))
        ):
            finite = 0
    finite_out[world] = finite

    q0 = joint_q_in[world * coords_per_world + finger_coord]
    q1 = joint_q_in[world * coords_per_world + finger_coord + 1]
    opening = q0 + q1
    held = int(-1)  # noqa: RUF046, UP018 (Warp: mutated inside the loop)
    nearest = float(1.0e9)  # noqa: UP018 (Warp: mutated inside the loop)
    if closed and finite == 1:
        rot_inv = wp.quat_inverse(wp.transform_get_rotation(tool))
        for c in range(cube_count):
            p = wp.transform_get_translation(body_q_in[base + cube_body_start + c])
            local = wp.quat_rotate(rot_inv, p - tcp)
            e = cube_edge_m[c]
            if (
                wp.abs(local[0]) < 0.5 * e
                and wp.abs(local[1]) < 0.5 * e + pad_half_width_m
                and wp.abs(local[2]) < 0.015 + 0.25 * e
                and opening > 0.8 * e
                and wp.length_sq(local) < nearest
            ):
                held = c
                nearest = wp.length_sq(local)
    held_out[world] = held


@wp.kernel(enable_backward=False)
def gather_cubes_kernel(
    # Model:
    bodies_per_world: int,
    cube_body_start: int,
    # Data in:
    body_q_in: wp.array[wp.transform],
    # Data out:
    cube_pos_out: wp.array2d[wp.vec3],
    cube_quat_out: wp.array2d[wp.vec4],
):
    """Cube poses (world_count, cube_count) out of the flat body array."""
    world, i = wp.tid()
    x = body_q_in[world * bodies_per_world + cube_body_start + i]
    q = wp.transform_get_rotation(x)
    cube_pos_out[world, i] = wp.transform_get_translation(x)
    cube_quat_out[world, i] = wp.vec4(q[0], q[1], q[2], q[3])


@wp.kernel(enable_backward=False)
def reset_worlds_kernel(
    # Model:
    coords_per_world: int,
    dofs_per_world: int,
    arm_coord_count: int,
    cube_count: int,
    arm_q: wp.array[float],
    finger_open_m: float,
    kind_none: int,
    status_idle: int,
    # Data in:
    worlds_in: wp.array[wp.int32],
    cubes_in: wp.array2d[float],
    # Data out:
    joint_q_out: wp.array[float],
    joint_qd_out: wp.array[float],
    joint_target_q_out: wp.array[float],
    ik_joint_q_out: wp.array2d[float],
    skill_kind_out: wp.array[wp.int32],
    skill_status_out: wp.array[wp.int32],
    phase_out: wp.array[wp.int32],
    phase_time_out: wp.array[float],
    finger_target_out: wp.array[float],
    fault_out: wp.array[wp.int32],
    place_offset_out: wp.array[wp.vec2],
):
    """Reset world worlds_in[k] (one thread each): arm at arm_q with zero velocity and the same
    targets, cubes at cubes_in[k] (cube_count x (pos, quat xyzw)), skill idle (kind_none,
    status_idle), gripper open, no fault."""
    k = wp.tid()
    world = worlds_in[k]
    q0 = world * coords_per_world
    for j in range(arm_coord_count):
        joint_q_out[q0 + j] = arm_q[j]
        joint_target_q_out[q0 + j] = arm_q[j]
        ik_joint_q_out[world, j] = arm_q[j]
    for j in range(cube_count * 7):
        joint_q_out[q0 + arm_coord_count + j] = cubes_in[k, j]
    for j in range(dofs_per_world):
        joint_qd_out[world * dofs_per_world + j] = 0.0
    skill_kind_out[world] = kind_none
    skill_status_out[world] = status_idle
    phase_out[world] = 0
    phase_time_out[world] = 0.0
    finger_target_out[world] = finger_open_m
    fault_out[world] = 0
    place_offset_out[world] = wp.vec2(0.0, 0.0)


@wp.kernel(enable_backward=False)
def reset_targets_kernel(
    # Model:
    bodies_per_world: int,
    hand_body: int,
    tcp_xform: wp.transform,
    # Data in:
    worlds_in: wp.array[wp.int32],
    body_q_in: wp.array[wp.transform],
    # Data out:
    tcp_target_out: wp.array[wp.vec3],
    rot_target_out: wp.array[wp.vec4],
):
    """After forward kinematics of reset worlds: hold the TCP where it is (one thread a world)."""
    world = worlds_in[wp.tid()]
    tool = wp.transform_multiply(body_q_in[world * bodies_per_world + hand_body], tcp_xform)
    q = wp.transform_get_rotation(tool)
    tcp_target_out[world] = wp.transform_get_translation(tool)
    rot_target_out[world] = wp.vec4(q[0], q[1], q[2], q[3])
