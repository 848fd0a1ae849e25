"""The simulated robot, built from its description (URDF or MJCF) through Newton's importers.

A robot is a *robot table*: a short TOML file (``robot.toml``) that names the description and
says what the skills need to know that a description does not: which link is the hand, where
the tool centre point (TCP) lies in it, which two prismatic joints are the gripper's fingers,
which joints turn the base and the flange, the links that bound the arm's reach, and the joint
drives' gains. Everything else (links, joints, limits, inertias, collision geometry and, in
MJCF, friction and contact settings) comes from the description as the file gives it.
Shipped robots live under ``scenarios/robots/<name>/robot.toml``; ``docs/robots.md`` says how
to add one.

The *tool frame* is the TCP with its z axis pointing from the hand out through the fingers
(the direction of ``tcp_m`` in the hand frame) and its x axis the direction the first finger
opens in; the skills point tool z straight down and close the fingers along tool x.
"""

import functools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import newton
import numpy as np
import warp as wp

from batchlfd.errors import RobotError
from batchlfd.files import refuse_special
from batchlfd.robots import RobotSpec, load_robot, resolve_asset
from batchlfd.scene import quat_matrix

# Newton's mujoco:solref_mode value for a shape's raw MuJoCo solref.
SOLREF_MODE_RAW = 1

__all__ = ["ArmLayout", "RobotSpec", "add_robot", "check_gripper", "home_joint_q", "load_robot"]


@dataclass(frozen=True)
class ArmLayout:
    """Where the robot sits inside the builder it was added to (first world-local copy), and
    the geometry the skills use, measured on the description in its zero pose.

    Bodies of the robot run body_start .. body_start + body_count; its joint coordinates are
    the first coord_count of a world (arm joints, then the two fingers).
    """

    name: str
    body_start: int
    body_count: int
    hand_body: int
    finger_bodies: tuple[int, int]
    tcp_offset_m: tuple[float, float, float]  # TCP in the hand frame
    tool_rot_xyzw: tuple[float, float, float, float]  # tool frame in the hand frame
    coord_count: int
    arm_coord_count: int
    yaw_coord: int
    flange_coord: int
    shape_start: int
    shape_count: int
    joint_lower: tuple[float, ...]
    joint_upper: tuple[float, ...]
    velocity_limit: tuple[float, ...]  # the description's joint speed limits [rad/s, m/s]
    finger_travel_m: float
    shoulder_height_m: float
    upper_arm_m: float
    forearm_m: float
    tcp_from_wrist_m: float
    pad_centre_m: float  # a finger's collision centre from the joint, along the closing axis
    pad_half_width_m: float  # ... half extent across it (tool y)
    pad_tip_below_tcp_m: float  # the fingers' lowest point below the TCP (along tool z)

    @property
    def tcp_xform(self) -> wp.transform:
        return wp.transform(wp.vec3(*self.tcp_offset_m), wp.quat(*self.tool_rot_xyzw))


# --- building ---------------------------------------------------------------------------------


