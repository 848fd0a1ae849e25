"""Per-world skill phase machine: waypoints for PICK / RELEASE / STACK / UNSTACK.

One thread per world. Each frame (one control step = `substeps` physics steps) the
machine reads the live TCP and cube poses, interpolates a Cartesian TCP target from the
pose commanded when the phase began towards the phase's waypoint, sets the finger
target, and moves to the next phase once the phase's nominal duration is over and the
TCP is within tolerance of the waypoint. Worlds at different skills and phases run in
the same launch (after Newton's `examples/ik/example_ik_cube_stacking.py`).

Phases per skill:
    PICK, UNSTACK:   APPROACH -> DESCEND -> CLOSE -> LIFT -> DONE
    STACK, RELEASE:  MOVE -> PLACE -> OPEN -> RETRACT -> DONE

A skill FAILS only when the controller gives up: a waypoint beyond the arm's reach with
a top-down hand, a bad cube index, a non-finite state, or a phase that overruns its
duration by `timeout_s` (e.g. IK cannot get there). Cubes slipping is not a failure.
The hand always points down; its yaw follows the cube's yaw (mod 90 deg).

Frames: world frame = robot workspace frame, z up, metres; quaternions (x, y, z, w).
"""

from enum import IntEnum

import warp as wp


class SkillKind(IntEnum):
    NONE = 0
    PICK = 1
    RELEASE = 2
    STACK = 3
    UNSTACK = 4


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


@wp.struct
class SkillParams:
    """Controller settings (SI units), copied from `SimConfig`."""

    frame_dt_s: float
    approach_height_m: float
    lift_height_m: float
    retract_height_m: float
    place_clearance_m: float
    grasp_depth_m: float
    position_tolerance_m: float
    timeout_s: float
    approach_s: float
    descend_s: float
    close_s: float
    lift_s: float
    move_s: float
    place_s: float
    open_s: float
    retract_s: float
    finger_open_m: float
    finger_closed_m: float
    shoulder_height_m: float
    tcp_from_wrist_m: float
    reach_m: float
    carry_x_m: float
    carry_y_m: float


@wp.func
def yaw_of(q: wp.quat) -> float:
    """Rotation about world z [rad] of a frame whose z axis is (roughly) vertical."""
    return wp.atan2(2.0 * (q[3] * q[2] + q[0] * q[1]), 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]))


@wp.func
def wrap_quarter(a: float) -> float:
    """Angle wrapped into [-pi/4, pi/4) (a cube looks the same every 90 deg)."""
    h = 0.5 * wp.pi
    return a - h * wp.floor(a / h + 0.5)


@wp.func
def hand_down(yaw: float) -> wp.quat:
    """Hand orientation pointing straight down (tool z = -world z), turned by `yaw` [rad]."""
    return wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), yaw) * wp.quat_from_axis_angle(
        wp.vec3(0.0, 1.0, 0.0), wp.pi
    )


@wp.func
def hand_yaw(q: wp.quat) -> float:
    """Yaw [rad] of a down-pointing hand orientation (inverse of `hand_down`)."""
    r = q * wp.quat_inverse(wp.quat_from_axis_angle(wp.vec3(0.0, 1.0, 0.0), wp.pi))
    return yaw_of(r)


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


# Time constant [s] of the running estimate of where the held cube sits in the hand: it
# follows a cube that moves in the fingers during the carry and averages out the cube's
# swing when the hand stops.
GRASP_FOLLOW_S = wp.constant(0.1)


@wp.func
def follow_grasp(offset: wp.vec3, rel: wp.vec3, edge: float, frame_dt: float, xy_only: bool) -> wp.vec3:
    """The grasp-offset estimate after one frame of `frame_dt` [s] in which the cube centre was
    seen at `rel` from the TCP; unchanged when the cube is not between the fingers. With
    `xy_only` its height stays: while Place goes down, a cube that touches the one below
    slides up in the fingers, and following that would drive the hand down further."""
    if wp.length(rel) >= edge:
        return offset
    out = offset + (rel - offset) * (1.0 - wp.exp(-frame_dt / GRASP_FOLLOW_S))
    if xy_only:
        out = wp.vec3(out[0], out[1], offset[2])
    return out


@wp.func
def reachable(target: wp.vec3, p: SkillParams) -> bool:
    wrist = target + wp.vec3(0.0, 0.0, p.tcp_from_wrist_m)
    return wp.length(wrist - wp.vec3(0.0, 0.0, p.shoulder_height_m)) <= p.reach_m


