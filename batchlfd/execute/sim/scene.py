"""What one world holds: the robot (from its description), a table whose top is z = 0 and the
cubes as free bodies; and the controller built over it (the phase machine's parameters, IK
over one arm).

Grasping is by friction only (condim 4 on pads and cubes, pad friction 1.5, ~20 N grip
from the finger position drives); there is no weld or attachment assist.
"""

import newton
import newton.ik as ik
import numpy as np
import warp as wp

from batchlfd.execute.sim import robot
from batchlfd.execute.sim.config import SimConfig
from batchlfd.kernels import skills


def default_cube_pos(cube_edges_m: np.ndarray, world_count: int) -> np.ndarray:
    """Cubes in a row along y at x = 0.5 m, resting on the table: (world_count, cube_count, 3)
    float32 [m]."""
    n = len(cube_edges_m)
    y = np.linspace(-0.3, 0.3, n) if n > 1 else np.zeros(1)
    pos = np.stack([np.full(n, 0.5), y, 0.5 * cube_edges_m], axis=1)
    return np.tile(pos, (world_count, 1, 1)).astype(np.float32)


def build_template(
    config: SimConfig, spec: robot.RobotSpec, home_q: np.ndarray, cube_edges_m: np.ndarray
) -> tuple[newton.ModelBuilder, robot.ArmLayout]:
    """One world: the robot `spec` at `home_q` (arm joints) [rad], the table, and a cube of
    each edge in `cube_edges_m` (cube_count,) [m] at `default_cube_pos`."""
    builder = newton.ModelBuilder()
    builder.rigid_gap = config.contact_gap_m  # shapes whose description names no gap
    newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
    layout = robot.add_robot(builder, spec, home_q, config.finger_open_m)
    table_cfg = newton.ModelBuilder.ShapeConfig(mu=config.cube_friction)
    builder.add_shape_box(
        -1,
        xform=wp.transform(wp.vec3(0.3, 0.0, -0.025), wp.quat_identity()),
        hx=0.9,
        hy=1.1,
        hz=0.025,
        cfg=table_cfg,
        label="table",
    )
    cube_cfg = newton.ModelBuilder.ShapeConfig(
        density=config.cube_density_kg_m3, mu=config.cube_friction, mu_torsional=0.01
    )
    start = default_cube_pos(cube_edges_m, 1)[0]
    for i, e in enumerate(cube_edges_m):
        body = builder.add_body(
            xform=wp.transform(wp.vec3(*start[i]), wp.quat_identity()), label=f"cube_{i}"
        )
        h = 0.5 * float(e)
        shape = builder.add_shape_box(body, hx=h, hy=h, hz=h, cfg=cube_cfg, label=f"cube_{i}")
        robot.set_condim(builder, shape, 4)
    return builder, layout


def skill_params(config: SimConfig, layout: robot.ArmLayout) -> skills.SkillParams:
    """The phase machine's parameters: `config`'s heights, tolerances and durations, and the
    robot's geometry and reach (`layout`)."""
    p = skills.SkillParams()
    for name in (
        "approach_height_m", "lift_height_m", "retract_height_m", "place_clearance_m", "beside_gap_m",
        "grasp_depth_m", "position_tolerance_m", "timeout_s", "approach_s", "descend_s",
        "close_s", "lift_s", "move_s", "place_s", "open_s", "retract_s", "finger_open_m",
        "finger_closed_m",
    ):  # fmt: skip
        setattr(p, name, float(getattr(config, name)))
    p.frame_dt_s = config.frame_dt_s
    p.shoulder_height_m = layout.shoulder_height_m
    p.tcp_from_wrist_m = layout.tcp_from_wrist_m
    p.reach_m = layout.upper_arm_m + layout.forearm_m - config.reach_margin_m
    p.carry_x_m, p.carry_y_m = (float(v) for v in config.carry_xy_m)
    # The finger pads' extent around the TCP, for choosing a grasp whose pads come down
    # beside no other cube (`grasp_yaw`).
    p.pad_outer_m = float(config.finger_open_m) + layout.pad_centre_m
    p.pad_half_width_m = layout.pad_half_width_m
    p.pad_tip_below_tcp_m = layout.pad_tip_below_tcp_m
    # A grasp that would turn the flange joint past three quarters of its range takes the
    # hand yaw half a turn away instead (`unwound_yaw`).
    f = layout.flange_coord
    p.unwind_at_rad = 0.75 * min(-layout.joint_lower[f], layout.joint_upper[f])
    p.yaw_coord = layout.yaw_coord
    p.flange_coord = f
    return p


def build_ik(
    config: SimConfig,
    spec: robot.RobotSpec,
    home_q: np.ndarray,
    layout: robot.ArmLayout,
    world_count: int,
    device: str,
    tcp_target: wp.array,
    rot_target: wp.array,
) -> tuple[newton.Model, ik.IKSolver]:
    """A one-arm model and a Levenberg-Marquardt IK solver (analytic Jacobian) over it with
    one problem per world: the TCP at `tcp_target` (world_count,) vec3 [m] with the hand at
    `rot_target` (world_count,) vec4 xyzw (the tool frame's), within the joint limits."""
    arm_builder = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(arm_builder)
    robot.add_robot(arm_builder, spec, home_q, config.finger_open_m)
    arm_model = arm_builder.finalize(device=device)
    n = layout.coord_count
    # Limits of the one-arm model: IKSolver applies them to every problem (tiling them
    # per world would make w times as many residuals, and overflow the tiled LM solve).
    lower = arm_model.joint_limit_lower.numpy()[:n]
    upper = arm_model.joint_limit_upper.numpy()[:n]
    objectives = [
        ik.IKObjectivePosition(layout.hand_body, wp.vec3(*layout.tcp_offset_m), tcp_target),
        ik.IKObjectiveRotation(layout.hand_body, wp.quat(*layout.tool_rot_xyzw), rot_target),
        ik.IKObjectiveJointLimit(
            wp.array(lower, dtype=wp.float32, device=device),
            wp.array(upper, dtype=wp.float32, device=device),
        ),
    ]
    ik_solver = ik.IKSolver(
        arm_model,
        world_count,
        objectives,
        jacobian_mode=ik.IKJacobianType.ANALYTIC,
        lambda_initial=0.1,
    )
    return arm_model, ik_solver