def _description_source(spec: RobotSpec) -> tuple[str, str]:
    """('urdf' | 'mjcf', source for Newton's importer). URDF visuals are dropped (the
    simulation needs collision geometry only) and every mesh reference is resolved and
    checked here, so that a missing mesh is an error naming it."""
    path = Path(spec.description)
    refuse_special(path, RobotError)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise RobotError(f"{path}: malformed XML: {exc}") from None
    except OSError as exc:
        raise RobotError(f"{path}: cannot read ({exc.strerror})") from None
    if root.tag == "mujoco":
        for mesh in root.iter("mesh"):
            f = mesh.get("file")
            if f is not None:
                resolve_asset(f, path.parent, path, f"mesh {mesh.get('name') or f}")
        return "mjcf", str(path)
    if root.tag != "robot":
        raise RobotError(
            f"{path}: neither URDF (<robot>) nor MJCF (<mujoco>): root is <{root.tag}>"
        )
    for link in root.iter("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
    for mesh in root.iter("mesh"):
        f = mesh.get("filename")
        if not f:
            raise RobotError(f"{path}: a <mesh> has no filename")
        resolved = resolve_asset(f, path.parent, path, f"mesh {f}")
        _check_mesh(resolved, path)
        mesh.set("filename", resolved)
    return "urdf", ET.tostring(root, encoding="unicode")


def _check_mesh(mesh_path: str, description: Path) -> None:
    try:
        import trimesh
    except ImportError:
        raise RobotError(
            f"{description}: collision meshes need trimesh (pip install 'batchlfd[robots]')"
        ) from None
    try:
        m = trimesh.load(mesh_path, force="mesh")
        ok = len(getattr(m, "vertices", ())) >= 4
    except Exception as exc:  # trimesh raises many kinds for a bad file
        raise RobotError(f"{description}: mesh {mesh_path} cannot be read ({exc})") from None
    if not ok:
        raise RobotError(f"{description}: mesh {mesh_path} cannot be read (no vertices)")


def _find(labels: list[str], name: str) -> int:
    for i, label in enumerate(labels):
        if label == name or label.endswith("/" + name):
            return i
    return -1


def _set_attr(builder: newton.ModelBuilder, name: str, index: int, value) -> None:
    attr = builder.custom_attributes[name]
    if attr.values is None:
        attr.values = {}
    attr.values[index] = value


def set_condim(builder: newton.ModelBuilder, shape: int, condim: int) -> None:
    """Set MuJoCo's contact dimensionality of one shape (3 sliding, 4 + torsional)."""
    _set_attr(builder, "mujoco:condim", shape, condim)


def add_robot(
    builder: newton.ModelBuilder, spec: RobotSpec, home_q: np.ndarray | None, finger_open_m: float
) -> ArmLayout:
    """Import `spec`'s description into `builder` with its base fixed at the world origin;
    set the drives and gravity compensation, and the arm's coordinates and targets to
    `home_q` (arm joints) [rad] (None: zero) with the fingers at `finger_open_m` [m]. The
    builder must have had `SolverMuJoCo.register_custom_attributes` called on it."""
    kind, source = _description_source(spec)
    body_start, shape_start = builder.body_count, builder.shape_count
    coord_start, dof_start, joint_start = (
        builder.joint_coord_count, builder.joint_dof_count, builder.joint_count
    )  # fmt: skip
    try:
        if kind == "mjcf":
            builder.add_mjcf(source, enable_self_collisions=False)
        else:
            builder.add_urdf(source, floating=False, enable_self_collisions=False)
    except RobotError:
        raise
    except Exception as exc:  # the importers raise ValueError, KeyError, ... on a bad file
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise RobotError(f"{spec.description}: cannot be imported: {msg[:200]}") from None
    where = spec.description
    if builder.body_count == body_start:
        raise RobotError(f"{where}: describes no links")
    labels = builder.body_label[body_start:]
    jlabels = builder.joint_label[joint_start:]

    def body(key: str, name: str) -> int:
        i = _find(labels, name)
        if i < 0:
            raise RobotError(f"{spec.path}: robot.{key}: no link '{name}' in {where}")
        return body_start + i

    def joint(key: str, name: str) -> int:
        i = _find(jlabels, name)
        if i < 0:
            raise RobotError(f"{spec.path}: robot.{key}: no joint '{name}' in {where}")
        return joint_start + i

    hand = body("hand", spec.hand)
    finger_joints = [joint("fingers", f) for f in spec.fingers]
    for j, f in zip(finger_joints, spec.fingers, strict=True):
        if builder.joint_type[j] != newton.JointType.PRISMATIC:
            raise RobotError(f"{spec.path}: robot.fingers: joint '{f}' is not prismatic")
        if builder.joint_parent[j] != hand:
            raise RobotError(f"{spec.path}: robot.fingers: joint '{f}' is not on the hand link")
    coord_count = builder.joint_coord_count - coord_start
    finger_q = [builder.joint_q_start[j] - coord_start for j in finger_joints]
    if sorted(finger_q) != [coord_count - 2, coord_count - 1]:
        raise RobotError(
            f"{spec.path}: robot.fingers: the finger joints must be the description's last two "
            "joints with coordinates (the arm's joints come first)"
        )
    arm_n = coord_count - 2
    if len(spec.stiffness) != arm_n:
        raise RobotError(
            f"{spec.path}: robot.stiffness: {len(spec.stiffness)} gains for the {arm_n} arm "
            f"joints of {where}"
        )
    yaw_q = builder.joint_q_start[joint("yaw_joint", spec.yaw_joint)] - coord_start
    flange_q = builder.joint_q_start[joint("flange_joint", spec.flange_joint)] - coord_start

    lower = np.array(builder.joint_limit_lower[dof_start : dof_start + coord_count])
    upper = np.array(builder.joint_limit_upper[dof_start : dof_start + coord_count])
    travel = float(min(upper[arm_n:]))
    if travel <= 0.0:
        raise RobotError(f"{where}: the finger joints do not open (upper limit {travel} m)")

    # Drives, armature, friction and gravity compensation.
    ke = [*spec.stiffness, spec.finger_stiffness, spec.finger_stiffness]
    kd = [*spec.damping, spec.finger_damping, spec.finger_damping]
    for k in range(coord_count):
        d = dof_start + k
        builder.joint_target_ke[d] = float(ke[k])
        builder.joint_target_kd[d] = float(kd[k])
        builder.joint_target_mode[d] = int(newton.JointTargetMode.POSITION)
        arm_value = spec.armature if k < arm_n else spec.finger_armature
        if arm_value is not None:
            builder.joint_armature[d] = arm_value
    finger_bodies = [builder.joint_child[j] for j in finger_joints]
    shape_end = builder.shape_count
    for s in range(shape_start, shape_end):
        if builder.shape_body[s] in finger_bodies:
            if spec.finger_friction is not None:
                builder.shape_material_mu[s] = spec.finger_friction[0]
                builder.shape_material_mu_torsional[s] = spec.finger_friction[1]
            # Torsional friction stops a pinched cube from pivoting between the pads.
            set_condim(builder, s, 4)
            if spec.finger_solref is not None:
                _set_attr(builder, "mujoco:solref", s, wp.vec2(*spec.finger_solref))
                _set_attr(builder, "mujoco:solref_mode", s, SOLREF_MODE_RAW)
                # MuJoCo averages two geoms' solref weighted by solmix: the pad's governs.
                _set_attr(builder, "mujoco:geom_solmix", s, 100.0)
    # Links of one arm never touch each other in the workspace; filtering them keeps the
    # closed gripper and the wrist from generating spurious contacts.
    for a in range(shape_start, shape_end):
        for b in range(a + 1, shape_end):
            builder.add_shape_collision_filter_pair(a, b)
    for d in range(dof_start, dof_start + coord_count):
        _set_attr(builder, "mujoco:jnt_actgravcomp", d, True)
    for b in range(body_start, builder.body_count):
        _set_attr(builder, "mujoco:gravcomp", b, 1.0)

    q0 = np.zeros(arm_n) if home_q is None else np.asarray(home_q, dtype=float)
    q = [*map(float, q0), finger_open_m, finger_open_m]
    builder.joint_q[coord_start : coord_start + coord_count] = q
    builder.joint_target_q[coord_start : coord_start + coord_count] = q

    geometry = _measure(builder, spec, body_start, coord_start, coord_count, hand, finger_bodies,
                        finger_joints, (shape_start, shape_end), (body("shoulder", spec.shoulder),
                        body("elbow", spec.elbow), body("wrist", spec.wrist)), flange_q)  # fmt: skip
    return ArmLayout(
        name=spec.name,
        body_start=body_start,
        body_count=builder.body_count - body_start,
        hand_body=hand,
        finger_bodies=(finger_bodies[0], finger_bodies[1]),
        coord_count=coord_count,
        arm_coord_count=arm_n,
        yaw_coord=yaw_q,
        flange_coord=flange_q,
        shape_start=shape_start,
        shape_count=shape_end - shape_start,
        joint_lower=tuple(float(v) for v in lower),
        joint_upper=tuple(float(v) for v in upper),
        velocity_limit=tuple(
            float(v) for v in builder.joint_velocity_limit[dof_start : dof_start + coord_count]
        ),
        finger_travel_m=travel,
        **geometry,
    )


def _quat_from_matrix(m: np.ndarray) -> tuple[float, float, float, float]:
    """xyzw of a rotation matrix whose columns are the frame's axes."""
    t = np.trace(m)
    if t > 0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
    n = math.sqrt(sum(v * v for v in q))
    return tuple(float(v / n) for v in q)  # type: ignore[return-value]


def _measure(builder, spec, body_start, coord_start, coord_count, hand, finger_bodies,
             finger_joints, shapes, reach_bodies, flange_q) -> dict:  # fmt: skip
    """The skills' geometry of the robot in its zero pose (fingers at their joints' zero),
    by forward kinematics of a copy of the robot alone."""
    one = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(one)
    one.add_builder(builder)
    model = one.finalize(device="cpu")
    q = model.joint_q.numpy()
    q[coord_start : coord_start + coord_count] = 0.0
    model.joint_q.assign(q)
    state = model.state()
    newton.eval_fk(model, model.joint_q, model.joint_qd, state)
    body_q = state.body_q.numpy()

    def pose(b: int) -> tuple[np.ndarray, np.ndarray]:
        x = body_q[b]
        return x[:3].astype(float), quat_matrix(x[3:7])

    hand_p, hand_r = pose(hand)
    tcp_local = np.asarray(spec.tcp_m, dtype=float)
    z = tcp_local / np.linalg.norm(tcp_local)
    axis0 = np.asarray(builder.joint_axis[builder.joint_qd_start[finger_joints[0]]], dtype=float)
    xp = np.asarray(builder.joint_X_p[finger_joints[0]], dtype=float)
    x = quat_matrix(xp[3:7]) @ axis0  # the first finger's opening direction, hand frame
    if abs(float(x @ z)) > 1e-3:
        raise RobotError(
            f"{spec.path}: robot.fingers: the fingers do not close across the tool axis "
            "(hand to TCP); check robot.tcp_m"
        )
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    tool_r = np.stack([x, y, z], axis=1)  # tool axes in the hand frame
    tool_world = hand_r @ tool_r
    tcp_world = hand_p + hand_r @ tcp_local

    # The flange joint must turn the tool about its own axis (the skills unwind it as yaw).
    flange_joint = next(
        j for j in range(builder.joint_count) if builder.joint_q_start[j] - coord_start == flange_q
    )
    fchild = builder.joint_child[flange_joint]
    fxc = np.asarray(builder.joint_X_c[flange_joint], dtype=float)
    faxis_world = (
        pose(fchild)[1]
        @ quat_matrix(fxc[3:7])
        @ np.asarray(builder.joint_axis[builder.joint_qd_start[flange_joint]], dtype=float)
    )
    if abs(float(faxis_world @ tool_world[:, 2])) < 0.999:
        raise RobotError(
            f"{spec.path}: robot.flange_joint: '{spec.flange_joint}' does not turn the tool "
            "about its axis"
        )

    shoulder, elbow, wrist = (pose(b)[0] for b in reach_bodies)
    tcp_from_wrist = float((tcp_world - wrist) @ tool_world[:, 2])

    # Finger collision shapes in the tool frame (fingers at zero): their centre along the
    # closing axis, half width across it, lowest point below the TCP.
    pts = []
    for s in range(*shapes):
        b = builder.shape_body[s]
        if b not in finger_bodies:
            continue
        bp, br = pose(b)
        xf = np.asarray(builder.shape_transform[s], dtype=float)
        local = _shape_points(builder, s)
        world = bp + (br @ (quat_matrix(xf[3:7]) @ local.T + xf[:3, None])).T
        pts.append(((world - tcp_world) @ tool_world, b == finger_bodies[0]))
    if not pts:
        raise RobotError(f"{spec.description}: the fingers have no collision shapes")
    first = np.concatenate([p for p, is_first in pts if is_first] or [pts[0][0]])
    both = np.concatenate([p for p, _ in pts])
    return {
        "tcp_offset_m": tuple(float(v) for v in tcp_local),
        "tool_rot_xyzw": _quat_from_matrix(tool_r),
        "shoulder_height_m": float(shoulder[2]),
        "upper_arm_m": float(np.linalg.norm(elbow - shoulder)),
        "forearm_m": float(np.linalg.norm(wrist - elbow)),
        "tcp_from_wrist_m": tcp_from_wrist,
        "pad_centre_m": float(abs(0.5 * (first[:, 0].min() + first[:, 0].max()))),
        "pad_half_width_m": float(0.5 * (both[:, 1].max() - both[:, 1].min())),
        "pad_tip_below_tcp_m": float(both[:, 2].max()),
    }


def _shape_points(builder: newton.ModelBuilder, s: int) -> np.ndarray:
    """Points (n, 3) spanning shape `s` in its own frame: a box's corners, a mesh's vertices,
    the ends of a capsule or cylinder and of a sphere's axes widened by the radius."""
    t = builder.shape_type[s]
    sc = np.asarray(builder.shape_scale[s], dtype=float)
    if t == newton.GeoType.BOX:
        return np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]) * sc
    if t in (newton.GeoType.MESH, newton.GeoType.CONVEX_MESH):
        src = builder.shape_source[s]
        return np.asarray(src.vertices, dtype=float) * sc
    r, h = sc[0], sc[1] if t in (newton.GeoType.CAPSULE, newton.GeoType.CYLINDER) else sc[0]
    return np.array([[i * r, j * r, k * (h + (r if t == newton.GeoType.CAPSULE else 0.0))]
                     for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])  # fmt: skip


