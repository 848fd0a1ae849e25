"""Per-world skill phase machine: waypoints for PICK / RELEASE / STACK / UNSTACK.

One thread per world. Each frame (one control step = `substeps` physics steps) the
machine reads the live TCP and cube poses, interpolates a Cartesian TCP target from the
pose commanded when the phase began towards the phase's waypoint, sets the finger
target, and moves to the next phase once the phase's nominal duration is over and the
TCP is within tolerance of the waypoint. Worlds at different skills and phases run in
the same launch (after Newton's `examples/ik/example_ik_cube_stacking.py`).

Phases per skill:
    PICK, UNSTACK:   APPROACH -> DESCEND -> CLOSE -> LIFT -> CLEAR -> DONE
    STACK, RELEASE:  MOVE -> PLACE -> OPEN -> RETRACT -> DONE
    TAKE:            APPROACH -> DESCEND -> CLOSE -> LIFT -> DONE

TAKE is no learned skill: it grasps cube_a where it lies and lifts it straight up (to the lift
height, and at least the approach height over where it was grasped), leaving it in the hand
over its support. Practice sets up a scene with a cube in the gripper so
(:mod:`batchlfd.execute.practice`).

A skill FAILS only when the controller gives up: a waypoint beyond the arm's reach with
a top-down hand, a bad cube index, a non-finite state, or a phase that overruns its
duration by `timeout_s` (e.g. IK cannot get there). Cubes slipping is not a failure.
The hand always points down; its yaw follows the cube's yaw (mod 90 deg), turned half a turn
where the grasp would otherwise wind the flange joint past three quarters of its range.

Frames: world frame = robot workspace frame, z up, metres; quaternions (x, y, z, w).
The controller settings (`SkillParams`), the hand and cube geometry and the waypoints that
take more than a line are in :mod:`batchlfd.kernels.skill_phases`; this module holds the
phase machine itself.
"""

from enum import IntEnum

import warp as wp

from batchlfd.kernels.skill_phases import (
    SkillParams,
    approach_hover_z,
    descend_duration,
    eased,
    grasp_yaw,
    hand_down,
    hand_yaw,
    held_offset,
    place_pose,
    reachable,
    yaw_of,
)


class SkillKind(IntEnum):
    NONE = 0
    PICK = 1
    RELEASE = 2
    STACK = 3
    UNSTACK = 4
    TAKE = 5  # grasp and lift in place: a practice scene's set-up, not a learned skill


class SkillStatus(IntEnum):
    IDLE = 0
    RUNNING = 1
    DONE = 2
    FAILED = 3


class SkillPhase(IntEnum):
    NONE = 0
    APPROACH = 1
    DESCEND = 2
    CLOSE = 3
    LIFT = 4
    MOVE = 5
    PLACE = 6
    OPEN = 7
    RETRACT = 8
    DONE = 9
    CLEAR = 10  # after LIFT: carry the taken cube to a spot above no other cube


class Fault(IntEnum):
    """Bit flags of injected controller faults (set per world by the perturbations)."""

    NONE = 0
    GRASP = 1  # fingers reopen right after closing: the cube slips out
    DROP = 2  # fingers open halfway through the transport move


@wp.func
def phase_duration(phase: int, p: SkillParams) -> float:
    d = p.retract_s
    if phase == SkillPhase.APPROACH:
        d = p.approach_s
    elif phase == SkillPhase.DESCEND:
        d = p.descend_s
    elif phase == SkillPhase.CLOSE:
        d = p.close_s
    elif phase == SkillPhase.LIFT:
        d = p.lift_s
    elif phase == SkillPhase.MOVE or phase == SkillPhase.CLEAR:
        d = p.move_s
    elif phase == SkillPhase.PLACE:
        d = p.place_s
    elif phase == SkillPhase.OPEN:
        d = p.open_s
    return d


