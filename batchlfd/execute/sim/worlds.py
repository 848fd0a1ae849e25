"""Many Newton worlds of one arm + table + cubes, executing skills in batch.

`ArmWorlds` builds one Newton model with `world_count` replicated worlds (the world of
`batchlfd.execute.sim.scene`: the robot its description gives (`batchlfd.execute.sim.robot`), a table whose top
is z = 0, the cubes as free bodies), and runs each world's skill through the phase machine of
`batchlfd.kernels.skills`, batched IK (`newton.ik`, Levenberg-Marquardt, analytic Jacobian) to
joint targets, and MuJoCo position actuators, stepped by one of the solvers of
`batchlfd.execute.sim.solvers`. Frames: world = robot workspace frame (z up, metres, robot
base at the origin); quaternions (x, y, z, w). Settings: `batchlfd.execute.sim.config`.
"""

from dataclasses import dataclass, field, replace

import newton
import numpy as np
import warp as wp

from batchlfd.execute.sim import robot, scene
from batchlfd.execute.sim.config import NOSLIP_MUJOCO_C, SOLVERS, SimConfig, SimError
from batchlfd.execute.sim.solvers import WorldSolvers, batched_solver, solver_options
from batchlfd.execute.sim.stepping import FrameStepping
from batchlfd.kernels import arm_state, skills
from batchlfd.kernels.skills import SkillKind, SkillStatus

__all__ = ["ArmWorlds", "Observation", "SimConfig", "SimError", "world_indices"]


@dataclass(frozen=True)
class Observation:
    """Snapshot of every world. Shapes: W = world_count, n = cube_count.

    cube_pos_m (W, n, 3), cube_quat_xyzw (W, n, 4), hand_pos_m (W, 3) TCP position,
    hand_closed (W,) gripper commanded closed, held (W,) int32 index of the cube between
    the fingers or -1, finite (W,) False where a world's state went NaN/inf.
    """

    cube_pos_m: np.ndarray
    cube_quat_xyzw: np.ndarray
    hand_pos_m: np.ndarray
    hand_closed: np.ndarray
    held: np.ndarray
    finite: np.ndarray
    skill_status: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))


def world_indices(worlds, world_count: int, what: str) -> np.ndarray:
    """`worlds` as distinct int32 world indices in [0, world_count); a SimError naming `what`
    otherwise (a bool mask is refused: it would read as indices 0 and 1)."""
    arr = np.asarray(worlds)
    if arr.dtype == bool or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
        raise SimError(f"{what}: world indices must be integers, got dtype {arr.dtype}")
    idx = arr.astype(np.int32).reshape(-1)
    if idx.size and (idx.min() < 0 or idx.max() >= world_count or len(np.unique(idx)) != idx.size):
        raise SimError(
            f"{what}: world indices must be distinct and in [0, {world_count}), got {idx.tolist()}"
        )
    return idx


