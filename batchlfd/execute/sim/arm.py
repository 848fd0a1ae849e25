"""A Doosan A0509-class 6-DOF arm with a parallel gripper, built from primitive shapes.

Kinematics follow the A0509's published modified Denavit-Hartenberg parameters
(d1 = 0.1555 m, a2 = 0.409 m, d4 = 0.367 m, d6 = 0.124 m; no lateral offsets), i.e.
0.9 m from the shoulder axis to the flange, and its joint ranges: +-360 deg on joints
1, 2, 4, 5, 6 and +-150 deg on joint 3 (elbow). The chain is re-expressed with all joint
frames aligned to the world in the zero pose (arm pointing straight up):

    j1 yaw (z) at the base, z = 0
    j2 pitch (y) at the shoulder, z = 0.1555 m
    j3 pitch (y) at the elbow, 0.409 m above the shoulder
    j4 roll (z, along the forearm), wrist centre 0.367 m above the elbow
    j5 pitch (y) at the wrist centre
    j6 roll (z) of the flange, 0.124 m beyond the wrist centre

The gripper is assumed (not an A0509 part): a 30 mm palm box on the flange and two
prismatic finger pads closing along the tool x axis, each travelling 0..45 mm from the
centre line (0..90 mm opening). The tool centre point (TCP) lies between the pads,
`TCP_FROM_WRIST_M` from the wrist centre along the tool z axis. With the hand pointing
straight down, the wrist centre must be within a2 + d4 = 0.776 m of the shoulder, so a
top-down grasp reaches about 0.77 m horizontally from the base (not the full 0.9 m).

Masses come from shape densities (~15 kg of links); gravity compensation is turned on
for the arm links in MuJoCo (as in Newton's cube-stacking example), so position
targets are tracked without a steady-state sag.
"""

from dataclasses import dataclass

import newton
import numpy as np
import warp as wp

SHOULDER_HEIGHT_M = 0.1555
UPPER_ARM_M = 0.409
FOREARM_M = 0.367
WRIST_TO_FLANGE_M = 0.124
JOINT6_FROM_WRIST_M = 0.060
PALM_THICKNESS_M = 0.030
FINGER_LENGTH_M = 0.045
FINGER_TRAVEL_M = 0.045
PAD_HALF_WIDTH_M = 0.02  # a finger pad's half extent across the closing direction (tool y)
PAD_HALF_THICKNESS_M = 0.008  # ... and along it (tool x)
TCP_BELOW_PALM_M = 0.032
TCP_FROM_WRIST_M = WRIST_TO_FLANGE_M + PALM_THICKNESS_M + TCP_BELOW_PALM_M

ARM_JOINT_COUNT = 6
FINGER_JOINT_COUNT = 2
JOINT_LIMIT_RAD = np.deg2rad([360.0, 360.0, 150.0, 360.0, 360.0, 360.0])


@dataclass(frozen=True)
class ArmLayout:
    """Indices of the arm inside the builder it was added to (first world-local copy).

    body_start: first body of the arm (link 1); bodies run link1..link6, finger_l, finger_r.
    hand_body: body carrying the palm and the TCP (link 6).
    tcp_offset_m: TCP in the hand body's frame (m).
    coord_count: joint coordinates of the arm + fingers (6 + 2).
    """

    body_start: int
    body_count: int
    hand_body: int
    finger_bodies: tuple[int, int]
    tcp_offset_m: tuple[float, float, float]
    coord_count: int
    shape_start: int
    shape_count: int


def set_condim(builder: newton.ModelBuilder, shape: int, condim: int) -> None:
    """Set MuJoCo's contact dimensionality of one shape (3 sliding, 4 + torsional)."""
    attr = builder.custom_attributes["mujoco:condim"]
    if attr.values is None:
        attr.values = {}
    attr.values[shape] = condim


def home_joint_q(tcp_pos_m: tuple[float, float, float] = (0.35, 0.0, 0.30)) -> np.ndarray:
    """Joint angles (6,) [rad] putting the TCP at `tcp_pos_m` with the hand pointing down.

    Closed-form for the spherical-wrist chain above (elbow-up branch, j1 facing the target).
    """
    x, y, z = tcp_pos_m
    yaw = np.arctan2(y, x)
    r = np.hypot(x, y)
    wz = z + TCP_FROM_WRIST_M - SHOULDER_HEIGHT_M
    dist = np.hypot(r, wz)
    cos3 = (dist**2 - UPPER_ARM_M**2 - FOREARM_M**2) / (2.0 * UPPER_ARM_M * FOREARM_M)
    if abs(cos3) > 1.0:
        raise ValueError(f"home TCP {tcp_pos_m} is out of the arm's reach")
    q3 = np.arccos(cos3)
    q2 = np.arctan2(r, wz) - np.arctan2(
        FOREARM_M * np.sin(q3), UPPER_ARM_M + FOREARM_M * np.cos(q3)
    )
    q5 = np.pi - q2 - q3
    return np.array([yaw, q2, q3, 0.0, q5, 0.0], dtype=np.float32)


