"""Skill geometry and waypoints the phase machine (:mod:`batchlfd.kernels.skills`) needs more
than a line for: the controller settings, the yaw of cubes and of a down-pointing hand, the
arm's reach, the eased motion, the hover height of Approach, the longer Descend, where
Stack/Release put the held cube, and the running estimate of the held cube in the hand.

Frames: world frame = robot workspace frame, z up, metres; quaternions (x, y, z, w).
"""

import warp as wp


@wp.struct
class SkillParams:
    """Controller settings (SI units), copied from `SimConfig`."""

    frame_dt_s: float
    approach_height_m: float
    lift_height_m: float
    retract_height_m: float
    place_clearance_m: float
    beside_gap_m: float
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
    pad_outer_m: float
    pad_half_width_m: float
    pad_tip_below_tcp_m: float
    unwind_at_rad: float
    yaw_coord: int  # the base-yaw joint's coordinate in the IK's joint_q
    flange_coord: int  # ... and the flange joint's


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


@wp.func
def pads_blocked(
    p: SkillParams,
    body_q: wp.array[wp.transform],
    first_cube: int,
    cube_count: int,
    cube_edge_m: wp.array[float],
    a: int,
    pos_a: wp.vec3,
    yaw: float,
) -> bool:
    """Whether a finger pad of a grasp of cube `a` with hand yaw `yaw` [rad] would come down
    on another cube: one whose side faces the pads' outer faces (the closing axis is
    (cos yaw, sin yaw)) closer than they reach, within the pads' width, and whose top is
    above the pad tips."""
    u = wp.vec2(wp.cos(yaw), wp.sin(yaw))
    v = wp.vec2(-u[1], u[0])
    blocked = bool(False)
    for c in range(cube_count):
        if c != a:
            q = wp.transform_get_translation(body_q[first_cube + c])
            half_c = 0.5 * cube_edge_m[c]
            d = wp.vec2(q[0] - pos_a[0], q[1] - pos_a[1])
            along = wp.abs(wp.dot(d, u)) - half_c
            across = wp.abs(wp.dot(d, v)) - half_c
            high = q[2] + half_c > pos_a[2] - p.pad_tip_below_tcp_m
            if wp.isfinite(q) and high and along < p.pad_outer_m and across < p.pad_half_width_m:
                blocked = True
    return blocked


@wp.func
def wrap_pi(a: float) -> float:
    """Angle wrapped into [-pi, pi)."""
    return a - 2.0 * wp.pi * wp.floor(a / (2.0 * wp.pi) + 0.5)


@wp.func
def unwound_yaw(yaw: float, pos_a: wp.vec3, q1: float, q6: float, hand_yaw_now: float,
                unwind_at: float) -> float:  # fmt: skip
    """`yaw` [rad], unless it would turn the flange joint past `unwind_at` [rad]: then, of the
    hand yaws `yaw` + k pi (one grasp: the pads are symmetric), the one that leaves it
    nearest zero. For a hand pointing down, joint 6 = joint 1 - hand yaw; joint 1 turns to
    the cube's azimuth and the hand turns the short way, so grasp after grasp could wind
    joint 6 up to its limit (360 degrees on the A0509), where the arm can no longer turn the
    hand and every Pick fails. (Unwinding at every grasp turned the hand half round more
    often, and more Stacks failed: an H100 run of 8,192 goal3 rollouts.)"""
    q1_to = wp.atan2(pos_a[1], pos_a[0])
    best = yaw
    if wp.abs(q6 + (q1_to - q1) - wrap_pi(yaw - hand_yaw_now)) > unwind_at:
        best_q6 = float(1.0e9)
        for k in range(3):
            y = yaw + float(k - 1) * wp.pi
            q6_to = q6 + (q1_to - q1) - wrap_pi(y - hand_yaw_now)
            if wp.abs(q6_to) < best_q6:
                best_q6 = wp.abs(q6_to)
                best = y
    return best


@wp.func
def grasp_yaw(
    p: SkillParams,
    body_q: wp.array[wp.transform],
    first_cube: int,
    cube_count: int,
    cube_edge_m: wp.array[float],
    a: int,
    pos_a: wp.vec3,
    yaw_a: float,
    q1: float,
    q6: float,
    hand_yaw_now: float,
) -> float:
    """The hand's yaw [rad] to take cube `a`: square to its faces, the nearest such to the
    arm's azimuth, or a quarter turn from it when only that one brings the pads down beside
    no other cube (a cube against another on its closing axis is taken across the free
    faces); half a turn from that when it would wind the flange joint past
    ``p.unwind_at_rad`` (`unwound_yaw`; `q1`, `q6` the IK's joints 1 and 6 [rad] now,
    `hand_yaw_now` the hand's yaw now)."""
    azimuth = wp.atan2(pos_a[1], pos_a[0])
    yaw = azimuth + wrap_quarter(yaw_a - azimuth)
    turned = yaw + 0.5 * wp.pi
    blocked = pads_blocked(p, body_q, first_cube, cube_count, cube_edge_m, a, pos_a, yaw)
    free = not pads_blocked(p, body_q, first_cube, cube_count, cube_edge_m, a, pos_a, turned)
    if blocked and free:
        yaw = turned
    return unwound_yaw(yaw, pos_a, q1, q6, hand_yaw_now, p.unwind_at_rad)