class ArmWorlds(FrameStepping):
    """`world_count` worlds, each the robot `config.robot` (a shipped name or a robot table;
    `batchlfd.execute.sim.robot`), a table and cubes.

    cube_edges_m: (cube_count,) edge length of each cube [m], same in every world.
    """

    def __init__(
        self,
        cube_edges_m: np.ndarray,
        world_count: int,
        device: str = "cpu",
        config: SimConfig | None = None,
        solver: str = "auto",
    ):
        config = config or SimConfig()
        edges = np.asarray(cube_edges_m, dtype=np.float32)
        if edges.ndim != 1 or edges.size == 0 or not np.all(edges > 0.0):
            raise SimError(
                f"cube_edges_m must be a 1-D array of positive edges, got {cube_edges_m!r}"
            )
        if world_count < 1:
            raise SimError(f"world_count must be >= 1, got {world_count}")
        if solver not in SOLVERS:
            raise SimError(f"unknown solver {solver!r}; choose one of {', '.join(SOLVERS)}")
        self.device = str(wp.get_device(device))
        self.is_cuda = wp.get_device(device).is_cuda
        if solver == "auto":
            solver = "mujoco_warp" if self.is_cuda else "mujoco_cpu"
        self.solver_name = solver
        self.robot = robot.load_robot(config.robot)
        if self.robot.carry_xy_m is not None:
            config = replace(config, carry_xy_m=self.robot.carry_xy_m)
        # A gripper that opens less than the skills' opening opens as far as it goes.
        travel = robot.robot_layout(self.robot).finger_travel_m
        if config.finger_open_m > travel:
            config = replace(config, finger_open_m=travel)
        robot.check_gripper(self.robot, robot.robot_layout(self.robot), config.finger_open_m, edges)
        self.config = config
        self.world_count = int(world_count)
        self.cube_count = int(edges.size)
        self.cube_edges_m = edges
        self.step_count = 0

        self._home_q = robot.home_joint_q(self.robot, config.home_tcp_m)
        template, self.layout = scene.build_template(config, self.robot, self._home_q, edges)
        batch = newton.ModelBuilder()
        newton.solvers.SolverMuJoCo.register_custom_attributes(batch)
        batch.replicate(template, self.world_count)
        self.model = batch.finalize(device=self.device)
        self.bodies_per_world = self.model.body_count // self.world_count
        self.coords_per_world = self.model.joint_coord_count // self.world_count
        self.dofs_per_world = self.model.joint_dof_count // self.world_count
        self.cube_body_start = self.layout.body_start + self.layout.body_count
        self.cube_coord_start = self.layout.coord_count
        self.cube_dof_start = self.layout.coord_count
        self._articulation_world = self.model.articulation_world.numpy()

        self.state_0 = self.model.state()
        self.state_1 = self.model.state()
        self.control = self.model.control()
        newton.eval_fk(self.model, self.model.joint_q, self.model.joint_qd, self.state_0)

        self._setup_solver(template)
        self._setup_controller()
        self._setup_ik()
        self._graph = None
        self._dirty = True
        self.reset(
            scene.default_cube_pos(edges, self.world_count),
            np.tile([0.0, 0.0, 0.0, 1.0], (self.world_count, self.cube_count, 1)),
        )

    # -- building -------------------------------------------------------------------------

    def _setup_solver(self, template: newton.ModelBuilder) -> None:
        if self.solver_name == "mujoco_warp":
            self.solver = batched_solver(
                self.model, self.config, self.elliptic_cones, self.noslip_iterations
            )
            self._world_solvers = None
            return
        if self.is_cuda:
            raise SimError("solver 'mujoco_cpu' needs device 'cpu'")
        self.solver = None
        self._world_solvers = WorldSolvers(
            template,
            self.world_count,
            self.device,
            solver_options(self.config, self.elliptic_cones),
            self.noslip_iterations,
            self.coords_per_world,
            self.dofs_per_world,
            self.bodies_per_world,
            self.config.substeps_on_mujoco_data,
        )

    def _per_path(self, value: int, mujoco_warp: int, mujoco_c: int) -> int:
        """A `SimConfig` setting where -1 means this solver path's default."""
        value = int(value)
        if value >= 0:
            return value
        return mujoco_warp if self.solver_name == "mujoco_warp" else mujoco_c

    @property
    def elliptic_cones(self) -> bool:
        """Whether this solver path uses elliptic friction cones (`SimConfig.elliptic_cones`)."""
        return bool(self._per_path(self.config.elliptic_cones, 0, 1))

    @property
    def noslip_iterations(self) -> int:
        """The no-slip pass's iterations on this solver path (`SimConfig.noslip_iterations`)."""
        return self._per_path(self.config.noslip_iterations, 0, NOSLIP_MUJOCO_C)

    @property
    def solver_settings(self) -> dict:
        """The settings whose default depends on the solver path, as they are here."""
        return {"noslip_iterations": self.noslip_iterations, "elliptic_cones": self.elliptic_cones}

    def _setup_controller(self) -> None:
        c = self.config
        self.params = scene.skill_params(c, self.layout)
        w, d = self.world_count, self.device
        self.tcp_xform = self.layout.tcp_xform  # the tool frame in the hand's
        self.cube_edges = wp.array(self.cube_edges_m, dtype=float, device=d)
        home = np.concatenate([self._home_q, [c.finger_open_m] * 2]).astype(np.float32)
        self._arm_q_wp = wp.array(home, dtype=float, device=d)  # arm coordinates at reset
        self.velocity_limit = wp.array(self.layout.velocity_limit, dtype=float, device=d)
        self.skill_kind = wp.zeros(w, dtype=wp.int32, device=d)
        self.skill_status = wp.zeros(w, dtype=wp.int32, device=d)
        self.phase = wp.zeros(w, dtype=wp.int32, device=d)
        self.phase_time = wp.zeros(w, dtype=float, device=d)
        self.cube_a = wp.zeros(w, dtype=wp.int32, device=d)
        self.cube_b = wp.zeros(w, dtype=wp.int32, device=d)
        self.place_xy = wp.zeros(w, dtype=wp.vec2, device=d)
        self.start_pos = wp.zeros(w, dtype=wp.vec3, device=d)
        self.start_rot = wp.zeros(w, dtype=wp.quat, device=d)
        self.grasp_offset = wp.zeros(w, dtype=wp.vec3, device=d)
        self.tcp_target = wp.zeros(w, dtype=wp.vec3, device=d)
        self.rot_target = wp.zeros(w, dtype=wp.vec4, device=d)
        self.finger_target = wp.zeros(w, dtype=float, device=d)
        # Written by the perturbations before an action (see batchlfd.execute.sim.perturbations).
        self.fault = wp.zeros(w, dtype=wp.int32, device=d)
        self.place_offset_m = wp.zeros(w, dtype=wp.vec2, device=d)
        self._hand_pos = wp.zeros(w, dtype=wp.vec3, device=d)
        self._hand_closed = wp.zeros(w, dtype=wp.int32, device=d)
        self._held = wp.zeros(w, dtype=wp.int32, device=d)
        self._finite = wp.zeros(w, dtype=wp.int32, device=d)
        self._cube_pos = wp.zeros((w, self.cube_count), dtype=wp.vec3, device=d)
        self._cube_quat = wp.zeros((w, self.cube_count), dtype=wp.vec4, device=d)

    def _setup_ik(self) -> None:
        self.ik_joint_q = wp.zeros(
            (self.world_count, self.layout.coord_count), dtype=float, device=self.device
        )
        self.arm_model, self.ik_solver = scene.build_ik(
            self.config, self.robot, self._home_q, self.layout, self.world_count, self.device,
            self.tcp_target, self.rot_target,
        )  # fmt: skip

    # -- public interface -------------------------------------------------------------------

    @property
    def state(self) -> newton.State:
        """Batched state; cube i of world w is body `w * bodies_per_world + cube_body_start + i`
        and free joint coordinates `w * coords_per_world + cube_coord_start + 7 * i` (pos, quat
        xyzw). After editing `state.joint_q`, call `notify_state_changed()`."""
        return self.state_0

    def notify_state_changed(self) -> None:
        """Recompute body poses from `state.joint_q` and hand them to the solver(s)."""
        newton.eval_fk(self.model, self.state_0.joint_q, self.state_0.joint_qd, self.state_0)
        self._dirty = True

    def reset(
        self,
        cube_pos_m: np.ndarray,
        cube_quat_xyzw: np.ndarray,
        world_mask: np.ndarray | None = None,
    ) -> None:
        """Put cubes at the given poses (world_count, cube_count, 3 / 4), arm at home, gripper
        open, skills IDLE, faults cleared, in the worlds selected by `world_mask` (W,) bool."""
        w = self.world_count
        pos, quat = self._cube_poses(cube_pos_m, cube_quat_xyzw, w, "reset")
        mask = np.ones(w, dtype=bool) if world_mask is None else np.asarray(world_mask, dtype=bool)
        if mask.shape != (w,):
            raise SimError(f"world_mask must have shape ({w},), got {mask.shape}")
        self.reset_worlds(np.flatnonzero(mask), pos[mask], quat[mask])

    def reset_worlds(
        self, worlds: np.ndarray, cube_pos_m: np.ndarray, cube_quat_xyzw: np.ndarray
    ) -> None:
        """`reset` of the worlds `worlds` (K,) indices only, with their cube poses (K,
        cube_count, 3 / 4). Kernels write the device state in place: what is sent is the K
        worlds' poses and indices and two masks (worlds, articulations), and nothing is read
        back, so no whole state array crosses to the host."""
        w, n = self.world_count, self.cube_count
        idx = world_indices(worlds, w, "reset_worlds")
        k = len(idx)
        pos, quat = self._cube_poses(cube_pos_m, cube_quat_xyzw, k, "reset_worlds")
        if k == 0:
            return
        quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
        d = self.device
        idx_wp = wp.array(idx, dtype=wp.int32, device=d)
        cubes = wp.array(
            np.concatenate([pos, quat], axis=-1).reshape(k, n * 7), dtype=float, device=d
        )
        wp.launch(
            arm_state.reset_worlds_kernel,
            dim=k,
            inputs=[self.coords_per_world, self.dofs_per_world, self.cube_coord_start, n,
                    self._arm_q_wp, self.config.finger_open_m, int(SkillKind.NONE),
                    int(SkillStatus.IDLE), idx_wp, cubes],
            outputs=[self.state_0.joint_q, self.state_0.joint_qd, self.control.joint_target_q,
                     self.ik_joint_q, self.skill_kind, self.skill_status, self.phase,
                     self.phase_time, self.finger_target, self.fault, self.place_offset_m],
            device=d,
        )  # fmt: skip
        fk_mask = np.isin(self._articulation_world, idx)  # the reset worlds' articulations
        newton.eval_fk(self.model, self.state_0.joint_q, self.state_0.joint_qd, self.state_0,
                       mask=wp.array(fk_mask, dtype=wp.bool, device=d))  # fmt: skip
        wp.launch(
            arm_state.reset_targets_kernel,
            dim=k,
            inputs=[self.bodies_per_world, self.layout.hand_body, self.tcp_xform, idx_wp,
                    self.state_0.body_q],
            outputs=[self.tcp_target, self.rot_target],
            device=d,
        )  # fmt: skip
        if self.solver is not None:
            mask = np.zeros(w + 1, dtype=bool)
            mask[idx] = True
            self.solver.reset(
                self.state_0, world_mask=wp.array(mask, dtype=wp.bool, device=d), flags=0
            )
        if self._world_solvers is not None:
            self._world_solvers.reset(idx)
        self._dirty = True

    def _cube_poses(self, pos, quat, k: int, what: str) -> tuple[np.ndarray, np.ndarray]:
        """Cube positions (k, cube_count, 3) and quaternions (k, cube_count, 4) as float32."""
        n = self.cube_count
        pos = np.asarray(pos, dtype=np.float32)
        quat = np.asarray(quat, dtype=np.float32)
        if pos.shape != (k, n, 3) or quat.shape != (k, n, 4):
            raise SimError(
                f"{what} expects cube poses of shape ({k}, {n}, 3) and ({k}, {n}, 4), "
                f"got {pos.shape} and {quat.shape}"
            )
        return pos, quat

    def command(
        self, kind: np.ndarray, cube_a: np.ndarray, cube_b: np.ndarray, place_xy_m: np.ndarray
    ) -> None:
        """Start one skill per world: kind (W,) SkillKind, cube_a / cube_b (W,) cube indices,
        place_xy_m (W, 2) table target of RELEASE [m]. PICK cube_a from the table, UNSTACK
        cube_a from cube_b, STACK the held cube_a onto cube_b, RELEASE the held cube_a on the
        table at place_xy_m, TAKE cube_a where it lies and lift it straight up (a practice
        scene's set-up). Worlds with kind NONE are left as they are: a running skill goes
        on, an idle, done or failed world holds its pose."""
        w = self.world_count
        kind = np.asarray(kind, dtype=np.int32)
        a = np.asarray(cube_a, dtype=np.int32)
        b = np.asarray(cube_b, dtype=np.int32)
        xy = np.asarray(place_xy_m, dtype=np.float32)
        if kind.shape != (w,) or a.shape != (w,) or b.shape != (w,) or xy.shape != (w, 2):
            raise SimError(
                f"command expects kind/cube_a/cube_b of shape ({w},) and place_xy_m ({w}, 2)"
            )
        if not np.all(np.isin(kind, [int(k) for k in SkillKind])):
            raise SimError(f"unknown skill kind in {kind.tolist()}")
        n = self.cube_count
        active = kind != SkillKind.NONE
        pair = (kind == SkillKind.STACK) | (kind == SkillKind.UNSTACK)
        bad = active & ((a < 0) | (a >= n)) | pair & ((b < 0) | (b >= n) | (b == a))
        if np.any(bad):
            w_bad = int(np.flatnonzero(bad)[0])
            raise SimError(
                f"world {w_bad}: bad cube indices a={a[w_bad]}, b={b[w_bad]} for "
                f"{SkillKind(kind[w_bad]).name} with {n} cubes"
            )
        d = self.device
        wp.launch(
            skills.start_skill_kernel,
            dim=w,
            inputs=[
                self.bodies_per_world, self.layout.hand_body, self.tcp_xform,
                wp.array(kind, dtype=wp.int32, device=d), wp.array(a, dtype=wp.int32, device=d),
                wp.array(b, dtype=wp.int32, device=d), wp.array(xy, dtype=wp.vec2, device=d),
                self.state_0.body_q,
            ],
            outputs=[
                self.skill_kind, self.skill_status, self.phase, self.phase_time, self.cube_a,
                self.cube_b, self.place_xy, self.start_pos, self.start_rot,
            ],
            device=d,
        )  # fmt: skip

    def observe(self) -> Observation:
        """Current poses of every world (see `Observation`)."""
        d = self.device
        wp.launch(
            arm_state.observe_hand_kernel,
            dim=self.world_count,
            inputs=[
                self.bodies_per_world, self.layout.hand_body, self.tcp_xform, self.layout.arm_coord_count,
                self.coords_per_world, self.cube_body_start, self.cube_count, self.cube_edges,
                0.5 * (self.config.finger_open_m + self.config.finger_closed_m), self.layout.pad_half_width_m,
                self.state_0.body_q, self.state_0.joint_q, self.finger_target,
            ],
            outputs=[self._hand_pos, self._hand_closed, self._held, self._finite],
            device=d,
        )  # fmt: skip
        wp.launch(
            arm_state.gather_cubes_kernel,
            dim=(self.world_count, self.cube_count),
            inputs=[self.bodies_per_world, self.cube_body_start, self.state_0.body_q],
            outputs=[self._cube_pos, self._cube_quat],
            device=d,
        )
        return Observation(
            cube_pos_m=self._cube_pos.numpy().astype(np.float64),
            cube_quat_xyzw=self._cube_quat.numpy().astype(np.float64),
            hand_pos_m=self._hand_pos.numpy().astype(np.float64),
            hand_closed=self._hand_closed.numpy().astype(bool),
            held=self._held.numpy(),
            finite=self._finite.numpy().astype(bool),
            skill_status=self.skill_status.numpy(),
        )