# Heights of the joint frames in the zero pose (arm pointing up) [m], and the palm in the
# link-6 frame [m].
_ELBOW_Z_M = SHOULDER_HEIGHT_M + UPPER_ARM_M
_WRIST_Z_M = _ELBOW_Z_M + FOREARM_M
_JOINT4_Z_M = _ELBOW_Z_M + 0.5 * FOREARM_M
_JOINT6_Z_M = _WRIST_Z_M + JOINT6_FROM_WRIST_M
_FLANGE_IN_LINK6_M = WRIST_TO_FLANGE_M - JOINT6_FROM_WRIST_M
_PALM_BOTTOM_IN_LINK6_M = _FLANGE_IN_LINK6_M + PALM_THICKNESS_M


def add_arm(builder: newton.ModelBuilder, home_q: np.ndarray, finger_open_m: float) -> ArmLayout:
    """Add the arm (fixed at the world origin) and its gripper to `builder`.

    Sets `builder.joint_q` / `joint_target_q` of the new joints to `home_q` (6,) [rad] and
    fingers at `finger_open_m` [m]. Must be called on a builder on which
    `SolverMuJoCo.register_custom_attributes` has been called (for gravity compensation).
    """
    body_start = builder.body_count
    shape_start = builder.shape_count
    coord_start = builder.joint_coord_count
    dof_start = builder.joint_dof_count

    links = _add_links(builder)
    hand = links[5]
    joints = _add_arm_joints(builder, links)
    fingers, finger_joints = _add_fingers(builder, hand, finger_open_m)
    builder.add_articulation(joints + finger_joints, label="a0509")

    shape_end = builder.shape_count
    # Links of one arm never touch each other in the workspace; filtering them keeps the
    # closed gripper and the wrist from generating spurious contacts.
    for a in range(shape_start, shape_end):
        for b in range(a + 1, shape_end):
            builder.add_shape_collision_filter_pair(a, b)

    q0 = [*map(float, home_q), finger_open_m, finger_open_m]
    builder.joint_q[coord_start : coord_start + 8] = q0
    builder.joint_target_q[coord_start : coord_start + 8] = q0
    _compensate_gravity(builder, dof_start, body_start)

    return ArmLayout(
        body_start=body_start,
        body_count=builder.body_count - body_start,
        hand_body=hand,
        finger_bodies=(fingers[0], fingers[1]),
        tcp_offset_m=(0.0, 0.0, _PALM_BOTTOM_IN_LINK6_M + TCP_BELOW_PALM_M),
        coord_count=8,
        shape_start=shape_start,
        shape_count=shape_end - shape_start,
    )


def _add_links(builder: newton.ModelBuilder) -> list[int]:
    """The six links with their capsules and the palm box on link 6; returns their bodies."""
    link_cfg = newton.ModelBuilder.ShapeConfig(density=1000.0, mu=1.0)
    ident = wp.quat_identity()

    def link(z_world: float, label: str) -> int:
        return builder.add_link(xform=wp.transform(wp.vec3(0.0, 0.0, z_world), ident), label=label)

    def capsule(body: int, z0: float, z1: float, radius: float) -> None:
        builder.add_shape_capsule(
            body,
            xform=wp.transform(wp.vec3(0.0, 0.0, 0.5 * (z0 + z1)), ident),
            radius=radius,
            half_height=0.5 * (z1 - z0),
            cfg=link_cfg,
        )

    links = [
        link(0.0, "a0509/link1"),
        link(SHOULDER_HEIGHT_M, "a0509/link2"),
        link(_ELBOW_Z_M, "a0509/link3"),
        link(_JOINT4_Z_M, "a0509/link4"),
        link(_WRIST_Z_M, "a0509/link5"),
        link(_JOINT6_Z_M, "a0509/link6"),
    ]
    capsule(links[0], 0.06, SHOULDER_HEIGHT_M - 0.02, 0.06)
    capsule(links[1], 0.0, UPPER_ARM_M - 0.04, 0.05)
    capsule(links[2], 0.0, _JOINT4_Z_M - _ELBOW_Z_M - 0.01, 0.045)
    capsule(links[3], 0.0, _WRIST_Z_M - _JOINT4_Z_M - 0.05, 0.04)
    capsule(links[4], 0.0, JOINT6_FROM_WRIST_M - 0.03, 0.035)
    capsule(links[5], 0.0, _FLANGE_IN_LINK6_M - 0.035, 0.035)
    builder.add_shape_box(
        links[5],
        xform=wp.transform(wp.vec3(0.0, 0.0, _FLANGE_IN_LINK6_M + 0.5 * PALM_THICKNESS_M), ident),
        hx=0.06,
        hy=0.025,
        hz=0.5 * PALM_THICKNESS_M,
        cfg=link_cfg,
    )
    return links


