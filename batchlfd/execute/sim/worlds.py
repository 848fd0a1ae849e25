"""Many Newton worlds of one arm + table + cubes, executing skills in batch.

`ArmWorlds` builds one Newton model with `world_count` replicated worlds (arm of
`batchlfd.execute.sim.arm`, a static table whose top is z = 0, the cubes as free bodies), and
runs each world's skill through the phase machine of `batchlfd.kernels.skills`, batched
IK (`newton.ik`, Levenberg-Marquardt, analytic Jacobian) to joint targets, and MuJoCo
position actuators. Frames: world = robot workspace frame (z up, metres, robot base at
the origin); quaternions (x, y, z, w).

Solvers (`solver=`):
    "mujoco_warp"  SolverMuJoCo on mujoco-warp, all worlds in one batched step. On CUDA
                   the frame (phase kernel + IK + `substeps` physics steps) is captured in
                   one CUDA graph. This is "auto" on CUDA.
    "mujoco_cpu"   MuJoCo C (`use_mujoco_cpu=True`): MuJoCo C only simulates a one-world
                   model, so each world gets its own SolverMuJoCo over a shared one-world
                   model; their states are copied to/from the batched state every frame,
                   so kernels (phase machine, IK, predicates, perturbations) still see
                   one batched state. This is "auto" on CPU.

Measured on a 2-core CPU (Warp CPU device, kernels compiled, 4 cubes, dt 2 ms, 10
substeps, 8 IK iterations per frame, during a PICK), ms per physics step of the whole
batch including phase kernel and IK:
    worlds          1      4      16
    mujoco_cpu     1.9    5.2    20.5   (~530-780 world-steps/s)
    mujoco_warp   17.1   22.4    29.8   (~60-540 world-steps/s)
so "auto" on CPU is mujoco_cpu; past ~16 worlds the two converge and the GPU is the
place for large batches. With the phase durations of that time one skill took ~1400-1450
physics steps (2.8-2.9 s simulated); with today's phases a Pick takes about 3.1 s, a Stack 2.1 s.

Grasping is by friction only (condim 4 on pads and cubes, pad friction 1.5, ~20 N grip
from the finger position drives); there is no weld or attachment assist. Friction cones
are elliptic on MuJoCo C and pyramidal on mujoco-warp (`SimConfig.elliptic_cones`), where
the elliptic cones' Hessian term took three quarters of the GPU step. `impratio` stays 1:
at 100 the pinched cube was squeezed upward out of the pads. On MuJoCo C, MuJoCo's no-slip
pass (5 iterations) runs after each solve: without it the soft contacts let a tower at rest
creep (0.3-0.4 mm per 5 s, on MuJoCo C and on mujoco-warp's CPU device alike), and the pass
removes it (tests/test_sim.py). On
mujoco-warp it is off by default (`SimConfig.noslip_iterations`): there it cost half the
physics step on an H100, and with the analytic box-box collider below towers stand
without it (4,096 open-loop goal3 rollouts on an H100: all 4,096 succeeded and stood 5 s
later, with the pass or without). The pass had gone on because on an H200 only 17% of
finished goal3 towers still stood 5 s later; those ran on the CCD box-box collider.

Box-box contacts on mujoco-warp go through its analytic box-box collider, as on MuJoCo C
(`SimConfig.box_box_ccd`). mujoco-warp 4.0 sends them to its convex (CCD) collider by
default, and with that a cube resting squarely on an equal cube, as the scenario's towers
start, sank into it by up to 25 mm within 2 s at rest and could swap places with it. That
broke the Unstack of about 30% of goal3 rollouts without perturbations (4,096 worlds on an
H100: 85.1% open-loop; 17 of 24 on mujoco-warp's CPU device, 88 of 88 after).
"""

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco_warp as mjw
import newton
import newton.ik as ik
import numpy as np
import warp as wp

from batchlfd.execute.sim import arm
from batchlfd.kernels import arm_state, skills
from batchlfd.kernels.skills import SkillKind, SkillStatus