@wp.kernel(enable_backward=False)
def start_skill_kernel(
    # Model:
    bodies_per_world: int,
    hand_body: int,
    tcp_offset_m: wp.vec3,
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
    hand = body_q_in[world * bodies_per_world + hand_body]
    skill_kind_out[world] = kind
    skill_status_out[world] = SkillStatus.RUNNING
    if kind == SkillKind.PICK or kind == SkillKind.UNSTACK:
        phase_out[world] = SkillPhase.APPROACH
    else:
        phase_out[world] = SkillPhase.MOVE
    phase_time_out[world] = 0.0
    cube_a_out[world] = cube_a_in[world]
    cube_b_out[world] = cube_b_in[world]
    place_xy_out[world] = place_xy_in[world]
    start_pos_out[world] = wp.transform_point(hand, tcp_offset_m)
    start_rot_out[world] = wp.transform_get_rotation(hand)


@wp.func
def eased(t: float, duration: float) -> float:
    """How far [0, 1] a phase's motion is at time `t` of `duration`: smoothstep, so the hand
    starts and stops at rest."""
    s = wp.clamp(t / duration, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


@wp.func
def approach_hover_z(
    body_q: wp.array[wp.transform],
    first_cube: int,
    cube_count: int,
    cube_edge_m: wp.array[float],
    a: int,
    pos_a: wp.vec3,
) -> float:
    """Height [m] of the highest cube centre among cube `a` and the cubes whose centres are
    horizontally closer to its centre than the two cubes' edges added (for equal cubes, two
    edges): the cubes beside `a` that the open fingers could touch on the way down. A tower
    farther off that the palm overhangs is not looked at."""
    z = pos_a[2]
    for c in range(cube_count):
        if c != a:
            p = wp.transform_get_translation(body_q[first_cube + c])
            reach = cube_edge_m[a] + cube_edge_m[c]
            dx = p[0] - pos_a[0]
            dy = p[1] - pos_a[1]
            if wp.isfinite(p) and dx * dx + dy * dy < reach * reach:
                z = wp.max(z, p[2])
    return z


@wp.kernel(enable_backward=False)
def skill_step_kernel(
    # Model:
    params: SkillParams,
    bodies_per_world: int,
    hand_body: int,
    tcp_offset_m: wp.vec3,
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
    hand = body_q_in[base + hand_body]
    tcp = wp.transform_point(hand, tcp_offset_m)
    finite = wp.isfinite(tcp)

    kind = skill_kind_in[world]
    a = cube_a_in[world]
    b = cube_b_in[world]
    needs_b = kind == SkillKind.STACK or kind == SkillKind.UNSTACK
    if a < 0 or a >= cube_count or (needs_b and (b < 0 or b >= cube_count or b == a)) or not finite:
        skill_status_out[world] = SkillStatus.FAILED
        return

    cube_a = body_q_in[base + cube_body_start + a]
    pos_a = wp.transform_get_translation(cube_a)
    if not wp.isfinite(pos_a):
        skill_status_out[world] = SkillStatus.FAILED
        return
    edge_a = cube_edge_m[a]
    yaw_a = yaw_of(wp.transform_get_rotation(cube_a))

    phase = phase_out[world]
    t = phase_time_out[world] + params.frame_dt_s
    phase_time_out[world] = t
    duration = phase_duration(phase, params)
    s = eased(t, duration)

    start_pos = start_pos_out[world]
    start_rot = start_rot_out[world]
    target = start_pos
    target_rot = start_rot
    finger = params.finger_open_m
    holds = kind == SkillKind.STACK or kind == SkillKind.RELEASE
    if holds:
        finger = params.finger_closed_m
    gripper_phase = False
    check_reach = False

    # Where the held cube's centre goes, and its offset from the TCP: measured at MOVE start,
    # then followed through MOVE and PLACE (`follow_grasp`).
    place = wp.vec3(0.0)
    place_rot = start_rot
    offset = grasp_offset_out[world]
    if holds:
        dxy = place_xy_in[world] + place_offset_in[world]
        if kind == SkillKind.STACK:
            cube_b = body_q_in[base + cube_body_start + b]
            pos_b = wp.transform_get_translation(cube_b)
            yaw_b = yaw_of(wp.transform_get_rotation(cube_b))
            lift = 0.5 * (edge_a + cube_edge_m[b]) + params.place_clearance_m
            place = pos_b + wp.vec3(place_offset_in[world][0], place_offset_in[world][1], lift)
            # The held cube's yaw relative to the hand is fixed; turn the hand so it matches b.
            cube_in_hand = yaw_a - hand_yaw(wp.transform_get_rotation(hand))
            start_yaw = hand_yaw(start_rot)
            place_rot = hand_down(start_yaw + wrap_quarter(yaw_b - cube_in_hand - start_yaw))
        else:
            place = wp.vec3(dxy[0], dxy[1], 0.5 * edge_a + params.place_clearance_m)

    if phase == SkillPhase.APPROACH:
        azimuth = wp.atan2(pos_a[1], pos_a[0])
        # Above the cube, and above every cube near it: Descend then goes straight down past
        # a tower beside it, where a straight line from the hand would sweep the tower's top.
        hover = approach_hover_z(body_q_in, base + cube_body_start, cube_count, cube_edge_m, a, pos_a)
        target = wp.vec3(pos_a[0], pos_a[1], hover + params.approach_height_m)
        target_rot = hand_down(azimuth + wrap_quarter(yaw_a - azimuth))
        check_reach = True
    elif phase == SkillPhase.DESCEND:
        target = pos_a + wp.vec3(0.0, 0.0, params.grasp_depth_m)
        # Descend from higher than the approach point over the cube alone at the usual speed:
        # longer. (SimConfig keeps the approach height above the grasp depth.)
        drop = start_pos[2] - target[2]
        usual = params.approach_height_m - params.grasp_depth_m
        if drop > usual:
            duration = duration * drop / usual
            s = eased(t, duration)
        check_reach = True
    elif phase == SkillPhase.CLOSE:
        gripper_phase = True
        finger = params.finger_open_m + (params.finger_closed_m - params.finger_open_m) * s
    elif phase == SkillPhase.LIFT:
        target = wp.vec3(start_pos[0], start_pos[1], wp.max(params.lift_height_m, start_pos[2]))
        finger = params.finger_closed_m
        if (fault_in[world] & Fault.GRASP) != 0:
            finger = params.finger_open_m
    elif phase == SkillPhase.CLEAR:
        # The learned Pick/Unstack end with the cube clear of everything (touching nothing,
        # above nothing): carry it to a spot outside the cube area, at lift height.
        target = wp.vec3(params.carry_x_m, params.carry_y_m, wp.max(params.lift_height_m, start_pos[2]))
        finger = params.finger_closed_m
        check_reach = True
        if (fault_in[world] & Fault.GRASP) != 0:
            finger = params.finger_open_m
    elif phase == SkillPhase.MOVE:
        rel = pos_a - tcp
        if t <= params.frame_dt_s * 1.5:
            offset = wp.vec3(0.0)
            if wp.length(rel) < edge_a:
                offset = rel
        elif (fault_in[world] & Fault.DROP) == 0:  # not a cube being dropped
            offset = follow_grasp(offset, rel, edge_a, params.frame_dt_s, False)
        grasp_offset_out[world] = offset
        target = place - offset + wp.vec3(0.0, 0.0, params.approach_height_m)
        target_rot = place_rot
        check_reach = True
        if (fault_in[world] & Fault.DROP) != 0 and s >= 0.5:
            finger = params.finger_open_m
    elif phase == SkillPhase.PLACE:
        if (fault_in[world] & Fault.DROP) == 0:
            offset = follow_grasp(offset, pos_a - tcp, edge_a, params.frame_dt_s, True)
        grasp_offset_out[world] = offset
        target = place - offset
        check_reach = True
        if (fault_in[world] & Fault.DROP) != 0:
            finger = params.finger_open_m
    elif phase == SkillPhase.OPEN:
        gripper_phase = True
        finger = params.finger_closed_m + (params.finger_open_m - params.finger_closed_m) * s
    elif phase == SkillPhase.RETRACT:
        target = start_pos + wp.vec3(0.0, 0.0, params.retract_height_m)
        finger = params.finger_open_m

    if check_reach and not reachable(target, params):
        skill_status_out[world] = SkillStatus.FAILED
        return

    cmd = start_pos + (target - start_pos) * s
    cmd_rot = wp.quat_slerp(start_rot, target_rot, s)
    tcp_target_out[world] = cmd
    rot_target_out[world] = wp.vec4(cmd_rot[0], cmd_rot[1], cmd_rot[2], cmd_rot[3])
    finger_target_out[world] = finger

    arrived = gripper_phase or wp.length(tcp - target) < params.position_tolerance_m
    if t >= duration and arrived:
        next_phase = phase + 1
        if phase == SkillPhase.LIFT:
            next_phase = int(SkillPhase.CLEAR)
        elif phase == SkillPhase.CLEAR or phase == SkillPhase.RETRACT:
            next_phase = int(SkillPhase.DONE)
        phase_out[world] = next_phase
        phase_time_out[world] = 0.0
        start_pos_out[world] = target
        start_rot_out[world] = target_rot
        if next_phase == SkillPhase.DONE:
            skill_status_out[world] = SkillStatus.DONE
    elif t >= duration + params.timeout_s:
        skill_status_out[world] = SkillStatus.FAILED
