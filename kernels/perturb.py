"""Perturbation kernels: seeded per world, so the same seed gives the same run.

Every kernel draws from `wp.rand_init(seed + EVENT_STRIDE * event, rollout)` where `event`
counts the actions (or observations) of that world's current rollout and `rollout` is the
rollout the world runs (its index, unless finished worlds are refilled with new rollouts),
so each rollout and each action has its own reproducible stream regardless of how many
worlds run together.

Cube free-joint coordinates are (px, py, pz, qx, qy, qz, qw) starting at
`world * coords_per_world + cube_coord_start + 7 * cube`; their six velocity
coordinates start at `world * dofs_per_world + cube_dof_start + 6 * cube`.
"""

import warp as wp

from batchlfd.kernels.skills import Fault, SkillKind

EVENT_STRIDE = wp.constant(9973)
# Separate streams for the kinds of perturbation sampled at the same event.
STREAM_FAULT = wp.constant(0)
STREAM_DISPLACE = wp.constant(3)
STREAM_REACH = wp.constant(5)
STREAM_NOISE = wp.constant(7)
STREAM_NOISE_CUBE = wp.constant(11)  # per-cube Gaussian draws, keyed by (rollout, cube)


@wp.func
def world_rng(seed: int, stream: int, event: int, rollout: int) -> wp.uint32:
    return wp.rand_init(seed + stream + EVENT_STRIDE * event, rollout)


@wp.kernel(enable_backward=False)
def sample_action_faults_kernel(
    # Model:
    seed: int,
    grasp_rate: float,
    drop_rate: float,
    placement_rate: float,
    placement_magnitude_m: float,
    # Data in:
    event_in: wp.array[wp.int32],
    rollout_in: wp.array[wp.int32],
    kind_in: wp.array[wp.int32],
    # Data out:
    fault_out: wp.array[wp.int32],
    place_offset_out: wp.array[wp.vec2],
):
    """Per world starting an action (kind not NONE), decide its controller faults and
    placement error; other worlds are left as they are.

    Grasp failure applies to PICK/UNSTACK, drop and placement error to STACK/RELEASE.
    The placement offset has length `placement_magnitude_m` in a uniform direction.
    """
    world = wp.tid()
    kind = kind_in[world]
    if kind == SkillKind.NONE:
        return
    rng = world_rng(seed, STREAM_FAULT, event_in[world], rollout_in[world])
    grasps = kind == SkillKind.PICK or kind == SkillKind.UNSTACK
    places = kind == SkillKind.STACK or kind == SkillKind.RELEASE
    fault = int(0)  # noqa: RUF046, UP018 (Warp: a dynamic variable, mutated below)
    if wp.randf(rng) < grasp_rate and grasps:
        fault = fault | int(Fault.GRASP)
    if wp.randf(rng) < drop_rate and places:
        fault = fault | int(Fault.DROP)
    offset = wp.vec2(0.0)
    u = wp.randf(rng)
    angle = wp.randf(rng) * 2.0 * wp.pi
    if u < placement_rate and places:
        offset = placement_magnitude_m * wp.vec2(wp.cos(angle), wp.sin(angle))
    fault_out[world] = fault
    place_offset_out[world] = offset


@wp.func
def pick_free_cube(rng: wp.uint32, cube_count: int, held: int) -> int:
    """A uniformly random cube index other than `held` (-1 if there is none)."""
    count = cube_count
    if held >= 0:
        count = cube_count - 1
    if count <= 0:
        return -1
    c = wp.min(int(wp.randf(rng) * float(count)), count - 1)
    if held >= 0 and c >= held:
        c = c + 1
    return c


@wp.func
def zero_cube_velocity(joint_qd: wp.array[float], start: int):
    for k in range(6):
        joint_qd[start + k] = 0.0


@wp.kernel(enable_backward=False)
def displace_cube_kernel(
    # Model:
    seed: int,
    rate: float,
    magnitude_m: float,
    cube_count: int,
    coords_per_world: int,
    dofs_per_world: int,
    cube_coord_start: int,
    cube_dof_start: int,
    # Data in:
    event_in: wp.array[wp.int32],
    rollout_in: wp.array[wp.int32],
    held_in: wp.array[wp.int32],
    acting_in: wp.array[wp.int32],
    # Data out:
    moved_out: wp.array[wp.int32],
    joint_q_out: wp.array[float],
    joint_qd_out: wp.array[float],
):
    """In worlds whose action just ended (`acting_in` 1), with probability `rate`, slide a
    random cube (not the held one) by `magnitude_m` horizontally in a uniform direction;
    `moved_out` gets its index or -1."""
    world = wp.tid()
    rng = world_rng(seed, STREAM_DISPLACE, event_in[world], rollout_in[world])
    u = wp.randf(rng)
    angle = wp.randf(rng) * 2.0 * wp.pi
    c = pick_free_cube(rng, cube_count, held_in[world])
    moved_out[world] = -1
    if acting_in[world] == 0 or u >= rate or c < 0:
        return
    q = world * coords_per_world + cube_coord_start + 7 * c
    joint_q_out[q + 0] = joint_q_out[q + 0] + magnitude_m * wp.cos(angle)
    joint_q_out[q + 1] = joint_q_out[q + 1] + magnitude_m * wp.sin(angle)
    zero_cube_velocity(joint_qd_out, world * dofs_per_world + cube_dof_start + 6 * c)
    moved_out[world] = c