@wp.func
def descend_duration(duration: float, start_pos: wp.vec3, target: wp.vec3, p: SkillParams) -> float:
    """Duration [s] of a Descend to `target` from `start_pos`: from higher than the approach
    point over the cube alone, at the usual speed, so longer. (SimConfig keeps the approach
    height above the grasp depth.)"""
    d = duration
    drop = start_pos[2] - target[2]
    usual = p.approach_height_m - p.grasp_depth_m
    if drop > usual:
        d = duration * drop / usual
    return d


@wp.func
def place_pose(
    p: SkillParams,
    onto_b: bool,
    against_b: bool,
    body_q: wp.array[wp.transform],
    first_cube: int,
    b: int,
    cube_edge_m: wp.array[float],
    edge_a: float,
    yaw_a: float,
    hand_rot: wp.quat,
    start_rot: wp.quat,
    place_xy: wp.vec2,
    place_offset: wp.vec2,
) -> tuple[wp.vec3, wp.quat]:
    """Where the held cube's centre goes [m] and the hand's orientation there: on cube `b`
    (`onto_b`, Stack) shifted by `place_offset` [m]; on the table against cube `b`
    (`against_b`, a Release that leaves its cube touching b), on the face of b that looks
    towards `place_xy`, `beside_gap_m` from it (`place_offset` less any part of it into b),
    the held cube turned to b's faces and the fingers (tool x) closing along that face, so
    that neither finger comes between the cubes; or on the table at `place_xy` + `place_offset` (Release) with the hand as it was
    when the phase began (`start_rot`)."""
    dxy = place_xy + place_offset
    place = wp.vec3(dxy[0], dxy[1], 0.5 * edge_a + p.place_clearance_m)
    place_rot = start_rot
    if onto_b or against_b:
        cube_b = body_q[first_cube + b]
        pos_b = wp.transform_get_translation(cube_b)
        yaw_b = yaw_of(wp.transform_get_rotation(cube_b))
        # The held cube's yaw relative to the hand is fixed; turn the hand so it matches b.
        cube_in_hand = yaw_a - hand_yaw(hand_rot)
        start_yaw = hand_yaw(start_rot)
        if onto_b:
            lift = 0.5 * (edge_a + cube_edge_m[b]) + p.place_clearance_m
            place = pos_b + wp.vec3(place_offset[0], place_offset[1], lift)
            place_rot = hand_down(start_yaw + wrap_quarter(yaw_b - cube_in_hand - start_yaw))
        else:
            # b's face normal nearest the direction of place_xy; the fingers close across it.
            toward = wp.atan2(place_xy[1] - pos_b[1], place_xy[0] - pos_b[0])
            normal = toward + wrap_quarter(yaw_b - toward)
            fingers = normal + 0.5 * wp.pi
            fingers = fingers + wp.pi * wp.floor((start_yaw - fingers) / wp.pi + 0.5)
            yaw = fingers + wrap_quarter(yaw_b - cube_in_hand - fingers)
            place_rot = hand_down(yaw)
            reach = 0.5 * (edge_a + cube_edge_m[b]) + p.beside_gap_m
            n = wp.vec2(wp.cos(normal), wp.sin(normal))
            # A placement error slides the cube along b's face or away from it, never into b.
            off = place_offset - wp.min(wp.dot(place_offset, n), 0.0) * n
            place = wp.vec3(
                pos_b[0] + n[0] * reach + off[0],
                pos_b[1] + n[1] * reach + off[1],
                0.5 * edge_a + p.place_clearance_m,
            )
    return place, place_rot


@wp.func
def held_offset(
    offset: wp.vec3,
    rel: wp.vec3,
    edge_a: float,
    t: float,
    in_move: bool,
    dropping: bool,
    frame_dt: float,
) -> wp.vec3:
    """The held cube's centre seen from the TCP [m] after a frame of Move (`in_move`) or
    Place at phase time `t` [s], given `offset`, the estimate so far, and `rel`, where the
    cube is seen now: measured in Move's first frame, then followed (`follow_grasp`, in
    Place horizontally only); while the cube is being dropped (`dropping`) it stays."""
    out = offset
    if in_move and t <= frame_dt * 1.5:
        out = wp.vec3(0.0)
        if wp.length(rel) < edge_a:
            out = rel
    elif not dropping:
        out = follow_grasp(offset, rel, edge_a, frame_dt, not in_move)
    return out