@functools.lru_cache(maxsize=16)
def _home(spec: RobotSpec, tcp_pos_m: tuple[float, float, float]) -> tuple[float, ...]:
    import newton.ik as ik

    builder = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
    layout = add_robot(builder, spec, np.asarray(spec.home_seed_q), 0.0)
    model = builder.finalize(device="cpu")
    n, f = layout.coord_count, layout.flange_coord
    lower = np.array(layout.joint_lower, dtype=np.float32)
    upper = np.array(layout.joint_upper, dtype=np.float32)
    best, best_err = None, math.inf
    # A parallel gripper grasps the same at yaw 0 and half a turn: of the two, the home pose
    # with the flange joint nearest the middle of its range.
    for yaw in (0.0, math.pi):
        down = wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), yaw) * wp.quat_from_axis_angle(
            wp.vec3(0.0, 1.0, 0.0), wp.pi
        )
        pos = wp.array([wp.vec3(*tcp_pos_m)], dtype=wp.vec3, device="cpu")
        rot = wp.array([wp.vec4(down[0], down[1], down[2], down[3])], dtype=wp.vec4, device="cpu")
        solver = ik.IKSolver(
            model,
            1,
            [
                ik.IKObjectivePosition(layout.hand_body, wp.vec3(*layout.tcp_offset_m), pos),
                ik.IKObjectiveRotation(layout.hand_body, wp.quat(*layout.tool_rot_xyzw), rot),
                ik.IKObjectiveJointLimit(
                    wp.array(lower, device="cpu"), wp.array(upper, device="cpu")
                ),
            ],
            jacobian_mode=ik.IKJacobianType.ANALYTIC,
            lambda_initial=0.1,
        )
        q = wp.array(model.joint_q.numpy()[:n].reshape(1, n), dtype=float, device="cpu")
        solver.step(q, q, iterations=200)
        out = q.numpy()[0]
        if not np.all(np.isfinite(out)):
            continue
        model.joint_q.assign(np.concatenate([out, model.joint_q.numpy()[n:]]).astype(np.float32))
        state = model.state()
        newton.eval_fk(model, model.joint_q, model.joint_qd, state)
        hand = state.body_q.numpy()[layout.hand_body]
        tcp = hand[:3] + quat_matrix(hand[3:7]) @ np.asarray(layout.tcp_offset_m)
        err = float(np.linalg.norm(tcp - np.asarray(tcp_pos_m)))
        inside = bool(np.all(out >= lower - 1e-4) and np.all(out <= upper + 1e-4))
        if err <= 1e-3 and inside and (best is None or abs(out[f]) < abs(best[f])):
            best = out
        best_err = min(best_err, err)
    if best is None:
        raise RobotError(
            f"{spec.path}: the home TCP {tuple(tcp_pos_m)} is out of {spec.name}'s reach "
            f"(inverse kinematics from robot.home_seed_q ends {best_err * 1e3:.0f} mm away)"
        )
    return tuple(float(v) for v in best[: layout.arm_coord_count])