@wp.kernel(enable_backward=False)
def push_out_of_reach_kernel(
    # Model:
    seed: int,
    rate: float,
    radius_m: float,
    cube_count: int,
    coords_per_world: int,
    dofs_per_world: int,
    cube_coord_start: int,
    cube_dof_start: int,
    cube_edge_m: wp.array[float],
    # Data in:
    event_in: wp.array[wp.int32],
    rollout_in: wp.array[wp.int32],
    held_in: wp.array[wp.int32],
    acting_in: wp.array[wp.int32],
    # Data out:
    moved_out: wp.array[wp.int32],
    joint_q_out: wp.array[float],
    joint_qd_out: wp.array[float],
):
    """In worlds whose action just ended, with probability `rate`, move a random cube (not
    the held one) onto the table at `radius_m` from the robot base, keeping its azimuth,
    upright; `moved_out` as above."""
    world = wp.tid()
    rng = world_rng(seed, STREAM_REACH, event_in[world], rollout_in[world])
    u = wp.randf(rng)
    c = pick_free_cube(rng, cube_count, held_in[world])
    moved_out[world] = -1
    if acting_in[world] == 0 or u >= rate or c < 0:
        return
    q = world * coords_per_world + cube_coord_start + 7 * c
    azimuth = wp.atan2(joint_q_out[q + 1], joint_q_out[q + 0])
    joint_q_out[q + 0] = radius_m * wp.cos(azimuth)
    joint_q_out[q + 1] = radius_m * wp.sin(azimuth)
    joint_q_out[q + 2] = 0.5 * cube_edge_m[c] + 0.001
    half = 0.5 * azimuth
    joint_q_out[q + 3] = 0.0
    joint_q_out[q + 4] = 0.0
    joint_q_out[q + 5] = wp.sin(half)
    joint_q_out[q + 6] = wp.cos(half)
    zero_cube_velocity(joint_qd_out, world * dofs_per_world + cube_dof_start + 6 * c)
    moved_out[world] = c


@wp.kernel(enable_backward=False)
def observation_noise_kernel(
    # Model:
    seed: int,
    rate: float,
    std_m: float,
    # Data in:
    event_in: wp.array[wp.int32],
    rollout_in: wp.array[wp.int32],
    cube_pos_in: wp.array2d[wp.vec3],
    # Data out:
    cube_pos_out: wp.array2d[wp.vec3],
):
    """Copy of the cube positions (world_count, cube_count) with Gaussian noise of std
    `std_m` on each axis, in the worlds whose observation is noisy (probability `rate`)."""
    world, i = wp.tid()
    rng = world_rng(seed, STREAM_NOISE, event_in[world], rollout_in[world])
    noisy = wp.randf(rng) < rate
    rng_i = wp.rand_init(
        seed + STREAM_NOISE_CUBE + EVENT_STRIDE * event_in[world],
        rollout_in[world] * cube_pos_in.shape[1] + i,
    )
    p = cube_pos_in[world, i]
    if noisy:
        p = p + std_m * wp.vec3(wp.randn(rng_i), wp.randn(rng_i), wp.randn(rng_i))
    cube_pos_out[world, i] = p


@wp.kernel(enable_backward=False)
def restart_streams_kernel(
    # Data in:
    worlds_in: wp.array[wp.int32],
    rollouts_in: wp.array[wp.int32],
    # Data out:
    rollout_out: wp.array[wp.int32],
    action_out: wp.array[wp.int32],
    observation_out: wp.array[wp.int32],
):
    """World worlds_in[k] starts rollout rollouts_in[k]: its counters go back to zero."""
    k = wp.tid()
    world = worlds_in[k]
    rollout_out[world] = rollouts_in[k]
    action_out[world] = 0
    observation_out[world] = 0


@wp.kernel(enable_backward=False)
def advance_counter_kernel(
    # Data in:
    worlds_in: wp.array[wp.int32],
    # Data out:
    counter_out: wp.array[wp.int32],
):
    """counter_out[worlds_in[k]] += 1 (distinct worlds, one thread each)."""
    world = worlds_in[wp.tid()]
    counter_out[world] = counter_out[world] + 1