@wp.kernel(enable_backward=False)
def start_skill_kernel(
    # Model:
    bodies_per_world: int,
    hand_body: int,
    tcp_xform: wp.transform,
    # Data in:
    kind_in: wp.array[wp.int32],
    cube_a_in: wp.array[wp.int32],
    cube_b_in: wp.array[wp.int32],
    place_xy_in: wp.array[wp.vec2],
    body_q_in: wp.array[wp.transform],
    # Data out:
    skill_kind_out: wp.array[wp.int32],
    skill_status_out: wp.array[wp.int32],
    phase_out: wp.array[wp.int32],
    phase_time_out: wp.array[float],
    cube_a_out: wp.array[wp.int32],
    cube_b_out: wp.array[wp.int32],
    place_xy_out: wp.array[wp.vec2],
    start_pos_out: wp.array[wp.vec3],
    start_rot_out: wp.array[wp.quat],
):
    """Latch a new skill command per world; kind NONE leaves the world untouched."""
    world = wp.tid()
    kind = kind_in[world]
    if kind == SkillKind.NONE:
        return
    tool = wp.transform_multiply(body_q_in[world * bodies_per_world + hand_body], tcp_xform)
    skill_kind_out[world] = kind
    skill_status_out[world] = SkillStatus.RUNNING
    if kind == SkillKind.PICK or kind == SkillKind.UNSTACK or kind == SkillKind.TAKE:
        phase_out[world] = SkillPhase.APPROACH
    else:
        phase_out[world] = SkillPhase.MOVE
    phase_time_out[world] = 0.0
    cube_a_out[world] = cube_a_in[world]
    cube_b_out[world] = cube_b_in[world]
    place_xy_out[world] = place_xy_in[world]
    start_pos_out[world] = wp.transform_get_translation(tool)
    start_rot_out[world] = wp.transform_get_rotation(tool)


@wp.func
def phase_target(
    phase: int,
    kind: int,
    p: SkillParams,
    body_q: wp.array[wp.transform],
    first_cube: int,
    cube_count: int,
    cube_edge_m: wp.array[float],
    a: int,
    pos_a: wp.vec3,
    yaw_a: float,
    place: wp.vec3,
    place_rot: wp.quat,
    offset: wp.vec3,
    start_pos: wp.vec3,
    start_rot: wp.quat,
    q1: float,
    q6: float,
) -> tuple[wp.vec3, wp.quat]:
    """The TCP waypoint [m] and hand orientation of `phase`; Close and Open stay at the pose
    the phase began with (`start_pos`, `start_rot`). `place` is where the held cube's centre
    goes (`place_pose`) and `offset` its centre seen from the TCP (`held_offset`); `q1`, `q6`
    the IK's base-yaw and flange joints [rad] (the grasp keeps the flange joint unwound).
    TAKE lifts its cube by at least `approach_height_m` over where it was grasped, so it
    clears what it stood on however high (the lift height is the learned skills' carry
    height, below the top of a tower of four 5 cm cubes)."""
    target = start_pos
    target_rot = start_rot
    if phase == SkillPhase.APPROACH:
        # Above the cube, and above every cube near it: Descend then goes straight down past
        # a tower beside it, where a straight line from the hand would sweep the tower's top.
        hover = approach_hover_z(body_q, first_cube, cube_count, cube_edge_m, a, pos_a)
        target = wp.vec3(pos_a[0], pos_a[1], hover + p.approach_height_m)
        yaw = grasp_yaw(p, body_q, first_cube, cube_count, cube_edge_m, a, pos_a, yaw_a, q1, q6,
                        hand_yaw(start_rot))  # fmt: skip
        target_rot = hand_down(yaw)
    elif phase == SkillPhase.DESCEND:
        target = pos_a + wp.vec3(0.0, 0.0, p.grasp_depth_m)
    elif phase == SkillPhase.LIFT:
        floor = start_pos[2]
        if kind == SkillKind.TAKE:
            floor = start_pos[2] + p.approach_height_m
        target = wp.vec3(start_pos[0], start_pos[1], wp.max(p.lift_height_m, floor))
    elif phase == SkillPhase.CLEAR:
        # The learned Pick/Unstack end with the cube clear of everything (touching nothing,
        # above nothing): carry it to a spot outside the cube area, at lift height.
        target = wp.vec3(p.carry_x_m, p.carry_y_m, wp.max(p.lift_height_m, start_pos[2]))
    elif phase == SkillPhase.MOVE:
        target = place - offset + wp.vec3(0.0, 0.0, p.approach_height_m)
        target_rot = place_rot
    elif phase == SkillPhase.PLACE:
        target = place - offset
    elif phase == SkillPhase.RETRACT:
        target = start_pos + wp.vec3(0.0, 0.0, p.retract_height_m)
    return target, target_rot