def home_joint_q(spec: RobotSpec, tcp_pos_m: tuple[float, float, float]) -> np.ndarray:
    """Arm joint angles [rad] putting the TCP at `tcp_pos_m` with the tool pointing straight
    down, by Newton's IK from the robot table's `home_seed_q`. RobotError if it cannot."""
    return np.array(_home(spec, tuple(float(v) for v in tcp_pos_m)), dtype=np.float32)


def check_gripper(spec: RobotSpec, layout: ArmLayout, finger_open_m: float, edges_m) -> None:
    """RobotError when the open gripper (`finger_open_m` a finger, at most its travel) is not
    wider than every cube by 4 mm."""
    opening = 2.0 * min(finger_open_m, layout.finger_travel_m)
    widest = float(np.max(edges_m))
    if opening <= widest + 0.004:
        raise RobotError(
            f"{spec.description}: the gripper opens {opening * 1e3:.0f} mm, too narrow for "
            f"{widest * 1e3:.0f} mm cubes"
        )


@functools.lru_cache(maxsize=16)
def robot_layout(spec: RobotSpec) -> ArmLayout:
    """The layout of `spec` alone in a builder (its geometry, without building worlds)."""
    builder = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
    return add_robot(builder, spec, None, 0.0)


def out_of_reach(scenario, goals, config) -> list[str]:
    """The cubes the scenario's robot cannot take from above or put down where `goals` (names
    of the scenario's goals) start and end them, each as "CUBE at (x, y, z) m in WHERE":
    the TCP over the cube at grasp and at approach height must be reachable, as the skills
    check it (`kernels.skill_phases.reachable`) with `config` (a SimConfig)."""
    spec = load_robot(scenario.robot.description)
    lay = robot_layout(spec)
    reach = lay.upper_arm_m + lay.forearm_m - config.reach_margin_m
    shoulder = np.array([0.0, 0.0, lay.shoulder_height_m])
    base = np.asarray(scenario.robot.base_m, dtype=float)
    names = scenario.cube_names
    places = []
    for goal in goals:
        sc = scenario.for_goal(goal)
        places += [(f"{goal}'s start", sc.robot_start), (f"goal {goal}", sc.goals[goal])]
    out = []
    for where, arrangement in places:
        for name, p in zip(names, arrangement.positions(names), strict=True):
            rel = p - base
            for lift in (config.grasp_depth_m, config.approach_height_m):
                wrist = rel + np.array([0.0, 0.0, lift + lay.tcp_from_wrist_m])
                if np.linalg.norm(wrist - shoulder) > reach:
                    xyz = ", ".join(f"{v:.2f}" for v in rel)
                    out.append(f"{name} at ({xyz}) m in {where}")
                    break
    return list(dict.fromkeys(out))


def check_robot(scenario, goals, config) -> None:
    """RobotError when the scenario's robot cannot do `goals`, said before anything is
    planned: its gripper is too narrow for the cubes, or a cube is out of its reach (the
    first of `out_of_reach`)."""
    spec = load_robot(scenario.robot.description)
    check_gripper(spec, robot_layout(spec), config.finger_open_m, scenario.edges_m)
    far = out_of_reach(scenario, goals, config)
    if far:
        more = f" (and {len(far) - 1} more)" if len(far) > 1 else ""
        raise RobotError(f"{spec.name} cannot reach {far[0]}{more}: out of the robot's reach")