SOLVERS = ("auto", "mujoco_warp", "mujoco_cpu")
NOSLIP_MUJOCO_C = 5  # the no-slip pass's iterations on MuJoCo C by default


class SimError(RuntimeError):
    """Invalid simulation setup or command (message says what to change)."""


# More physics steps per control frame than this (a step under 0.2 ms) only costs time.
MAX_SUBSTEPS = 100


@dataclass(frozen=True)
class SimConfig:
    """Physics and controller settings; SI units. Durations are nominal per phase [s]."""

    dt_s: float = 0.002
    substeps: int = 10
    approach_height_m: float = 0.08
    lift_height_m: float = 0.20
    retract_height_m: float = 0.08
    place_clearance_m: float = 0.004
    grasp_depth_m: float = 0.0
    position_tolerance_m: float = 0.006
    timeout_s: float = 2.0
    # Phase durations: a goal3 rollout's peak TCP speed 0.90 m/s and joint speeds at most 62%
    # of the A0509's rated ones (its rated TCP speed is 1 m/s; benchmarks/arm_speeds.py, CPU).
    # (Shorter than the first ones, 1.0, 0.6, 0.4, 0.6, 1.2, 0.6, 0.3, 0.5 s: 0.65 m/s peak.)
    approach_s: float = 0.7
    descend_s: float = 0.35
    close_s: float = 0.25
    lift_s: float = 0.4
    move_s: float = 0.8
    place_s: float = 0.35
    open_s: float = 0.2
    retract_s: float = 0.3
    finger_open_m: float = 0.04
    finger_closed_m: float = 0.0
    home_tcp_m: tuple[float, float, float] = (0.35, 0.0, 0.30)
    # Where Pick/Unstack leave the taken cube: outside the cube area (x >= 0.25 m), so the
    # held cube is above nothing, as the learned postconditions expect.
    carry_xy_m: tuple[float, float] = (0.17, 0.0)
    reach_margin_m: float = 0.005
    ik_iterations: int = 8
    cube_density_kg_m3: float = 500.0
    cube_friction: float = 1.0
    solver_iterations: int = 20
    solver_ls_iterations: int = 20
    impratio: float = 1.0
    # MuJoCo's friction cones: 1 elliptic, 0 pyramidal, -1 the solver path's default:
    # elliptic on MuJoCo C, pyramidal on mujoco-warp, where the elliptic cones' Hessian term
    # (`_update_gradient_JTCJ_dense`) took 74% of a rollout step's GPU time (H100, 16,384
    # worlds; benchmarks/kernel_profile.py), and pyramidal cones made a PICK step 2.45x
    # faster (H200, 16,384 worlds, `bench rollouts --sweep`).
    elliptic_cones: int = -1
    # MuJoCo's no-slip pass after the main solver: iterations, 0 off, or -1 for the solver
    # path's default: 5 on MuJoCo C (cheap there; it stops a tower at rest creeping), off on
    # mujoco-warp, where it cost half the step (H100) and towers stand without it.
    noslip_iterations: int = -1
    # mujoco-warp only: box-box pairs through its convex (CCD) collider instead of the
    # analytic box-box one that MuJoCo C uses. Off: with CCD, a cube resting squarely on an
    # equal cube sinks into it and the two can swap places (mujoco-warp 4.0, both devices).
    box_box_ccd: bool = False
    contact_count_max: int = 128  # per world (mujoco-warp nconmax)
    constraint_count_max: int = 512  # per world (mujoco-warp njmax)
    status_check_frames: int = 1  # CPU; on CUDA at least 10 (host sync breaks the graph flow)
    cuda_graph: bool = True  # capture each frame in a CUDA graph on CUDA devices

    def __post_init__(self) -> None:
        # The phase machine divides by these: a zero would stall a phase, not fail it.
        positive = ("dt_s", "approach_s", "descend_s", "close_s", "lift_s", "move_s", "place_s",
                    "open_s", "retract_s", "approach_height_m")  # fmt: skip
        for name in positive:
            if not getattr(self, name) > 0:
                raise SimError(f"SimConfig.{name} must be positive, got {getattr(self, name)}")
        if not self.substeps >= 1:
            raise SimError(f"SimConfig.substeps must be at least 1, got {self.substeps}")
        if not self.approach_height_m > self.grasp_depth_m:
            raise SimError(
                f"SimConfig.approach_height_m ({self.approach_height_m}) must be above "
                f"grasp_depth_m ({self.grasp_depth_m}): Descend goes down from one to the other"
            )

    @property
    def frame_dt_s(self) -> float:
        return self.dt_s * self.substeps

    @classmethod
    def with_step(cls, dt_s: float, **changes) -> "SimConfig":
        """The default config with physics step `dt_s`, keeping its control frame (the
        phase machine and IK run once per frame): substeps = frame / dt_s, which must be
        a whole number."""
        frame = cls().frame_dt_s
        if dt_s > 0 and frame / dt_s > MAX_SUBSTEPS:
            raise SimError(
                f"physics step {dt_s * 1e3:g} ms is too short: at most {MAX_SUBSTEPS} steps per "
                f"{frame * 1e3:g} ms control frame (at least {frame / MAX_SUBSTEPS * 1e3:g} ms)"
            )
        substeps = round(frame / dt_s) if dt_s > 0 else 0
        if substeps < 1 or abs(substeps * dt_s - frame) > 1e-9:
            raise SimError(
                f"physics step {dt_s * 1e3:g} ms must divide the {frame * 1e3:g} ms control frame"
            )
        return cls(dt_s=dt_s, substeps=substeps, **changes)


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
        raise SimError(f"{what}: world indices must be distinct and in [0, {world_count}), got {idx.tolist()}")
    return idx