@wp.func
def phase_finger(phase: int, holds: bool, fault: int, s: float, p: SkillParams) -> float:
    """Finger target [m] of `phase` at eased progress `s` [0, 1], with the injected `fault`
    flags: Fault.GRASP reopens the fingers after Close, Fault.DROP opens them halfway
    through Move. Outside Close and Open the fingers stay closed while a cube is held."""
    finger = p.finger_open_m
    if holds:
        finger = p.finger_closed_m
    if phase == SkillPhase.CLOSE:
        finger = p.finger_open_m + (p.finger_closed_m - p.finger_open_m) * s
    elif phase == SkillPhase.LIFT or phase == SkillPhase.CLEAR:
        finger = p.finger_closed_m
        if (fault & Fault.GRASP) != 0:
            finger = p.finger_open_m
    elif phase == SkillPhase.MOVE:
        if (fault & Fault.DROP) != 0 and s >= 0.5:
            finger = p.finger_open_m
    elif phase == SkillPhase.PLACE:
        if (fault & Fault.DROP) != 0:
            finger = p.finger_open_m
    elif phase == SkillPhase.OPEN:
        finger = p.finger_closed_m + (p.finger_open_m - p.finger_closed_m) * s
    elif phase == SkillPhase.RETRACT:
        finger = p.finger_open_m
    return finger


@wp.func
def cubes_valid(kind: int, a: int, b: int, cube_count: int) -> bool:
    """Whether cube `a` (and `b`, for STACK and UNSTACK: another cube) is one of the world's."""
    needs_b = kind == SkillKind.STACK or kind == SkillKind.UNSTACK
    return a >= 0 and a < cube_count and not (needs_b and (b < 0 or b >= cube_count or b == a))


@wp.func
def checks_reach(phase: int) -> bool:
    """Whether `phase` fails when its waypoint is out of the arm's reach."""
    return (
        phase == SkillPhase.APPROACH
        or phase == SkillPhase.DESCEND
        or phase == SkillPhase.CLEAR
        or phase == SkillPhase.MOVE
        or phase == SkillPhase.PLACE
    )


@wp.func
def next_phase(phase: int, kind: int) -> int:
    """The phase after `phase` of a skill of `kind` (see the module docstring)."""
    nxt = phase + 1
    if phase == SkillPhase.LIFT and kind == SkillKind.TAKE:
        nxt = int(SkillPhase.DONE)
    elif phase == SkillPhase.LIFT:
        nxt = int(SkillPhase.CLEAR)
    elif phase == SkillPhase.CLEAR or phase == SkillPhase.RETRACT:
        nxt = int(SkillPhase.DONE)
    return nxt