def _add_arm_joints(builder: newton.ModelBuilder, links: list[int]) -> list[int]:
    """The six revolute joints, base to link 1 to ... link 6; returns them."""
    ident = wp.quat_identity()
    parent_z = [0.0, SHOULDER_HEIGHT_M, UPPER_ARM_M, _JOINT4_Z_M - _ELBOW_Z_M,
                _WRIST_Z_M - _JOINT4_Z_M, JOINT6_FROM_WRIST_M]  # fmt: skip
    axes = [
        newton.Axis.Z,
        newton.Axis.Y,
        newton.Axis.Y,
        newton.Axis.Z,
        newton.Axis.Y,
        newton.Axis.Z,
    ]
    ke = [3000.0, 3000.0, 2000.0, 500.0, 500.0, 300.0]
    joints = []
    parent = -1
    for i, child in enumerate(links):
        joints.append(
            builder.add_joint_revolute(
                parent,
                child,
                parent_xform=wp.transform(wp.vec3(0.0, 0.0, parent_z[i]), ident),
                child_xform=wp.transform_identity(),
                axis=axes[i],
                limit_lower=-float(JOINT_LIMIT_RAD[i]),
                limit_upper=float(JOINT_LIMIT_RAD[i]),
                target_ke=ke[i],
                target_kd=0.1 * ke[i],
                armature=0.1,
                effort_limit=200.0,
                label=f"a0509/joint{i + 1}",
            )
        )
        parent = child
    return joints


def _add_fingers(
    builder: newton.ModelBuilder, hand: int, finger_open_m: float
) -> tuple[list[int], list[int]]:
    """The two finger pads on prismatic joints below the palm, left then right; returns
    their bodies and their joints."""
    pad_cfg = newton.ModelBuilder.ShapeConfig(density=1000.0, mu=1.5, mu_torsional=0.01)
    ident = wp.quat_identity()
    fingers, joints = [], []
    for side in (1.0, -1.0):
        finger = builder.add_link(
            xform=wp.transform(
                wp.vec3(side * finger_open_m, 0.0, _JOINT6_Z_M + _PALM_BOTTOM_IN_LINK6_M), ident
            ),
            label="a0509/finger_l" if side > 0 else "a0509/finger_r",
        )
        pad = builder.add_shape_box(
            finger,
            xform=wp.transform(wp.vec3(side * 0.008, 0.0, 0.5 * FINGER_LENGTH_M), ident),
            hx=PAD_HALF_THICKNESS_M,
            hy=PAD_HALF_WIDTH_M,
            hz=0.5 * FINGER_LENGTH_M,
            cfg=pad_cfg,
        )
        # Torsional friction (condim 4) stops a pinched cube from pivoting between the pads.
        set_condim(builder, pad, 4)
        joints.append(
            builder.add_joint_prismatic(
                hand,
                finger,
                parent_xform=wp.transform(wp.vec3(0.0, 0.0, _PALM_BOTTOM_IN_LINK6_M), ident),
                child_xform=wp.transform_identity(),
                axis=wp.vec3(side, 0.0, 0.0),
                limit_lower=0.0,
                limit_upper=FINGER_TRAVEL_M,
                target_ke=800.0,
                target_kd=40.0,
                armature=0.01,
                effort_limit=40.0,
                label="a0509/finger_joint_l" if side > 0 else "a0509/finger_joint_r",
            )
        )
        fingers.append(finger)
    return fingers, joints


def _compensate_gravity(builder: newton.ModelBuilder, dof_start: int, body_start: int) -> None:
    """MuJoCo gravity compensation on the arm's 8 dofs and on its bodies (those from
    `body_start` on)."""
    gravcomp_dof = builder.custom_attributes["mujoco:jnt_actgravcomp"]
    if gravcomp_dof.values is None:
        gravcomp_dof.values = {}
    for d in range(dof_start, dof_start + 8):
        gravcomp_dof.values[d] = True
    gravcomp_body = builder.custom_attributes["mujoco:gravcomp"]
    if gravcomp_body.values is None:
        gravcomp_body.values = {}
    for b in range(body_start, builder.body_count):
        gravcomp_body.values[b] = 1.0