def _solver_options(config: SimConfig, elliptic_cones: bool) -> dict:
    return {
        "solver": "newton",
        "integrator": "implicitfast",
        "cone": "elliptic" if elliptic_cones else "pyramidal",
        "impratio": config.impratio,
        "iterations": config.solver_iterations,
        "ls_iterations": config.solver_ls_iterations,
    }


class ArmWorlds:
    """`world_count` worlds, each an A0509-class arm with gripper, a table and cubes.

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
        self.config = config
        self.world_count = int(world_count)
        self.cube_count = int(edges.size)
        self.cube_edges_m = edges
        self.step_count = 0

        self._home_q = arm.home_joint_q(config.home_tcp_m)
        template, self.layout = self._build_template(edges)
        scene = newton.ModelBuilder()
        newton.solvers.SolverMuJoCo.register_custom_attributes(scene)
        scene.replicate(template, self.world_count)
        self.model = scene.finalize(device=self.device)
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
            self._default_cube_pos(),
            np.tile([0.0, 0.0, 0.0, 1.0], (self.world_count, self.cube_count, 1)),
        )

    # -- building -------------------------------------------------------------------------

    def _build_template(self, edges: np.ndarray) -> tuple[newton.ModelBuilder, arm.ArmLayout]:
        builder = newton.ModelBuilder()
        newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
        layout = arm.add_arm(builder, self._home_q, self.config.finger_open_m)
        table_cfg = newton.ModelBuilder.ShapeConfig(mu=self.config.cube_friction)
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
            density=self.config.cube_density_kg_m3, mu=self.config.cube_friction, mu_torsional=0.01
        )
        for i, e in enumerate(edges):
            pos = self._default_cube_pos()[0, i]
            body = builder.add_body(
                xform=wp.transform(wp.vec3(*pos), wp.quat_identity()), label=f"cube_{i}"
            )
            h = 0.5 * float(e)
            shape = builder.add_shape_box(body, hx=h, hy=h, hz=h, cfg=cube_cfg, label=f"cube_{i}")
            arm.set_condim(builder, shape, 4)
        return builder, layout

    def _default_cube_pos(self) -> np.ndarray:
        n = self.cube_count
        y = np.linspace(-0.3, 0.3, n) if n > 1 else np.zeros(1)
        pos = np.stack([np.full(n, 0.5), y, 0.5 * self.cube_edges_m], axis=1)
        return np.tile(pos, (self.world_count, 1, 1)).astype(np.float32)

    def _setup_solver(self, template: newton.ModelBuilder) -> None:
        opts = _solver_options(self.config, self.elliptic_cones)
        if self.solver_name == "mujoco_warp":
            self.solver = newton.solvers.SolverMuJoCo(
                self.model,
                nconmax=self.config.contact_count_max,
                njmax=self.config.constraint_count_max,
                **opts,
            )
            self._world_solvers = []
            self._set_noslip(self.solver)
            if not self.config.box_box_ccd:
                # Read by mujoco-warp's collision driver at each call (so also at graph capture).
                self.solver.mjw_model.opt.disableflags |= int(mjw.DisableBit.NATIVECCD)
            return
        if self.is_cuda:
            raise SimError("solver 'mujoco_cpu' needs device 'cpu'")
        self._world_model = template.finalize(device=self.device)
        self.solver = None
        self._world_solvers = []
        self._world_states = []
        self._world_controls = []
        for _ in range(self.world_count):
            self._world_solvers.append(
                newton.solvers.SolverMuJoCo(self._world_model, use_mujoco_cpu=True, **opts)
            )
            self._set_noslip(self._world_solvers[-1])
            self._world_states.append((self._world_model.state(), self._world_model.state()))
            self._world_controls.append(self._world_model.control())

    def _per_path(self, value: int, mujoco_warp: int, mujoco_c: int) -> int:
        """A `SimConfig` setting where -1 means this solver path's default."""
        value = int(value)
        return value if value >= 0 else (mujoco_warp if self.solver_name == "mujoco_warp" else mujoco_c)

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

    def _set_noslip(self, solver) -> None:
        # Newton 1.8 has no argument for it; both MuJoCo models read it at every step.
        n = self.noslip_iterations
        if n <= 0:
            return
        for model in (getattr(solver, "mj_model", None), getattr(solver, "mjw_model", None)):
            if model is not None:
                model.opt.noslip_iterations = n

    def _setup_controller(self) -> None:
        c = self.config
        p = skills.SkillParams()
        for name in (
            "approach_height_m", "lift_height_m", "retract_height_m", "place_clearance_m",
            "grasp_depth_m", "position_tolerance_m", "timeout_s", "approach_s", "descend_s",
            "close_s", "lift_s", "move_s", "place_s", "open_s", "retract_s", "finger_open_m",
            "finger_closed_m",
        ):  # fmt: skip
            setattr(p, name, float(getattr(c, name)))
        p.frame_dt_s = c.frame_dt_s
        p.shoulder_height_m = arm.SHOULDER_HEIGHT_M
        p.tcp_from_wrist_m = arm.TCP_FROM_WRIST_M
        p.reach_m = arm.UPPER_ARM_M + arm.FOREARM_M - c.reach_margin_m
        p.carry_x_m, p.carry_y_m = (float(v) for v in c.carry_xy_m)
        self.params = p
        w, d = self.world_count, self.device
        self.tcp_offset = wp.vec3(*self.layout.tcp_offset_m)
        self.cube_edges = wp.array(self.cube_edges_m, dtype=float, device=d)
        home = np.concatenate([self._home_q, [c.finger_open_m] * 2]).astype(np.float32)
        self._arm_q_wp = wp.array(home, dtype=float, device=d)  # arm coordinates at reset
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
        arm_builder = newton.ModelBuilder()
        newton.solvers.SolverMuJoCo.register_custom_attributes(arm_builder)
        arm.add_arm(arm_builder, self._home_q, self.config.finger_open_m)
        self.arm_model = arm_builder.finalize(device=self.device)
        n = self.layout.coord_count
        w = self.world_count
        self.ik_joint_q = wp.zeros((w, n), dtype=float, device=self.device)
        # Limits of the one-arm model: IKSolver applies them to every problem (tiling them
        # per world would make w times as many residuals, and overflow the tiled LM solve).
        lower = self.arm_model.joint_limit_lower.numpy()[:n]
        upper = self.arm_model.joint_limit_upper.numpy()[:n]
        objectives = [
            ik.IKObjectivePosition(self.layout.hand_body, self.tcp_offset, self.tcp_target),
            ik.IKObjectiveRotation(self.layout.hand_body, wp.quat_identity(), self.rot_target),
            ik.IKObjectiveJointLimit(
                wp.array(lower, dtype=wp.float32, device=self.device),
                wp.array(upper, dtype=wp.float32, device=self.device),
            ),
        ]
        self.ik_solver = ik.IKSolver(
            self.arm_model,
            w,
            objectives,
            jacobian_mode=ik.IKJacobianType.ANALYTIC,
            lambda_initial=0.1,
        )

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
        cubes = wp.array(np.concatenate([pos, quat], axis=-1).reshape(k, n * 7), dtype=float, device=d)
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
            inputs=[self.bodies_per_world, self.layout.hand_body, self.tcp_offset, idx_wp,
                    self.state_0.body_q],
            outputs=[self.tcp_target, self.rot_target],
            device=d,
        )  # fmt: skip
        if self.solver is not None:
            mask = np.zeros(w + 1, dtype=bool)
            mask[idx] = True
            self.solver.reset(self.state_0, world_mask=wp.array(mask, dtype=wp.bool, device=d), flags=0)
        for i in idx if self._world_solvers else []:
            self._world_solvers[i].reset(self._world_states[i][0], flags=0)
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
        table at place_xy_m. Worlds with kind NONE are left as they are: a running skill goes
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
                self.bodies_per_world, self.layout.hand_body, self.tcp_offset,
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

    def run(
        self,
        max_steps: int,
        until: str = "all",
        on_frame: Callable[[], None] | None = None,
        frame_every: int = 1,
    ) -> np.ndarray:
        """Step physics for at most `max_steps` physics steps (whole frames), until no world
        is RUNNING (`until="all"`) or until at least one of the worlds RUNNING at the call
        has stopped (`until="any"`, for executors that start each world's next skill as
        soon as its last one ends), or for all of them (`until="steps"`); returns (W,)
        int32 SkillStatus values. `on_frame` is called after each control frame whose
        number (step_count / substeps) is a multiple of `frame_every` (pose recording)."""
        if max_steps < 1:
            raise SimError(f"max_steps must be >= 1, got {max_steps}")
        if until not in ("all", "any", "steps"):
            raise SimError(f"until must be 'all', 'any' or 'steps', got {until!r}")
        self._push_to_solver()
        frames = -(-max_steps // self.config.substeps)
        check = self.config.status_check_frames
        if self.is_cuda:
            check = max(check, 10)
        running = self.skill_status.numpy() == SkillStatus.RUNNING
        for f in range(frames):
            self._frame()
            self.step_count += self.config.substeps
            if on_frame is not None and (self.step_count // self.config.substeps) % frame_every == 0:
                on_frame()
            if until != "steps" and ((f + 1) % check == 0 or f == frames - 1):
                still = self.skill_status.numpy()[running] == SkillStatus.RUNNING
                if not still.any() or (until == "any" and not still.all()):
                    break
        return self.skill_status.numpy().copy()

    def observe(self) -> Observation:
        """Current poses of every world (see `Observation`)."""
        d = self.device
        wp.launch(
            arm_state.observe_hand_kernel,
            dim=self.world_count,
            inputs=[
                self.bodies_per_world, self.layout.hand_body, self.tcp_offset, self.layout.coord_count - 2,
                self.coords_per_world, self.cube_body_start, self.cube_count, self.cube_edges,
                0.5 * (self.config.finger_open_m + self.config.finger_closed_m), arm.PAD_HALF_WIDTH_M,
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

    # -- stepping ---------------------------------------------------------------------------

    def _frame(self) -> None:
        if self.is_cuda and self.config.cuda_graph:
            if self._graph is None:
                with wp.ScopedCapture(device=self.device) as capture:
                    self._control_and_physics()
                self._graph = capture.graph
            wp.capture_launch(self._graph)
        else:
            self._control_and_physics()

    def profile_frame(self, frames: int = 10) -> dict[str, float]:
        """Seconds per frame of each part of the step loop, timed one part at a time with a
        device synchronisation around each (no CUDA graph): "skills" (phase machine),
        "ik" (`ik_iterations` LM iterations + joint targets), "physics" (`substeps` solver
        steps). The state advances as in `run`."""
        self._push_to_solver()
        parts = {"skills": self._control, "ik": self._ik, "physics": self._physics_all}
        total = dict.fromkeys(parts, 0.0)
        for _ in range(frames):
            for name, part in parts.items():
                wp.synchronize_device(self.device)
                t0 = time.perf_counter()
                part()
                wp.synchronize_device(self.device)
                total[name] += time.perf_counter() - t0
            self.step_count += self.config.substeps
        return {name: t / frames for name, t in total.items()}

    def _control_and_physics(self) -> None:
        self._control()
        self._ik()
        self._physics_all()

    def _control(self) -> None:
        d = self.device
        wp.launch(
            skills.skill_step_kernel,
            dim=self.world_count,
            inputs=[
                self.params, self.bodies_per_world, self.layout.hand_body, self.tcp_offset,
                self.cube_body_start, self.cube_count, self.cube_edges, self.state_0.body_q,
                self.skill_kind, self.cube_a, self.cube_b, self.place_xy, self.fault,
                self.place_offset_m,
            ],
            outputs=[
                self.skill_status, self.phase, self.phase_time, self.start_pos, self.start_rot,
                self.grasp_offset, self.tcp_target, self.rot_target, self.finger_target,
            ],
            device=d,
        )  # fmt: skip

    def _ik(self) -> None:
        d = self.device
        self.ik_solver.step(self.ik_joint_q, self.ik_joint_q, iterations=self.config.ik_iterations)
        wp.launch(
            arm_state.write_joint_targets_kernel,
            dim=(self.world_count, self.layout.coord_count),
            inputs=[
                self.coords_per_world,
                self.layout.coord_count - 2,
                self.ik_joint_q,
                self.finger_target,
            ],
            outputs=[self.control.joint_target_q],
            device=d,
        )

    def _physics_all(self) -> None:
        if self.solver is not None:
            self._physics(self.solver, self.state_0, self.state_1, self.control)
            return
        cpw = self.coords_per_world
        for i, solver in enumerate(self._world_solvers):
            if self._frozen[i]:
                continue
            s0, s1 = self._world_states[i]
            ctrl = self._world_controls[i]
            wp.copy(ctrl.joint_target_q, self.control.joint_target_q, 0, i * cpw, cpw)
            self._physics(solver, s0, s1, ctrl)
        self._pull_all()

    def _physics(self, solver, s0: newton.State, s1: newton.State, control: newton.Control) -> None:
        a, b = s0, s1
        for _ in range(self.config.substeps):
            solver.step(a, b, control, None, self.config.dt_s)
            a, b = b, a
        if a is not s0:
            for name in ("joint_q", "joint_qd", "body_q", "body_qd"):
                wp.copy(getattr(s0, name), getattr(s1, name))

    def _slices(self, i: int):
        return (
            ("joint_q", i * self.coords_per_world, self.coords_per_world),
            ("joint_qd", i * self.dofs_per_world, self.dofs_per_world),
            ("body_q", i * self.bodies_per_world, self.bodies_per_world),
            ("body_qd", i * self.bodies_per_world, self.bodies_per_world),
        )

    def _push_to_solver(self) -> None:
        if not self._dirty:
            return
        # MuJoCo C silently resets a world whose state is not finite, which would hide the
        # fault from `observe().finite`; such worlds are not stepped until `reset`.
        self._frozen = ~self.observe().finite if self._world_solvers else []
        for i in range(len(self._world_solvers)):
            s0 = self._world_states[i][0]
            for name, start, count in self._slices(i):
                wp.copy(getattr(s0, name), getattr(self.state_0, name), 0, start, count)
        self._dirty = False

    def _pull_all(self) -> None:
        for i in range(len(self._world_solvers)):
            s0 = self._world_states[i][0]
            for name, start, count in self._slices(i):
                wp.copy(getattr(self.state_0, name), getattr(s0, name), start, 0, count)