@wp.kernel(enable_backward=False)
def skill_step_kernel(
    # Model:
    params: SkillParams,
    bodies_per_world: int,
    hand_body: int,
    tcp_xform: wp.transform,
    cube_body_start: int,
    cube_count: int,
    cube_edge_m: wp.array[float],
    # Data in:
    body_q_in: wp.array[wp.transform],
    skill_kind_in: wp.array[wp.int32],
    cube_a_in: wp.array[wp.int32],
    cube_b_in: wp.array[wp.int32],
    place_xy_in: wp.array[wp.vec2],
    fault_in: wp.array[wp.int32],
    place_offset_in: wp.array[wp.vec2],
    ik_q_in: wp.array2d[float],
    # Data out:
    skill_status_out: wp.array[wp.int32],
    phase_out: wp.array[wp.int32],
    phase_time_out: wp.array[float],
    start_pos_out: wp.array[wp.vec3],
    start_rot_out: wp.array[wp.quat],
    grasp_offset_out: wp.array[wp.vec3],
    tcp_target_out: wp.array[wp.vec3],
    rot_target_out: wp.array[wp.vec4],
    finger_target_out: wp.array[float],
):
    """Advance each world's phase machine by one frame and write its TCP/finger targets.

    Idle, done and failed worlds hold their last TCP target (`tcp_target_out`).
    """
    world = wp.tid()
    if skill_status_out[world] != SkillStatus.RUNNING:
        return

    base = world * bodies_per_world
    first_cube = base + cube_body_start
    tool = wp.transform_multiply(body_q_in[base + hand_body], tcp_xform)
    tcp = wp.transform_get_translation(tool)
    kind = skill_kind_in[world]
    a = cube_a_in[world]
    b = cube_b_in[world]
    if not cubes_valid(kind, a, b, cube_count) or not wp.isfinite(tcp):
        skill_status_out[world] = SkillStatus.FAILED
        return
    cube_a = body_q_in[first_cube + a]
    pos_a = wp.transform_get_translation(cube_a)
    if not wp.isfinite(pos_a):
        skill_status_out[world] = SkillStatus.FAILED
        return
    edge_a = cube_edge_m[a]
    yaw_a = yaw_of(wp.transform_get_rotation(cube_a))

    phase = phase_out[world]
    t = phase_time_out[world] + params.frame_dt_s
    phase_time_out[world] = t
    start_pos = start_pos_out[world]
    start_rot = start_rot_out[world]
    fault = fault_in[world]
    holds = kind == SkillKind.STACK or kind == SkillKind.RELEASE

    # The held cube's offset from the TCP: measured at MOVE start, then followed through MOVE
    # and PLACE; where it goes (`place`) and the hand's orientation there.
    offset = grasp_offset_out[world]
    if phase == SkillPhase.MOVE or phase == SkillPhase.PLACE:
        in_move = phase == SkillPhase.MOVE
        dropping = (fault & Fault.DROP) != 0
        offset = held_offset(offset, pos_a - tcp, edge_a, t, in_move, dropping, params.frame_dt_s)
        grasp_offset_out[world] = offset
    place = wp.vec3(0.0)
    place_rot = start_rot
    if holds:
        against = kind == SkillKind.RELEASE and b >= 0 and b < cube_count and b != a
        place, place_rot = place_pose(
            params, kind == SkillKind.STACK, against, body_q_in, first_cube, b, cube_edge_m,
            edge_a, yaw_a,
            wp.transform_get_rotation(tool), start_rot, place_xy_in[world], place_offset_in[world],
        )  # fmt: skip
    target, target_rot = phase_target(
        phase, kind, params, body_q_in, first_cube, cube_count, cube_edge_m, a, pos_a, yaw_a,
        place, place_rot, offset, start_pos, start_rot, ik_q_in[world, params.yaw_coord],
        ik_q_in[world, params.flange_coord],
    )  # fmt: skip
    duration = phase_duration(phase, params)
    if phase == SkillPhase.DESCEND:
        duration = descend_duration(duration, start_pos, target, params)
    s = eased(t, duration)
    if checks_reach(phase) and not reachable(target, params):
        skill_status_out[world] = SkillStatus.FAILED
        return

    cmd_rot = wp.quat_slerp(start_rot, target_rot, s)
    tcp_target_out[world] = start_pos + (target - start_pos) * s
    rot_target_out[world] = wp.vec4(cmd_rot[0], cmd_rot[1], cmd_rot[2], cmd_rot[3])
    finger_target_out[world] = phase_finger(phase, holds, fault, s, params)

    gripper_phase = phase == SkillPhase.CLOSE or phase == SkillPhase.OPEN
    if t >= duration and (gripper_phase or wp.length(tcp - target) < params.position_tolerance_m):
        nxt = next_phase(phase, kind)
        phase_out[world] = nxt
        phase_time_out[world] = 0.0
        start_pos_out[world] = target
        start_rot_out[world] = target_rot
        if nxt == SkillPhase.DONE:
            skill_status_out[world] = SkillStatus.DONE
    elif t >= duration + params.timeout_s:
        skill_status_out[world] = SkillStatus.FAILED
